//! `medrob register …`: the registration module on a researcher's files (spec
//! registration.md §3–§9). Point sets are CSV or PLY ([`crate::registration::point_io`]);
//! the answers are JSON: the transform that maps the moving (floating) set onto the fixed
//! one, `fixed ≈ R · moving + t`, as a 4 × 4 matrix, a quaternion and zyz Euler angles,
//! with the residuals. Bad files and flags are errors naming the file, line or flag. One
//! file per subcommand; this one holds their flags and what they share.

pub mod example;
pub mod handeye;
pub mod icp;
pub mod landmark;
pub mod mi;
pub mod record;
pub mod warp;

use std::path::Path;
use std::process::ExitCode;

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use serde_json::{Value, json};

use crate::registration::point_io::{PointSet, parse};

/// Registration on files: point sets (CSV, PLY) and volumes (NIfTI); JSON on stdout.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Landmarks with known correspondence (book §5.2): the transform moving → fixed, the
    /// FRE and each landmark's residual. Pairs by order, or by a name column in both files.
    /// Exit 1 when --max-fre is exceeded.
    Landmark(landmark::Args),
    /// Iterative closest points (book §5.2.1): the moving points onto the fixed surface.
    Icp(icp::Args),
    /// Hand-eye calibration A X = Y B (book §5.6): from flange poses (robot_from_flange) and
    /// the tracker's marker poses (camera_from_marker), X = flange_from_marker and
    /// Y = robot_from_camera. Rows pair by order; a tracker file of points (x y z) gives the
    /// position-only calibration (Y and X's translation).
    Handeye(handeye::Args),
    /// Rigid registration of two volumes by mutual information (book §5.4): the moving
    /// volume (e.g. an MR) onto the fixed one (e.g. a CT), both NIfTI.
    Mi(mi::Args),
    /// A 2-D deformation from landmark pairs (book §5.5): a thin-plate spline or the book's
    /// cubic taking the moving (measured) points onto the fixed (true) ones, e.g. a C-arm's
    /// distortion correction from a calibration grid (Example 5.7). JSON: the residuals, the
    /// leave-one-out error, and the warped `--apply` points.
    Warp(warp::Args),
    /// Write a worked example to try these commands on, into a folder: a head-like surface
    /// (head_surface.ply), digitised points (digitised.csv) and named landmarks
    /// (landmarks_fixed.csv, landmarks_moving.csv) in an offset frame, hand-eye poses
    /// (handeye_robot.csv, handeye_tracker.csv), a CT and its MR twin moved (ct.nii.gz,
    /// mr.nii.gz), and the truth of each (truth.json).
    Example(example::Args),
}

/// Runs `medrob register …`.
pub fn main(c: Command) -> ExitCode {
    match c {
        Command::Landmark(a) => landmark::main(a),
        Command::Icp(a) => icp::main(a),
        Command::Handeye(a) => handeye::main(a),
        Command::Mi(a) => mi::main(a),
        Command::Warp(a) => warp::main(a),
        Command::Example(a) => example::main(a),
    }
}

/// Point files may be this large.
const MAX_POINT_FILE_BYTES: u64 = 1 << 30;

/// Reads a point file, the error naming it (and the line).
pub fn read_points(flag: &str, path: &Path) -> Result<PointSet, String> {
    let shown = path.display();
    let bytes = crate::assets::read_data_file(path, MAX_POINT_FILE_BYTES)
        .map_err(|e| format!("{flag} {shown}: {e}"))?;
    parse(&bytes).map_err(|e| match e.line {
        Some(l) => format!("{flag} {shown}:{l}: {}", e.what),
        None => format!("{flag} {shown}: {}", e.what),
    })
}

/// Fixed and moving landmarks paired, with their names.
pub(crate) type PairedLandmarks = (Vec<Point3<f64>>, Vec<Point3<f64>>, Vec<String>);

