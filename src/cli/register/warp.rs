//! `medrob register warp`: a deformation fitted to 2-D landmark pairs on a researcher's
//! files (book §5.5; spec registration.md §7, the `warp-calibrate` of §11): the C-arm
//! distortion correction of Example 5.7 (measured grid points → their true positions), or
//! any landmark-driven warp. The map takes the moving points onto the fixed ones:
//! a thin-plate spline (r² ln r with its affine part, §7.3; interpolating, or smoothed) or
//! the book's least-squares bivariate cubic (§5.5.2). The answer: the residual at the
//! landmarks, the leave-one-out error (each landmark predicted by the map fitted without
//! it: what the correction does between the calibration points), and the warped points of
//! `--apply`.

use std::path::Path;

use nalgebra::{DMatrix, Vector2};
use serde_json::{Value, json};

use crate::registration::deformation::{Kernel, Poly3LeastSquares, ThinPlateSpline};

use super::{pair_landmarks, read_points};

/// The warp models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarpModel {
    /// Thin-plate spline, r² ln r, with its affine part.
    Tps,
    /// The book's least-squares bivariate cubic (10 monomials per axis).
    Cubic,
}

/// The cubic's leave-one-out costs a fit per landmark: done up to this many (the spline's
/// comes from one inversion of its system, at any count it fits).
const MAX_LEAVE_ONE_OUT: usize = 400;
/// The most landmarks a TPS is fitted to: its (N + 3)² system is solved by LU in O(N³),
/// about a second at this count on these machines (and its leave-one-out as much again).
pub const MAX_TPS_POINTS: usize = 2000;

/// A fitted warp.
enum Warp {
    Tps(ThinPlateSpline<2>),
    Cubic(Poly3LeastSquares),
}

impl Warp {
    fn fit(
        model: WarpModel,
        from: &[Vector2<f64>],
        to: &[Vector2<f64>],
        smoothing: f64,
    ) -> Result<Self, String> {
        match model {
            WarpModel::Tps => {
                let points: Vec<[f64; 2]> = from.iter().map(|p| [p.x, p.y]).collect();
                let targets = DMatrix::from_fn(to.len(), 2, |r, c| to[r][c]);
                ThinPlateSpline::fit(&points, &targets, Kernel::R2LnR, true, smoothing)
                    .map(Warp::Tps)
                    .map_err(|e| e.to_string())
            }
            WarpModel::Cubic => Poly3LeastSquares::fit(from, to)
                .map(Warp::Cubic)
                .map_err(|e| e.to_string()),
        }
    }

    fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        match self {
            Warp::Tps(t) => {
                let v = t.eval(&[p.x, p.y]);
                Vector2::new(v[0], v[1])
            }
            Warp::Cubic(c) => c.apply(p),
        }
    }
}

/// The flags of `register warp`.
#[derive(clap::Args)]
pub struct Args {
    /// The true positions (CSV or PLY, `x,y`).
    #[arg(long, value_name = "FILE")]
    fixed: std::path::PathBuf,
    /// The measured positions, same count and order (or names).
    #[arg(long, value_name = "FILE")]
    moving: std::path::PathBuf,
    /// The map.
    #[arg(long, value_enum, default_value = "tps")]
    model: WarpModel,
    /// The TPS's smoothing λ (0 interpolates the landmarks).
    #[arg(long, default_value_t = 0.0)]
    smoothing: f64,
    /// More measured points to correct (CSV or PLY, `x,y`).
    #[arg(long, value_name = "FILE")]
    apply: Option<std::path::PathBuf>,
    /// Write the corrected `--apply` points here (CSV) instead of into the JSON.
    #[arg(long, value_name = "FILE")]
    moved_out: Option<std::path::PathBuf>,
}

/// Runs `medrob register warp`.
pub fn main(a: Args) -> std::process::ExitCode {
    use super::super::answer::{bad_input, json_answer};
    if let Some(p) = &a.moved_out {
        if a.apply.is_none() {
            return bad_input("--moved-out writes the --apply points: give --apply");
        }
        let mut inputs = vec![
            ("--fixed", a.fixed.as_path()),
            ("--moving", a.moving.as_path()),
        ];
        if let Some(x) = &a.apply {
            inputs.push(("--apply", x.as_path()));
        }
        if let Err(m) = crate::files::check_outputs(
            &inputs,
            &[crate::files::Output {
                flag: "--moved-out",
                path: p,
            }],
        ) {
            return bad_input(m);
        }
    }
    json_answer(run(&WarpRequest {
        fixed: &a.fixed,
        moving: &a.moving,
        model: a.model,
        smoothing: a.smoothing,
        apply: a.apply.as_deref(),
        moved_out: a.moved_out.as_deref(),
    }))
}

/// A `register warp` request.
#[derive(Clone, Debug)]
pub struct WarpRequest<'a> {
    /// `--fixed`: where the landmarks truly are (2-D).
    pub fixed: &'a Path,
    /// `--moving`: where they were measured (2-D), paired by order or name.
    pub moving: &'a Path,
    /// `--model`.
    pub model: WarpModel,
    /// `--smoothing` λ of the TPS (0 interpolates).
    pub smoothing: f64,
    /// `--apply FILE`: more moving-frame points to warp.
    pub apply: Option<&'a Path>,
    /// `--moved-out FILE`: where the warped `--apply` points go (CSV); else in the JSON.
    pub moved_out: Option<&'a Path>,
}

