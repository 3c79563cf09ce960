//! Small text tables medrob reads beside point sets (spec registration.md §11): rows of
//! numbers (pose files for hand-eye calibration, N-localizer boxes), each error naming its
//! line and column.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// One row of a pose file: a full pose, or a position only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseRow {
    /// A rigid pose.
    Pose(Isometry3<f64>),
    /// A tracked point (a single LED, a lead ball).
    Point(Vector3<f64>),
}

/// A rotation read from a file is accepted this far from orthonormal, then projected.
const ROTATION_TOLERANCE: f64 = 1e-3;

/// Rows of numbers, each with its 1-based line number.
pub type NumericRows = Vec<(usize, Vec<f64>)>;

/// The numeric rows of a small table file (pose files, frame boxes): fields split at commas,
/// semicolons, tabs or spaces; `#` starts a comment; blank lines skipped; a first row with
/// no number is a header. Each row with its 1-based line number; a field that is not a
/// finite number below `max_abs` is an error naming its line and column.
pub fn numeric_rows(text: &str, max_abs: f64) -> Result<NumericRows, (usize, String)> {
    let mut rows = Vec::new();
    let mut seen_data = false;
    for (k, raw) in text.lines().enumerate() {
        let line_no = k + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line
            .split([',', ';', '\t', ' '])
            .filter(|f| !f.is_empty())
            .collect();
        let parsed: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        if !seen_data && parsed.iter().all(Option::is_none) {
            continue; // a header
        }
        seen_data = true;
        let mut v = Vec::with_capacity(fields.len());
        for (c, (f, x)) in fields.iter().zip(&parsed).enumerate() {
            match x {
                Some(x) if x.is_finite() && x.abs() < max_abs => v.push(*x),
                Some(_) => {
                    return Err((
                        line_no,
                        format!(
                            "column {}: `{f}` is not a finite number below {max_abs:e}",
                            c + 1
                        ),
                    ));
                }
                None => return Err((line_no, format!("column {}: `{f}` is not a number", c + 1))),
            }
        }
        rows.push((line_no, v));
    }
    Ok(rows)
}

/// Parses a pose file: one pose per row, `x y z qw qx qy qz` (7 numbers), a row-major 3 × 4
/// or 4 × 4 matrix (12 or 16), or `x y z` (a position only). Fields split at commas,
/// semicolons, tabs or spaces; `#` starts a comment; a first row that is not numbers is a
/// header. Quaternions within 1e-3 of unit length and matrices within 1e-3 of a rotation
/// are normalised; others are errors.
pub fn parse_pose_file(text: &str) -> Result<Vec<PoseRow>, (usize, String)> {
    let mut rows = Vec::new();
    for (line_no, v) in numeric_rows(text, 1e12)? {
        let row = match v.len() {
            3 => PoseRow::Point(Vector3::new(v[0], v[1], v[2])),
            7 => {
                let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
                if (q.norm() - 1.0).abs() > ROTATION_TOLERANCE {
                    return Err((
                        line_no,
                        format!(
                            "the quaternion (qw qx qy qz) = ({} {} {} {}) has norm {:.6}, not 1",
                            v[3],
                            v[4],
                            v[5],
                            v[6],
                            q.norm()
                        ),
                    ));
                }
                PoseRow::Pose(Isometry3::from_parts(
                    Translation3::new(v[0], v[1], v[2]),
                    UnitQuaternion::from_quaternion(q),
                ))
            }
            12 | 16 => {
                if v.len() == 16
                    && (v[12].abs() + v[13].abs() + v[14].abs() + (v[15] - 1.0).abs()) > 1e-9
                {
                    return Err((line_no, "the last matrix row must be 0 0 0 1".into()));
                }
                let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
                let off = (r.transpose() * r - Matrix3::identity()).amax();
                if off > ROTATION_TOLERANCE || r.determinant() <= 0.0 {
                    return Err((
                        line_no,
                        format!(
                            "the 3 × 3 part is not a rotation (‖RᵀR − I‖max = {off:.2e}, det = {:.4})",
                            r.determinant()
                        ),
                    ));
                }
                let r = super::handeye::nearest_rotation(&r);
                PoseRow::Pose(Isometry3::from_parts(
                    Translation3::new(v[3], v[7], v[11]),
                    UnitQuaternion::from_matrix(&r),
                ))
            }
            n => {
                return Err((
                    line_no,
                    format!(
                        "{n} numbers; a row is `x y z qw qx qy qz` (7), a row-major 3 × 4 or 4 × 4 matrix (12, 16), or `x y z` (3)"
                    ),
                ));
            }
        };
        rows.push(row);
    }
    if rows.is_empty() {
        return Err((0, "no poses".into()));
    }
    Ok(rows)
}
