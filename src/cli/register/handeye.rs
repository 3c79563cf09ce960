//! `medrob register handeye`: hand-eye calibration A X = Y B (book §5.6, spec §8) from
//! flange and tracker pose files, and the example's poses.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::registration::handeye as he;
use crate::registration::io::{PoseRow, parse_pose_file};

use super::transform_json;

/// The linear systems a flag names.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum HandEyeForm {
    /// A_i X − Y B_i = 0 (spec §8.4).
    Direct,
    /// A_i X B_i⁻¹ = Y (book eq. 5.38).
    Book,
}

/// How the linear rotations are made rotations.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Orthonormalise {
    /// The nearest rotation (SVD polar projection).
    Svd,
    /// Gram–Schmidt on the columns (the book's baseline).
    GramSchmidt,
    /// The median over the 12 Euler conventions (book Ex. 5.11).
    EulerMedian,
}

/// The flags of `register handeye`.
#[derive(clap::Args)]
pub struct Args {
    /// Flange poses, one per row: `x y z qw qx qy qz`, or a row-major 3 × 4 / 4 × 4 matrix.
    #[arg(long, value_name = "FILE")]
    robot: PathBuf,
    /// Tracker poses (same forms) or points `x y z`, one per robot row.
    #[arg(long, value_name = "FILE")]
    tracker: PathBuf,
    /// The linear system: the spec's direct A X − Y B = 0, or the book's A X B⁻¹ = Y.
    #[arg(long, value_enum, default_value = "direct")]
    form: HandEyeForm,
    /// Solve by the book's ART (Kaczmarz) with this many sweeps, instead of least squares.
    #[arg(long)]
    art_sweeps: Option<usize>,
    /// How the linear rotations are made rotations.
    #[arg(long, value_enum, default_value = "svd")]
    orthonormalise: Orthonormalise,
    /// The rotation rows' weight as a length in the files' unit (default: 1/1000 of the
    /// RMS translation).
    #[arg(long, allow_hyphen_values = true)]
    rotation_weight: Option<f64>,
    /// Fail (exit 1) when the RMS position residual exceeds this (the files' unit).
    #[arg(long, allow_hyphen_values = true)]
    max_rms: Option<f64>,
}

/// Runs `medrob register handeye`.
pub fn main(a: Args) -> ExitCode {
    use super::super::answer::{bad_input, gated_answer};
    if let Some(w) = a.rotation_weight
        && !(w.is_finite() && w > 0.0)
    {
        return bad_input(format!(
            "--rotation-weight {}: must be a positive length",
            crate::bounds::fmt_num(w)
        ));
    }
    if let Some(m) = a.max_rms
        && !(m.is_finite() && m > 0.0)
    {
        return bad_input(format!(
            "--max-rms {}: must be a positive length",
            crate::bounds::fmt_num(m)
        ));
    }
    if let Some(s) = a.art_sweeps
        && !(1..=1_000_000).contains(&s)
    {
        return bad_input(format!("--art-sweeps {s}: must be 1..=1000000"));
    }
    let options = he::HandEyeOptions {
        formulation: match a.form {
            HandEyeForm::Direct => he::Formulation::Direct,
            HandEyeForm::Book => he::Formulation::Book,
        },
        solver: match a.art_sweeps {
            Some(sweeps) => he::Solver::Art { sweeps, seed: 1 },
            None => he::Solver::LeastSquares,
        },
        orthonormalisation: match a.orthonormalise {
            Orthonormalise::Svd => he::Orthonormalisation::Svd,
            Orthonormalise::GramSchmidt => he::Orthonormalisation::GramSchmidt,
            Orthonormalise::EulerMedian => he::Orthonormalisation::EulerMedian,
        },
        rotation_weight: a.rotation_weight,
    };
    match run_hand_eye(&HandEyeRequest {
        robot: &a.robot,
        tracker: &a.tracker,
        options,
    }) {
        Ok(mut j) => {
            let rms = j["rms_position"].as_f64().unwrap_or(f64::INFINITY);
            let ok = a.max_rms.is_none_or(|m| rms <= m);
            if let Some(m) = a.max_rms {
                j["max_rms"] = serde_json::json!(m);
            }
            gated_answer(Ok((j, ok)), "the RMS position residual exceeds --max-rms")
        }
        Err(e) => bad_input(e),
    }
}

/// Pose files may be this large.
const MAX_POSE_FILE_BYTES: u64 = 64 << 20;

fn read_pose_file(flag: &str, path: &Path) -> Result<Vec<PoseRow>, String> {
    let shown = path.display();
    let text = crate::assets::read_text_file(path, MAX_POSE_FILE_BYTES)
        .map_err(|e| format!("{flag} {shown}: {e}"))?;
    parse_pose_file(&text).map_err(|(line, what)| {
        if line == 0 {
            format!("{flag} {shown}: {what}")
        } else {
            format!("{flag} {shown}:{line}: {what}")
        }
    })
}

/// What `register handeye` is asked.
pub struct HandEyeRequest<'a> {
    /// Flange poses (robot_from_flange), one per row.
    pub robot: &'a Path,
    /// Tracker poses (camera_from_marker) or points, one per row, in the robot file's order.
    pub tracker: &'a Path,
    /// Options of the solve.
    pub options: he::HandEyeOptions,
}