/// The transform `fixed ≈ R · moving + t` in the forms a user may want.
pub(crate) fn transform_json(r: &Rotation3<f64>, t: &Vector3<f64>) -> Value {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| m[(i, j)]).collect())
        .collect();
    let q = UnitQuaternion::from_rotation_matrix(r);
    let (axis_angle, angle) = q
        .axis_angle()
        .map(|(a, ang)| (vec![a.x, a.y, a.z], ang.to_degrees()))
        .unwrap_or((vec![0.0, 0.0, 1.0], 0.0));
    json!({
        "matrix": rows,
        "translation": [t.x, t.y, t.z],
        "quaternion_wxyz": [q.w, q.i, q.j, q.k],
        "rotation_axis": axis_angle,
        "rotation_angle_deg": angle,
        "euler_zyz_deg": euler_zyz_deg(r.matrix()),
    })
}

/// z, y′, z″ Euler angles (book ch. 2 convention; spec §13.18), degrees.
fn euler_zyz_deg(m: &Matrix3<f64>) -> [f64; 3] {
    let beta = m[(2, 2)].clamp(-1.0, 1.0).acos();
    let (alpha, gamma) = if beta.sin().abs() > 1e-12 {
        (m[(1, 2)].atan2(m[(0, 2)]), m[(2, 1)].atan2(-m[(2, 0)]))
    } else if m[(2, 2)] > 0.0 {
        (m[(1, 0)].atan2(m[(0, 0)]), 0.0)
    } else {
        ((-m[(1, 0)]).atan2(-m[(0, 0)]), 0.0)
    };
    [alpha.to_degrees(), beta.to_degrees(), gamma.to_degrees()]
}

/// Pairs the two landmark sets: by name when both name their points, by order otherwise.
pub(crate) fn pair_landmarks(
    fixed: &PointSet,
    moving: &PointSet,
) -> Result<PairedLandmarks, String> {
    if fixed.dim != moving.dim {
        return Err(format!(
            "the fixed set is {}-D and the moving set {}-D",
            fixed.dim, moving.dim
        ));
    }
    match (&fixed.labels, &moving.labels) {
        (Some(fl), Some(ml)) => {
            let mut a = Vec::new();
            let mut b = Vec::new();
            let mut names = Vec::new();
            for (i, name) in fl.iter().enumerate() {
                let Some(j) = ml.iter().position(|m| m == name) else {
                    return Err(format!(
                        "--moving has no landmark named `{name}` (the fixed set's point {})",
                        i + 1
                    ));
                };
                a.push(fixed.points[i]);
                b.push(moving.points[j]);
                names.push(name.clone());
            }
            if let Some(extra) = ml.iter().find(|m| !fl.contains(m)) {
                return Err(format!("--fixed has no landmark named `{extra}`"));
            }
            Ok((a, b, names))
        }
        _ => {
            if fixed.points.len() != moving.points.len() {
                return Err(format!(
                    "{} fixed points but {} moving points: landmarks pair by order (or by a name column in both files)",
                    fixed.points.len(),
                    moving.points.len()
                ));
            }
            let names = (1..=fixed.points.len()).map(|i| format!("#{i}")).collect();
            Ok((fixed.points.clone(), moving.points.clone(), names))
        }
    }
}

