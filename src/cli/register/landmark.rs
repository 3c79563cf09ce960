//! `medrob register landmark`: paired landmarks (book §5.2) by SVD, Horn's quaternion or
//! the book's linearised least squares, with the FRE, each residual, and a better order
//! when the given one looks swapped (book Example 5.1).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use nalgebra::{Point3, Rotation3, Vector3};
use serde_json::{Value, json};

use crate::registration::landmark::{best_order, closed_form_2d, linearised_2d, linearised_3d};
use crate::registration::{horn, kabsch};

use super::{pair_landmarks, read_points, rms, transform_json};

/// The flags of `register landmark`.
#[derive(clap::Args)]
pub struct Args {
    /// The fixed landmarks (CSV or PLY; 2-D or 3-D).
    #[arg(long, value_name = "FILE")]
    fixed: PathBuf,
    /// The moving landmarks, same count and order (or names).
    #[arg(long, value_name = "FILE")]
    moving: PathBuf,
    /// The solver.
    #[arg(long, value_enum, default_value = "svd")]
    method: LandmarkMethod,
    /// Gauss–Newton solves of the linearised method (1 = the book's one-shot answer).
    #[arg(long, default_value_t = 100)]
    iterations: usize,
    /// Fail (exit 1) when the FRE exceeds this (the points' unit).
    #[arg(long)]
    max_fre: Option<f64>,
    /// Write the landmarks, moved and not, and their residuals as a rerun recording.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
}

/// Runs `medrob register landmark`.
pub fn main(a: Args) -> ExitCode {
    if let Some(p) = &a.record
        && let Err(m) = crate::files::check_outputs(
            &[("--fixed", &a.fixed), ("--moving", &a.moving)],
            &[crate::files::Output {
                flag: "--record",
                path: p,
            }],
        )
    {
        return super::super::answer::bad_input(m);
    }
    super::super::answer::gated_answer(
        landmark(
            &a.fixed,
            &a.moving,
            a.method,
            a.iterations,
            a.max_fre,
            a.record.as_deref(),
        ),
        "the FRE exceeds --max-fre",
    )
}

/// The landmark solvers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LandmarkMethod {
    /// The closed form (SVD with the reflection guard; Arun/Kabsch).
    Svd,
    /// Horn's unit quaternion (3-D only; equal to svd).
    Horn,
    /// The book's linearised least squares (§5.2), iterated `--iterations` times (1 = the
    /// book's one-shot answer).
    Linearised,
}

pub(crate) fn solve(
    a: &[Point3<f64>],
    b: &[Point3<f64>],
    dim: usize,
    method: LandmarkMethod,
    iterations: usize,
) -> Result<(Rotation3<f64>, Vector3<f64>, usize), String> {
    let to2 = |s: &[Point3<f64>]| -> Vec<nalgebra::Point2<f64>> {
        s.iter().map(|p| nalgebra::Point2::new(p.x, p.y)).collect()
    };
    let lift = |theta: f64, t: nalgebra::Vector2<f64>| {
        (
            Rotation3::from_axis_angle(&Vector3::z_axis(), theta),
            Vector3::new(t.x, t.y, 0.0),
        )
    };
    if dim == 2 {
        let r = match method {
            LandmarkMethod::Svd => closed_form_2d(&to2(a), &to2(b)),
            LandmarkMethod::Horn => {
                return Err(
                    "--method horn is 3-D only; use svd or linearised for 2-D points".into(),
                );
            }
            LandmarkMethod::Linearised => linearised_2d(&to2(a), &to2(b), iterations),
        }
        .map_err(|e| e.to_string())?;
        let (rot, t) = lift(r.theta, r.translation);
        return Ok((rot, t, r.iterations));
    }
    match method {
        LandmarkMethod::Svd => kabsch(a, b).map(|r| (r.rotation, r.translation, 1)),
        LandmarkMethod::Horn => horn(a, b).map(|r| (r.rotation, r.translation, 1)),
        LandmarkMethod::Linearised => {
            linearised_3d(a, b, iterations).map(|(r, n)| (r.rotation, r.translation, n))
        }
    }
    .map_err(|e| e.to_string())
}