fn stats(errors: &[f64]) -> Value {
    let n = errors.len().max(1) as f64;
    json!({
        "rms": (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        "max": errors.iter().copied().fold(0.0, f64::max),
    })
}

/// Runs `register warp`.
pub fn run(req: &WarpRequest<'_>) -> Result<Value, String> {
    if !(req.smoothing >= 0.0 && req.smoothing <= 1e6) {
        return Err(format!(
            "--smoothing {}: must be from 0 (interpolating) to 1e6",
            crate::bounds::fmt_num(req.smoothing)
        ));
    }
    if req.model == WarpModel::Cubic && req.smoothing != 0.0 {
        return Err("--smoothing is the thin-plate spline's; the cubic is least squares".into());
    }
    let fixed = read_points("--fixed", req.fixed)?;
    let moving = read_points("--moving", req.moving)?;
    if fixed.dim != 2 {
        return Err(format!(
            "--fixed {}: {}-D points; a warp maps 2-D image points (`x,y`)",
            req.fixed.display(),
            fixed.dim
        ));
    }
    let (a, b, names) = pair_landmarks(&fixed, &moving)?;
    let to: Vec<Vector2<f64>> = a.iter().map(|p| p.xy().coords).collect();
    let from: Vec<Vector2<f64>> = b.iter().map(|p| p.xy().coords).collect();
    let needed = match req.model {
        WarpModel::Tps => 3,
        WarpModel::Cubic => 10,
    };
    if from.len() < needed {
        return Err(format!(
            "{} landmark pairs: the {:?} model needs at least {needed}",
            from.len(),
            req.model
        ));
    }
    if req.model == WarpModel::Tps && from.len() > MAX_TPS_POINTS {
        return Err(format!(
            "{} landmark pairs: a thin-plate spline takes at most {MAX_TPS_POINTS} (its system is N × N); use --model cubic",
            from.len()
        ));
    }
    let warp = Warp::fit(req.model, &from, &to, req.smoothing)?;
    let residuals: Vec<f64> = from
        .iter()
        .zip(&to)
        .map(|(p, q)| (warp.apply(p) - q).norm())
        .collect();
    // Each landmark predicted without it: the error between the calibration points.
    let leave_one_out = if from.len() <= needed {
        json!({"skipped": format!("done from {} landmarks", needed + 1)})
    } else if req.model == WarpModel::Tps {
        let points: Vec<[f64; 2]> = from.iter().map(|p| [p.x, p.y]).collect();
        let targets = DMatrix::from_fn(to.len(), 2, |r, c| to[r][c]);
        match ThinPlateSpline::leave_one_out(&points, &targets, Kernel::R2LnR, true, req.smoothing)
        {
            Ok(e) => stats(
                &(0..e.nrows())
                    .map(|k| e.row(k).norm())
                    .collect::<Vec<f64>>(),
            ),
            Err(_) => json!({"skipped": "a fit without one landmark is singular"}),
        }
    } else if from.len() <= MAX_LEAVE_ONE_OUT {
        let mut errors = Vec::with_capacity(from.len());
        for k in 0..from.len() {
            let f: Vec<Vector2<f64>> = (0..from.len())
                .filter(|&i| i != k)
                .map(|i| from[i])
                .collect();
            let t: Vec<Vector2<f64>> = (0..to.len()).filter(|&i| i != k).map(|i| to[i]).collect();
            match Warp::fit(req.model, &f, &t, req.smoothing) {
                Ok(w) => errors.push((w.apply(&from[k]) - to[k]).norm()),
                Err(_) => {
                    errors.clear();
                    break;
                }
            }
        }
        if errors.is_empty() {
            json!({"skipped": "a fit without one landmark is singular"})
        } else {
            stats(&errors)
        }
    } else {
        json!({"skipped": format!("done for {} to {MAX_LEAVE_ONE_OUT} landmarks", needed + 1)})
    };
    let mut out = json!({
        "model": req.model,
        "smoothing": req.smoothing,
        "points": from.len(),
        "what": "the map takes moving (measured) points onto fixed (true) ones",
        "fit": stats(&residuals),
        "leave_one_out": leave_one_out,
        "residuals": names.iter().zip(&residuals).map(|(n, e)| json!({"name": n, "residual": e})).collect::<Vec<_>>(),
    });
    if let Some(path) = req.apply {
        let more = read_points("--apply", path)?;
        if more.dim != 2 {
            return Err(format!(
                "--apply {}: {}-D points; give 2-D image points",
                path.display(),
                more.dim
            ));
        }
        let warped: Vec<Vector2<f64>> = more
            .points
            .iter()
            .map(|p| warp.apply(&p.xy().coords))
            .collect();
        match req.moved_out {
            Some(o) => {
                let mut text = String::from("x,y\n");
                for w in &warped {
                    text.push_str(&format!("{},{}\n", w.x, w.y));
                }
                crate::files::write(o, text).map_err(|e| format!("--moved-out {e}"))?;
                out["applied_out"] = json!(o.display().to_string());
            }
            None => {
                out["applied"] = json!(warped.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>());
            }
        }
    }
    Ok(out)
}