pub(crate) fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Parses `--init`: "tx ty tz rz ry rx" (translation in the sets' unit, R = Rz·Ry·Rx in
/// degrees), 16 numbers (a row-major 4 × 4 matrix), or a JSON file with a `transform`
/// (the output of `register landmark` or `register icp`).
pub fn parse_init(text: &str) -> Result<Isometry3<f64>, String> {
    let path = Path::new(text.trim());
    if path.is_file() {
        let body = crate::assets::read_text_file(path, 1 << 20)
            .map_err(|e| format!("--init {}: {e}", path.display()))?;
        let v: Value = serde_json::from_str(&body)
            .map_err(|e| format!("--init {}: not JSON: {e}", path.display()))?;
        let m = v
            .pointer("/transform/matrix")
            .and_then(Value::as_array)
            .ok_or_else(|| {
                format!(
                    "--init {}: no transform.matrix (the output of medrob register)",
                    path.display()
                )
            })?;
        let nums: Vec<f64> = m
            .iter()
            .filter_map(Value::as_array)
            .flatten()
            .filter_map(Value::as_f64)
            .collect();
        return matrix_init(&nums).map_err(|e| format!("--init {}: {e}", path.display()));
    }
    let nums: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && v.abs() <= 1e9)
                .ok_or_else(|| {
                    format!(
                        "--init \"{}\": `{}` is not a finite number (nor is the text a file)",
                        crate::text::escape(text),
                        crate::text::escape(w)
                    )
                })
        })
        .collect::<Result<_, _>>()?;
    match nums.len() {
        6 => {
            let r = Rotation3::from_axis_angle(&Vector3::z_axis(), nums[3].to_radians())
                * Rotation3::from_axis_angle(&Vector3::y_axis(), nums[4].to_radians())
                * Rotation3::from_axis_angle(&Vector3::x_axis(), nums[5].to_radians());
            Ok(Isometry3::from_parts(
                Translation3::new(nums[0], nums[1], nums[2]),
                UnitQuaternion::from_rotation_matrix(&r),
            ))
        }
        16 => matrix_init(&nums).map_err(|e| format!("--init: {e}")),
        n => Err(format!(
            "--init \"{}\": {n} numbers; give \"tx ty tz rz ry rx\" (deg), 16 numbers of a 4×4 matrix, or a JSON file from medrob register",
            crate::text::escape(text)
        )),
    }
}

fn matrix_init(n: &[f64]) -> Result<Isometry3<f64>, String> {
    if n.len() != 16 || !n.iter().all(|v| v.is_finite()) {
        return Err("a 4×4 matrix needs 16 finite numbers".into());
    }
    let m = Matrix3::new(n[0], n[1], n[2], n[4], n[5], n[6], n[8], n[9], n[10]);
    let t = Vector3::new(n[3], n[7], n[11]);
    if (m.transpose() * m - Matrix3::identity()).amax() > 1e-6 || m.determinant() < 0.0 {
        return Err(
            "the 3×3 part is not a rotation (orthonormal with determinant +1, to 1e-6)".into(),
        );
    }
    if n[12].abs() > 1e-9 || n[13].abs() > 1e-9 || n[14].abs() > 1e-9 || (n[15] - 1.0).abs() > 1e-9
    {
        return Err("the last row is not 0 0 0 1".into());
    }
    let r = Rotation3::from_matrix(&m);
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_forms_agree_and_bad_ones_are_named() {
        let a = parse_init("1 2 3 30 -10 5").unwrap();
        let m = a.to_homogeneous();
        let text: Vec<String> = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| m[(i, j)].to_string())
            .collect();
        let b = parse_init(&text.join(" ")).unwrap();
        assert!((a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12);
        for bad in [
            "1 2 3",
            "1 2 3 nan 0 0",
            "2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1",
            "x",
        ] {
            assert!(parse_init(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn euler_zyz_round_trips() {
        for (a, b, g) in [(30.0, 40.0, -20.0), (-170.0, 10.0, 100.0), (0.0, 0.0, 0.0)] {
            let r = Rotation3::from_axis_angle(&Vector3::z_axis(), f64::to_radians(a))
                * Rotation3::from_axis_angle(&Vector3::y_axis(), f64::to_radians(b))
                * Rotation3::from_axis_angle(&Vector3::z_axis(), f64::to_radians(g));
            let e = euler_zyz_deg(r.matrix());
            let back = Rotation3::from_axis_angle(&Vector3::z_axis(), e[0].to_radians())
                * Rotation3::from_axis_angle(&Vector3::y_axis(), e[1].to_radians())
                * Rotation3::from_axis_angle(&Vector3::z_axis(), e[2].to_radians());
            assert!(
                (back.matrix() - r.matrix()).amax() < 1e-12,
                "{a} {b} {g}: {e:?}"
            );
        }
    }
}