/// `medrob register landmark`: the transform, the FRE and the per-landmark residuals; with
/// `max_fre`, whether the FRE is within it, and for up to 6 landmarks the order that fits
/// best when it fits much better than the given one (a swapped landmark is otherwise a
/// silent failure; spec §13.28).
pub fn landmark(
    fixed_path: &Path,
    moving_path: &Path,
    method: LandmarkMethod,
    iterations: usize,
    max_fre: Option<f64>,
    record: Option<&Path>,
) -> Result<(Value, bool), String> {
    if iterations == 0 || iterations > crate::registration::landmark::MAX_ITERATIONS {
        return Err(format!(
            "--iterations {iterations}: must be 1..={}",
            crate::registration::landmark::MAX_ITERATIONS
        ));
    }
    if let Some(m) = max_fre
        && !(m.is_finite() && m > 0.0)
    {
        return Err(format!(
            "--max-fre {}: must be a positive number",
            crate::bounds::fmt_num(m)
        ));
    }
    let fixed = read_points("--fixed", fixed_path)?;
    let moving = read_points("--moving", moving_path)?;
    let (a, b, names) = pair_landmarks(&fixed, &moving)?;
    let start = Instant::now();
    let (r, t, done) = solve(&a, &b, fixed.dim, method, iterations)?;
    let micros = start.elapsed().as_secs_f64() * 1e6;
    let residuals: Vec<f64> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (r * q.coords + t - p.coords).norm())
        .collect();
    let fre = rms(&residuals);
    if let Some(path) = record {
        let after: Vec<Point3<f64>> = b.iter().map(|q| Point3::from(r * q.coords + t)).collect();
        super::record::write(
            path,
            &super::record::RegistrationView {
                title: format!(
                    "register landmark {} ← {}",
                    fixed_path.display(),
                    moving_path.display()
                ),
                fixed: &a,
                before: &b,
                after: &after,
                names: Some(&names),
                rms_history: &[],
            },
        )?;
    }
    let per_point: Vec<Value> = names
        .iter()
        .zip(&residuals)
        .zip(a.iter().zip(&b))
        .map(|((n, e), (p, q))| {
            let moved = r * q.coords + t;
            json!({"name": n, "residual": e, "fixed": [p.x, p.y, p.z], "moved": [moved.x, moved.y, moved.z]})
        })
        .collect();
    let mut out = json!({
        "method": format!("{method:?}").to_lowercase(),
        "dim": fixed.dim,
        "points": a.len(),
        "iterations": done,
        "transform": transform_json(&r, &t),
        "fre": fre,
        "residuals": per_point,
        "solve_us": micros,
    });
    let mut ok = true;
    if let Some(m) = max_fre {
        ok = fre <= m;
        out["max_fre"] = json!(m);
        out["fre_within_max"] = json!(ok);
    }
    // Book Example 5.1 relies on touching the landmarks in the same order; a swap is a
    // silent failure (spec §13 item 28), so every pairing of n ≤ 6 is tried as a diagnostic.
    if a.len() <= 6
        && let Some((order, best)) = best_order(&a, &b, fixed.dim)
        && best < 0.5 * fre
        && fre - best > 1e-9
    {
        let named = fixed.labels.is_some();
        out["better_order"] = json!({
            "moving_order": order.iter().map(|i| i + 1).collect::<Vec<_>>(),
            "pairs": order.iter().enumerate().map(|(i, &j)| json!([names[i], names[j]])).collect::<Vec<_>>(),
            "fre": best,
            "warning": if named {
                "the landmarks fit much better with other names paired (fixed name, moving name): check the names in both files"
            } else {
                "the landmarks fit much better in another order: check that both files list them in the same order"
            },
        });
    }
    Ok((out, ok))
}
