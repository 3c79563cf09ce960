//! `medrob register …`: the registration module on a researcher's files (spec
//! registration.md §3–§4). Point sets are CSV or PLY ([`crate::registration::point_io`]);
//! the answers are JSON: the transform that maps the moving (floating) set onto the fixed
//! one, `fixed ≈ R · moving + t`, as a 4 × 4 matrix, a quaternion and zyz Euler angles,
//! with the residuals. Bad files and flags are errors naming the file, line or flag.

use std::path::Path;
use std::time::Instant;

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use serde_json::{Value, json};

use crate::registration::icp::{Direction, IcpOptions, Matcher, Metric, icp};
use crate::registration::landmark::{closed_form_2d, linearised_2d, linearised_3d};
use crate::registration::point_io::{PointSet, parse, write_csv, write_ply};
use crate::registration::{horn, kabsch};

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

/// The transform `fixed ≈ R · moving + t` in the forms a user may want.
fn transform_json(r: &Rotation3<f64>, t: &Vector3<f64>) -> Value {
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

fn solve(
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

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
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
        return Err(format!("--max-fre {m}: must be a positive number"));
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
        super::register_record::write(
            path,
            &super::register_record::RegistrationView {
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

/// The order of the moving landmarks with the least FRE (all n! orders, n ≤ 6).
fn best_order(a: &[Point3<f64>], b: &[Point3<f64>], dim: usize) -> Option<(Vec<usize>, f64)> {
    let n = a.len();
    let mut perm: Vec<usize> = (0..n).collect();
    let mut best: Option<(Vec<usize>, f64)> = None;
    // Heap's algorithm over every order.
    let mut c = vec![0usize; n];
    let mut try_it = |p: &[usize]| {
        let bp: Vec<Point3<f64>> = p.iter().map(|&i| b[i]).collect();
        if let Ok((r, t, _)) = solve(a, &bp, dim, LandmarkMethod::Svd, 1) {
            let e: Vec<f64> = a
                .iter()
                .zip(&bp)
                .map(|(x, y)| (r * y.coords + t - x.coords).norm())
                .collect();
            let f = rms(&e);
            if best.as_ref().is_none_or(|(_, bf)| f < *bf) {
                best = Some((p.to_vec(), f));
            }
        }
    };
    try_it(&perm);
    let mut i = 0;
    while i < n {
        if c[i] < i {
            if i % 2 == 0 {
                perm.swap(0, i);
            } else {
                perm.swap(c[i], i);
            }
            try_it(&perm);
            c[i] += 1;
            i = 0;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    best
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

/// An `icp` request.
#[derive(Clone, Debug)]
pub struct IcpRequest<'a> {
    /// `--fixed` (the surface: PLY or CSV, with normals if it has them).
    pub fixed: &'a Path,
    /// `--moving` (the digitised points).
    pub moving: &'a Path,
    /// `--init`.
    pub init: Option<&'a str>,
    /// `--metric`.
    pub metric: Metric,
    /// `--trim`.
    pub trim: f64,
    /// `--book-direction`: for each fixed point, the nearest moving one.
    pub book_direction: bool,
    /// `--max-iterations`.
    pub max_iterations: usize,
    /// `--moved-out`: the moving set after registration (.ply or .csv).
    pub moved_out: Option<&'a Path>,
    /// `--record`: the registration as a rerun recording.
    pub record: Option<&'a Path>,
}

/// `medrob register icp`.
pub fn run_icp(req: &IcpRequest<'_>) -> Result<Value, String> {
    let init = match req.init {
        Some(s) => parse_init(s)?,
        None => Isometry3::identity(),
    };
    let fixed = read_points("--fixed", req.fixed)?;
    let moving = read_points("--moving", req.moving)?;
    let opts = IcpOptions {
        metric: req.metric,
        direction: if req.book_direction {
            Direction::FixedToFloating
        } else {
            Direction::FloatingToFixed
        },
        trim: req.trim,
        max_iterations: req.max_iterations,
        matcher: Matcher::KdTree,
        ..IcpOptions::default()
    };
    let start = Instant::now();
    let res = icp(
        &fixed.points,
        fixed.normals.as_deref(),
        &moving.points,
        &init,
        &opts,
    )
    .map_err(|e| format!("icp: {e}"))?;
    let secs = start.elapsed().as_secs_f64();
    let moved: Vec<Point3<f64>> = moving
        .points
        .iter()
        .map(|p| res.rotation * p + res.translation)
        .collect();
    if let Some(path) = req.record {
        super::register_record::write(
            path,
            &super::register_record::RegistrationView {
                title: format!(
                    "register icp {} ← {}",
                    req.fixed.display(),
                    req.moving.display()
                ),
                fixed: &fixed.points,
                before: &moving.points,
                after: &moved,
                names: None,
                rms_history: &res.history,
            },
        )?;
    }
    if let Some(out) = req.moved_out {
        let text = if out
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ply"))
        {
            write_ply(&moved, None)
        } else {
            write_csv(&moved)
        };
        std::fs::write(out, text)
            .map_err(|e| format!("--moved-out {}: cannot write: {e}", out.display()))?;
    }
    Ok(json!({
        "metric": req.metric,
        "direction": opts.direction,
        "fixed_points": fixed.points.len(),
        "moving_points": moving.points.len(),
        "fixed_normals": if fixed.normals.is_some() { "from the file" } else if req.metric == Metric::PointToPlane { "PCA of 12 neighbours" } else { "unused" },
        "transform": transform_json(&res.rotation, &res.translation),
        "rms": res.rms,
        "plane_rms": res.plane_rms,
        "iterations": res.iterations,
        "stop": res.stop,
        "pairs": res.pairs,
        "rms_history": res.history,
        "seconds": secs,
    }))
}

/// One row of a pose file: a full pose, or a position only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseRow {
    /// A rigid pose.
    Pose(Isometry3<f64>),
    /// A tracked point (a single LED, a lead ball).
    Point(Vector3<f64>),
}

/// Pose files may be this large.
const MAX_POSE_FILE_BYTES: u64 = 64 << 20;

/// A rotation read from a file is accepted this far from orthonormal, then projected.
const ROTATION_TOLERANCE: f64 = 1e-3;

/// Rows of numbers, each with its 1-based line number.
pub(crate) type NumericRows = Vec<(usize, Vec<f64>)>;

/// The numeric rows of a small table file (pose files, frame boxes): fields split at commas,
/// semicolons, tabs or spaces; `#` starts a comment; blank lines skipped; a first row with
/// no number is a header. Each row with its 1-based line number; a field that is not a
/// finite number below `max_abs` is an error naming its line and column.
pub(crate) fn numeric_rows(text: &str, max_abs: f64) -> Result<NumericRows, (usize, String)> {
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
                let r = crate::registration::handeye::nearest_rotation(&r);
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
    pub options: crate::registration::handeye::HandEyeOptions,
}

/// `medrob register handeye`: X = flange_from_marker and Y = robot_from_camera from
/// `A_i X = Y B_i` (book §5.6, spec §8), with the per-pose residuals.
pub fn run_hand_eye(req: &HandEyeRequest<'_>) -> Result<Value, String> {
    use crate::registration::handeye::{hand_eye, hand_eye_position_only};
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
fn hand_eye_example(dir: &Path, seed: u64) -> Result<Value, String> {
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
        std::fs::write(dir.join(name), text)
            .map_err(|e| format!("--out {}: cannot write {name}: {e}", dir.display()))?;
    }
    Ok(json!({
        "flange_from_marker": transform_json(&x.rotation.to_rotation_matrix(), &x.translation.vector),
        "robot_from_camera": transform_json(&y.rotation.to_rotation_matrix(), &y.translation.vector),
        "tracker_noise": "0.1 mm per axis, 0.1° per axis (spec TV-HE-2)",
    }))
}

/// What `register mi` is asked.
pub struct MiRequest<'a> {
    /// The fixed volume (NIfTI), e.g. the CT.
    pub fixed: &'a Path,
    /// The moving (floating) volume (NIfTI), e.g. the MR.
    pub moving: &'a Path,
    /// The start transform (`--init`), else centres aligned.
    pub init: Option<&'a str>,
    /// The search's options.
    pub options: crate::registration::mutual_information::MiOptions,
    /// Write the moving volume resampled on the fixed grid here (NIfTI).
    pub moved_out: Option<&'a Path>,
    /// `--record`: the middle slices before and after, as a rerun recording.
    pub record: Option<&'a Path>,
}

fn read_volume_checked(
    flag: &str,
    path: &Path,
) -> Result<crate::imaging::volume::Volume<f32>, String> {
    let v = crate::imaging::nifti_io::read_volume(path).map_err(|e| format!("{flag} {e}"))?;
    let bad = v.data().iter().filter(|x| !x.is_finite()).count();
    if bad > 0 {
        return Err(format!(
            "{flag} {}: {bad} voxels are not finite numbers (NaN or infinite); replace them (e.g. by the background value) first",
            path.display()
        ));
    }
    Ok(v)
}

/// `medrob register mi`: rigid registration of two volumes by mutual information (book
/// §5.4, spec §6): the transform `fixed ≈ T · moving` in world mm, the MI before and after,
/// the joint histogram's gray-level correspondence (Fig. 5.11).
pub fn run_mi(req: &MiRequest<'_>) -> Result<Value, String> {
    use crate::registration::mutual_information::{register, resample_onto};
    let fixed = read_volume_checked("--fixed", req.fixed)?;
    let moving = read_volume_checked("--moving", req.moving)?;
    let init = req.init.map(parse_init).transpose()?;
    let start = Instant::now();
    let r =
        register(&fixed, &moving, init.as_ref(), &req.options).map_err(|e| format!("mi: {e}"))?;
    let secs = start.elapsed().as_secs_f64();
    if req.moved_out.is_some() || req.record.is_some() {
        let moved = resample_onto(&fixed, &moving, &r.fixed_from_floating, 0.0)
            .map_err(|e| format!("--moved-out: {e}"))?;
        if let Some(out) = req.moved_out {
            crate::imaging::nifti_io::write_volume(out, &moved)
                .map_err(|e| format!("--moved-out {e}"))?;
        }
        if let Some(path) = req.record {
            let before = resample_onto(&fixed, &moving, &r.start, 0.0)
                .map_err(|e| format!("--record: {e}"))?;
            super::register_record::write_volumes(
                path,
                &super::register_record::VolumeView {
                    title: format!(
                        "register mi {} ← {}",
                        req.fixed.display(),
                        req.moving.display()
                    ),
                    fixed: &fixed,
                    before: &before,
                    after: &moved,
                },
            )?;
        }
    }
    let centre = |b: &crate::registration::mutual_information::Binning, k: usize| {
        b.min + (k as f64 + 0.5) * b.width
    };
    let table: Vec<Value> = r
        .histogram
        .correspondence()
        .iter()
        .enumerate()
        .filter_map(|(a, b)| {
            b.map(|b| json!([centre(&r.binning_fixed, a), centre(&r.binning_floating, b)]))
        })
        .collect();
    let [alpha, beta, gamma, tx, ty, tz] = r.params.values;
    Ok(json!({
        "transform": transform_json(&r.fixed_from_floating.rotation.to_rotation_matrix(), &r.fixed_from_floating.translation.vector),
        "parameters": {
            "alpha_x_deg": alpha, "beta_y_deg": beta, "gamma_z_deg": gamma,
            "t_mm": [tx, ty, tz],
            "centre_mm": [r.params.centre.x, r.params.centre.y, r.params.centre.z],
            "what": "T(x) = Rz(γ) Ry(β) Rx(α) (x − centre) + centre + t, moving world → fixed world (spec §6.6)",
        },
        "interpolation": format!("{:?}", req.options.interpolation).to_lowercase(),
        "criterion": format!("{:?}", req.options.criterion).to_lowercase(),
        "mi_start_bits": r.mi_start,
        "mi_bits": r.mi,
        "chi_square": r.chi_square,
        "samples": r.samples,
        "evaluations": r.evaluations,
        "bins": [r.binning_fixed.bins, r.binning_floating.bins],
        "windows": [[r.binning_fixed.min, r.binning_fixed.min + r.binning_fixed.width * r.binning_fixed.bins as f64], [r.binning_floating.min, r.binning_floating.min + r.binning_floating.width * r.binning_floating.bins as f64]],
        "gray_correspondence": table,
        "fixed_dims": fixed.dims(),
        "moving_dims": moving.dims(),
        "seconds": secs,
    }))
}

/// The MI part of `register example`: the head phantom's CT and its MR twin, 64³ at 2 mm,
/// the MR moved by a known transform (spec TV-MI-REG-2).
fn mi_example(dir: &Path, seed: u64) -> Result<Value, String> {
    use crate::registration::mutual_information::{PoseParams, head_ct_mr_pair};
    let truth = PoseParams {
        values: [7.0, -5.0, 4.0, 6.0, -4.0, 8.0],
        centre: Point3::origin(),
    }
    .isometry();
    let (ct, mr) = head_ct_mr_pair(64, 2.0, &truth, seed).map_err(|e| e.to_string())?;
    for (name, v) in [("ct.nii.gz", &ct), ("mr.nii.gz", &mr)] {
        crate::imaging::nifti_io::write_volume(&dir.join(name), v)
            .map_err(|e| format!("--out {e}"))?;
    }
    Ok(transform_json(
        &truth.rotation.to_rotation_matrix(),
        &truth.translation.vector,
    ))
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
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("--out {}: cannot create: {e}", dir.display()))?;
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
    let hand_eye_truth = hand_eye_example(dir, seed)?;
    let mi_truth = mi_example(dir, seed)?;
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
        std::fs::write(&p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
        written.push(p.display().to_string());
    }
    Ok(json!({"written": written, "seed": seed}))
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

    #[test]
    fn a_swapped_landmark_is_found() {
        let b = [
            Point3::new(0.0, 90.0, 0.0),
            Point3::new(-75.0, 0.0, 0.0),
            Point3::new(75.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 100.0),
        ];
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.2);
        let a: Vec<Point3<f64>> = b
            .iter()
            .map(|p| r * p + Vector3::new(5.0, 1.0, 2.0))
            .collect();
        let mut swapped = b.to_vec();
        swapped.swap(1, 2);
        let (order, fre) = best_order(&a, &swapped, 3).unwrap();
        assert_eq!(order, vec![0, 2, 1, 3]);
        assert!(fre < 1e-9);
    }
}