/// `medrob register handeye`: X = flange_from_marker and Y = robot_from_camera from
/// `A_i X = Y B_i` (book §5.6, spec §8), with the per-pose residuals.
pub fn run_hand_eye(req: &HandEyeRequest<'_>) -> Result<Value, String> {
    use he::{hand_eye, hand_eye_position_only};
    let robot = read_pose_file("--robot", req.robot)?;
    let tracker = read_pose_file("--tracker", req.tracker)?;
    let mut a = Vec::with_capacity(robot.len());
    for (i, r) in robot.iter().enumerate() {
        match r {
            PoseRow::Pose(p) => a.push(*p),
            PoseRow::Point(_) => {
                return Err(format!(
                    "--robot {}: pose {}: the flange poses must be full poses (7, 12 or 16 numbers), not points",
                    req.robot.display(),
                    i + 1
                ));
            }
        }
    }
    if robot.len() != tracker.len() {
        return Err(format!(
            "--robot has {} poses but --tracker has {}: they pair row by row",
            robot.len(),
            tracker.len()
        ));
    }
    let points = tracker.iter().all(|r| matches!(r, PoseRow::Point(_)));
    let poses = tracker.iter().all(|r| matches!(r, PoseRow::Pose(_)));
    if !points && !poses {
        return Err(format!(
            "--tracker {}: mixes full poses and points; give one kind",
            req.tracker.display()
        ));
    }
    let start = Instant::now();
    let he = if points {
        let p: Vec<Vector3<f64>> = tracker
            .iter()
            .map(|r| {
                if let PoseRow::Point(v) = r {
                    *v
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        hand_eye_position_only(&a, &p, req.options.orthonormalisation)
    } else {
        let b: Vec<Isometry3<f64>> = tracker
            .iter()
            .map(|r| {
                if let PoseRow::Pose(p) = r {
                    *p
                } else {
                    Isometry3::identity()
                }
            })
            .collect();
        hand_eye(&a, &b, &req.options)
    }
    .map_err(|e| format!("handeye: {e}"))?;
    let micros = start.elapsed().as_secs_f64() * 1e6;
    let iso_json = |p: &Isometry3<f64>| {
        transform_json(&p.rotation.to_rotation_matrix(), &p.translation.vector)
    };
    let mut x = iso_json(&he.flange_from_marker);
    if points {
        x = json!({"translation": x["translation"], "rotation": "not observable from positions only (spec §8.5)"});
    }
    Ok(json!({
        "kind": if points { "position_only" } else { "full_pose" },
        "formulation": if points { "position_only".to_string() } else { format!("{:?}", req.options.formulation).to_lowercase() },
        "poses": a.len(),
        "flange_from_marker": x,
        "robot_from_camera": iso_json(&he.robot_from_camera),
        "rank": he.rank,
        "unknowns": he.unknowns,
        "singular_ratio": he.singular_ratio,
        "art_sweeps": he.sweeps,
        "rms_position": he.rms_position(),
        "rms_angle_deg": he.rms_angle().to_degrees(),
        "residuals": he.residuals.iter().enumerate().map(|(i, r)| json!({"pose": i + 1, "position": r.position, "angle_deg": r.angle.to_degrees()})).collect::<Vec<_>>(),
        "what": "robot_from_flange · flange_from_marker ≈ robot_from_camera · camera_from_marker; residual = marker origin by the robot vs by the tracker",
        "solve_us": micros,
    }))
}

fn pose_row_text(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let q = p.rotation;
    format!("{},{},{},{},{},{},{}\n", t.x, t.y, t.z, q.w, q.i, q.j, q.k)
}

/// The hand-eye part of `register example`: 20 flange poses and noisy tracker poses
/// (spec TV-HE-2: 0.1 mm, 0.1°), with the truth.
pub(super) fn hand_eye_example(dir: &Path, seed: u64) -> Result<Value, String> {
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = crate::rng::rng_for(seed, "register/example/handeye");
    let rot = |g: f64, b: f64, a: f64| {
        UnitQuaternion::from_euler_angles(a.to_radians(), b.to_radians(), g.to_radians())
    };
    let x = Isometry3::from_parts(Translation3::new(20.0, -10.0, 50.0), rot(30.0, -20.0, 10.0));
    let y = Isometry3::from_parts(
        Translation3::new(1500.0, 200.0, 300.0),
        rot(180.0, 0.0, 0.0),
    );
    let (mut robot, mut tracker) = (
        String::from("x,y,z,qw,qx,qy,qz\n"),
        String::from("x,y,z,qw,qx,qy,qz\n"),
    );
    for _ in 0..20 {
        let a = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(300.0..550.0),
                rng.random_range(-200.0..200.0),
                rng.random_range(350.0..650.0),
            ),
            rot(
                rng.random_range(-40.0..40.0),
                rng.random_range(-40.0..40.0),
                rng.random_range(-40.0..40.0),
            ),
        );
        let b = y.inverse() * a * x;
        let mut n = |s: f64| {
            Vector3::from_fn(|_, _| {
                let z: f64 = StandardNormal.sample(&mut rng);
                s * z
            })
        };
        let dt = n(0.1);
        let w = n(0.1f64.to_radians());
        let noisy = Isometry3::from_parts(
            Translation3::from(b.translation.vector + dt),
            UnitQuaternion::from_scaled_axis(w) * b.rotation,
        );
        robot.push_str(&pose_row_text(&a));
        tracker.push_str(&pose_row_text(&noisy));
    }
    for (name, text) in [
        ("handeye_robot.csv", &robot),
        ("handeye_tracker.csv", &tracker),
    ] {
        crate::files::write(&dir.join(name), text).map_err(|e| format!("--out {e}"))?;
    }
    Ok(json!({
        "flange_from_marker": transform_json(&x.rotation.to_rotation_matrix(), &x.translation.vector),
        "robot_from_camera": transform_json(&y.rotation.to_rotation_matrix(), &y.translation.vector),
        "tracker_noise": "0.1 mm per axis, 0.1° per axis (spec TV-HE-2)",
    }))
}
