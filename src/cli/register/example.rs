//! `medrob register example`: a worked registration problem as files, with its truth.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use nalgebra::{Point3, Rotation3, Vector3};
use serde_json::{Value, json};

use crate::registration::point_io::{write_csv, write_ply};

use super::transform_json;

/// The flags of `register example`.
#[derive(clap::Args)]
pub struct Args {
    /// The folder written (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The seed of the samples and the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Runs `medrob register example`.
pub fn main(a: Args) -> ExitCode {
    super::super::answer::json_answer(example(&a.out, a.seed))
}

/// `medrob register example`: a worked registration problem as files, to try the commands
/// on (and to compare other tools against): the TV-ICP-1 head-like surface (20 000 points,
/// PLY), 600 other points of it digitised with σ = 0.3 mm noise in a frame offset by 6°
/// and 5 mm (CSV), four named landmarks in both frames with σ = 0.3 mm noise (CSV), and the
/// true transform (JSON). Deterministic in `seed`.
pub fn example(dir: &Path, seed: u64) -> Result<Value, String> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    if !dir.is_dir() {
        std::fs::create_dir_all(dir).map_err(|e| {
            format!(
                "--out {}: cannot create: {}",
                dir.display(),
                crate::files::io_text(&e)
            )
        })?;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let g = 6.0_f64;
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), g.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), (-0.6 * g).to_radians())
        * Rotation3::from_axis_angle(&Vector3::x_axis(), (0.5 * g).to_radians());
    let t = Vector3::new(4.0, -3.0, 5.0) * (g / 7.07);
    let surface = crate::registration::icp::head_like_surface(20_000, &mut rng);
    let noise = Normal::new(0.0, 0.3).map_err(|e| e.to_string())?;
    let jitter = |rng: &mut rand_chacha::ChaCha8Rng| {
        Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng))
    };
    let to_moving = |p: Vector3<f64>| Point3::from(r.inverse() * (p - t));
    let digitised: Vec<Point3<f64>> = crate::registration::icp::head_like_surface(600, &mut rng)
        .into_iter()
        .map(|p| {
            let j = jitter(&mut rng);
            to_moving(p.coords + j)
        })
        .collect();
    // Nasion, tragi and vertex on the surface's scale (spec TV-PR-2's layout).
    let names = ["nasion", "tragus_left", "tragus_right", "vertex"];
    let fixed_lm = [
        Point3::new(0.0, 118.0, 12.0),
        Point3::new(-79.0, 0.0, 10.0),
        Point3::new(79.0, 0.0, 10.0),
        Point3::new(0.0, 0.0, 90.0),
    ];
    let mut fixed_csv = String::from("name,x,y,z\n");
    let mut moving_csv = String::from("name,x,y,z\n");
    for (n, p) in names.iter().zip(&fixed_lm) {
        let a = p.coords + jitter(&mut rng);
        let b = to_moving(p.coords + jitter(&mut rng));
        fixed_csv.push_str(&format!("{n},{},{},{}\n", a.x, a.y, a.z));
        moving_csv.push_str(&format!("{n},{},{},{}\n", b.x, b.y, b.z));
    }
    let hand_eye_truth = super::handeye::hand_eye_example(dir, seed)?;
    let mi_truth = super::mi::mi_example(dir, seed)?;
    let files = [
        ("head_surface.ply", write_ply(&surface, None)),
        ("digitised.csv", write_csv(&digitised)),
        ("landmarks_fixed.csv", fixed_csv),
        ("landmarks_moving.csv", moving_csv),
        (
            "truth.json",
            serde_json::to_string_pretty(&json!({
                "what": "fixed ≈ R · moving + t for every file of this example",
                "seed": seed,
                "transform": transform_json(&r, &t),
                "target_in_moving_frame": [0.0, 20.0, 40.0],
                "handeye": hand_eye_truth,
                "mi": {"transform": mi_truth, "what": "ct ≈ T · mr (world mm)"},
            }))
            .unwrap_or_default()
                + "\n",
        ),
    ];
    let mut written: Vec<String> = [
        "handeye_robot.csv",
        "handeye_tracker.csv",
        "ct.nii.gz",
        "mr.nii.gz",
    ]
    .iter()
    .map(|n| dir.join(n).display().to_string())
    .collect();
    for (name, text) in files {
        let p = dir.join(name);
        crate::files::write(&p, text).map_err(|e| format!("--out {e}"))?;
        written.push(p.display().to_string());
    }
    Ok(json!({"written": written, "seed": seed}))
}
