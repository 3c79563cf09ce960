//! Hand-eye calibration `A X = Y B` (book §5.6, eqs. 5.29–5.38, Ex. 5.11; spec
//! registration.md §8): the flange poses `A_i = robot_from_flange` (kinematics) and the
//! tracker's marker poses `B_i = camera_from_marker` give the two unknowns
//! `X = flange_from_marker` and `Y = robot_from_camera`.
//!
//! The twelve entries of the top three rows of X and Y are solved as one linear system
//! (24 unknowns, 12 rows per pose), either in the book's form `A_i X B_i⁻¹ = Y` (eq. 5.38) or
//! in the spec's direct form `A_i X − Y B_i = 0` (§8.4), which does not multiply the
//! tracker's orientation noise by the camera–marker distance (errata §13 item 16). The
//! default solver is an SVD least-squares solve; the book's ART (Kaczmarz, Ex. 1.3) is the
//! book-faithful option. Lengths are divided by the poses' RMS translation before solving,
//! so the system is well conditioned in any unit (errata item 17) and the rank test is
//! unit-free. The linear rotations are then made orthonormal (SVD polar projection by
//! default; Gram–Schmidt or the book's 12-convention Euler median, Ex. 5.11) and the
//! translations re-solved with the rotations fixed. A position-only marker (one LED, a lead
//! ball in ultrasound) fixes Y and the translation of X (§8.5).

use std::fmt;

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::seq::SliceRandom;

use crate::math::linear::kaczmarz_sweep;
use crate::math::rotation::{rot_x, rot_y, rot_z};

/// A singular value below this fraction of the largest counts as zero (spec TV-HE-4).
pub const RANK_TOLERANCE: f64 = 1e-10;

/// Which linear system is solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formulation {
    /// `A_i X C_i = Y` with `C_i = B_i⁻¹` (book eq. 5.38).
    Book,
    /// `A_i X − Y B_i = 0` (spec §8.4), the default.
    Direct,
}

/// How the linear system is solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solver {
    /// SVD least squares (the default).
    LeastSquares,
    /// The book's ART (Kaczmarz row projections, Ex. 1.3 eq. 1.9) from x = 0, rows in a
    /// random order each sweep, until the residual norm changes by less than 1e-15 of the
    /// right-hand side or `sweeps` is reached. On noisy (inconsistent) data it cycles near,
    /// not at, the least-squares solution (spec §8.3).
    Art {
        /// The sweep cap.
        sweeps: usize,
        /// The seed of the row orders.
        seed: u64,
    },
}

/// How the linear estimate of a rotation is made a rotation (book Ex. 5.11, spec §8.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orthonormalisation {
    /// The Frobenius-nearest rotation `U diag(1, 1, det(UVᵀ)) Vᵀ` (the default).
    Svd,
    /// Gram–Schmidt on the columns in order 1, 2, 3 (the book's baseline).
    GramSchmidt,
    /// The book's proposal: angles read with each of the 12 Euler/Cardan conventions, each
    /// rebuilt, converted to zxz, and the per-angle median rebuilt.
    EulerMedian,
}

/// Options of [`hand_eye`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandEyeOptions {
    /// The linear system.
    pub formulation: Formulation,
    /// Its solver.
    pub solver: Solver,
    /// How the rotations are made orthonormal.
    pub orthonormalisation: Orthonormalisation,
    /// The weight of the 9 rotation rows against the 3 translation rows, as a length in the
    /// poses' unit (spec §8.4 "optional weighting" w). None: 1/1000 of the poses' RMS
    /// translation for least squares (≈ the spec's w = 1 mm for poses about a metre away,
    /// so the rotations come mostly from the tracked positions, which the spec's Monte Carlo
    /// found best at 0.1° tracker orientation noise), and the RMS translation itself for
    /// ART (the metre scaling of spec §8.3 under which ART converges).
    pub rotation_weight: Option<f64>,
}

impl Default for HandEyeOptions {
    fn default() -> Self {
        Self {
            formulation: Formulation::Direct,
            solver: Solver::LeastSquares,
            orthonormalisation: Orthonormalisation::Svd,
            rotation_weight: None,
        }
    }
}

/// Why no calibration was computed.
#[derive(Clone, Debug, PartialEq)]
pub enum HandEyeError {
    /// A pose count mismatch or too few poses to try.
    Counts {
        /// Robot poses given.
        robot: usize,
        /// Tracker poses (or points) given.
        tracker: usize,
    },
    /// An option out of range.
    Options(String),
    /// A pose with a non-finite entry, or a rotation that is not one.
    BadPose {
        /// The pose (0-based).
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// The system's rank is below the unknowns (spec TV-HE-1 n = 2, TV-HE-3 n = 4).
    UnderDetermined {
        /// The numerical rank.
        rank: usize,
        /// The unknowns (24, or 15 position-only).
        unknowns: usize,
        /// Which condition of spec §8.3 fails.
        why: String,
    },
    /// Every flange pose rotates about one point (spec TV-HE-4): `t_A = R_A u + v`.
    DegeneratePivot {
        /// The numerical rank.
        rank: usize,
        /// The unknowns.
        unknowns: usize,
        /// The common point, robot coordinates.
        pivot: Vector3<f64>,
    },
}

impl fmt::Display for HandEyeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Counts { robot, tracker } => write!(
                f,
                "{robot} robot poses but {tracker} tracker poses: they pair by order, one per robot pose"
            ),
            Self::Options(what) => write!(f, "{what}"),
            Self::BadPose { index, what } => write!(f, "pose {}: {what}", index + 1),
            Self::UnderDetermined {
                rank,
                unknowns,
                why,
            } => {
                write!(
                    f,
                    "under-determined: rank {rank} of {unknowns} unknowns ({why})"
                )
            }
            Self::DegeneratePivot {
                rank,
                unknowns,
                pivot,
            } => write!(
                f,
                "pose set degenerate: common pivot (every flange pose rotates about the point ({:.3}, {:.3}, {:.3}) in robot coordinates; rank {rank} of {unknowns}): move the flange to positions that are not on one sphere about a point",
                pivot.x, pivot.y, pivot.z
            ),
        }
    }
}

impl std::error::Error for HandEyeError {}

/// The residual of one pose: the marker origin as the robot sees it (`A X`) against the
/// tracker (`Y B`), and the angle between the two marker orientations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseResidual {
    /// ‖t_A + R_A t_X − R_Y t_B − t_Y‖, the input's length unit.
    pub position: f64,
    /// ∠(R_A R_X, R_Y R_B) (rad); 0 for position-only data.
    pub angle: f64,
}

/// A hand-eye calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct HandEye {
    /// `X = flange_from_marker` (translation zero-filled for position-only data).
    pub flange_from_marker: Isometry3<f64>,
    /// `Y = robot_from_camera`.
    pub robot_from_camera: Isometry3<f64>,
    /// The linear solution's rotation of X before orthonormalisation (zero for position-only).
    pub linear_rx: Matrix3<f64>,
    /// The linear solution's rotation of Y before orthonormalisation.
    pub linear_ry: Matrix3<f64>,
    /// The rank of the linear system.
    pub rank: usize,
    /// Its unknowns (24, or 15 position-only).
    pub unknowns: usize,
    /// σ_min / σ_max of the (length-scaled) system.
    pub singular_ratio: f64,
    /// ART sweeps made (0 for least squares).
    pub sweeps: usize,
    /// Per pose, with the final (orthonormal) X and Y.
    pub residuals: Vec<PoseResidual>,
}

impl HandEye {
    /// RMS of the position residuals.
    pub fn rms_position(&self) -> f64 {
        rms(self.residuals.iter().map(|r| r.position))
    }

    /// RMS of the angle residuals (rad).
    pub fn rms_angle(&self) -> f64 {
        rms(self.residuals.iter().map(|r| r.angle))
    }
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

fn check_pose(i: usize, p: &Isometry3<f64>) -> Result<(), HandEyeError> {
    let q = p.rotation.quaternion();
    let finite = p
        .translation
        .vector
        .iter()
        .chain(q.coords.iter())
        .all(|v| v.is_finite());
    if !finite {
        return Err(HandEyeError::BadPose {
            index: i,
            what: "a non-finite entry".into(),
        });
    }
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(HandEyeError::BadPose {
            index: i,
            what: format!("the rotation is not a unit quaternion (norm {})", q.norm()),
        });
    }
    Ok(())
}

/// The length that makes the poses' translations O(1): their RMS norm (1 if all are zero).
fn length_scale<'a>(ts: impl Iterator<Item = &'a Vector3<f64>>) -> f64 {
    let l = rms(ts.map(|t| t.norm()));
    if l > 0.0 && l.is_finite() { l } else { 1.0 }
}

/// `vec(R_Y t) = (tᵀ ⊗ I₃) vec(R_Y)`: the 3 × 9 block of a vector times an unknown rotation.
fn times_vector(t: &Vector3<f64>) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 3, t.as_slice()).kronecker(&DMatrix::identity(3, 3))
}

fn dm(m: &Matrix3<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(3, 3, m.as_slice())
}

/// The rows of one pose: 9 rotation and 3 translation rows over
/// `[vec(R_X), t_X, vec(R_Y), t_Y]` (spec §8.3 / §8.4, vec = column stacking).
fn pose_rows(
    form: Formulation,
    ra: &Matrix3<f64>,
    ta: &Vector3<f64>,
    rb: &Matrix3<f64>,
    tb: &Vector3<f64>,
) -> (DMatrix<f64>, DVector<f64>) {
    let mut m = DMatrix::zeros(12, 24);
    let mut rhs = DVector::zeros(12);
    let i3 = DMatrix::<f64>::identity(3, 3);
    let ra_d = dm(ra);
    match form {
        Formulation::Book => {
            // C = B⁻¹: R_C = R_Bᵀ, t_C = −R_Bᵀ t_B.
            let rc = rb.transpose();
            let tc = -(rc * tb);
            m.view_mut((0, 0), (9, 9))
                .copy_from(&dm(&rc.transpose()).kronecker(&ra_d));
            m.view_mut((0, 12), (9, 9))
                .copy_from(&(-DMatrix::<f64>::identity(9, 9)));
            m.view_mut((9, 0), (3, 9))
                .copy_from(&DMatrix::from_row_slice(1, 3, tc.as_slice()).kronecker(&ra_d));
            m.view_mut((9, 9), (3, 3)).copy_from(&ra_d);
            m.view_mut((9, 21), (3, 3)).copy_from(&(-&i3));
        }
        Formulation::Direct => {
            m.view_mut((0, 0), (9, 9)).copy_from(&i3.kronecker(&ra_d));
            m.view_mut((0, 12), (9, 9))
                .copy_from(&(-dm(&rb.transpose()).kronecker(&i3)));
            m.view_mut((9, 9), (3, 3)).copy_from(&ra_d);
            m.view_mut((9, 12), (3, 9)).copy_from(&(-times_vector(tb)));
            m.view_mut((9, 21), (3, 3)).copy_from(&(-&i3));
        }
    }
    rhs.rows_mut(9, 3).copy_from(&(-ta));
    (m, rhs)
}

/// Rank, σ_min/σ_max and the least-squares solution of `m z = b`.
///
/// The rank comes from the singular values; the solution of a full-rank system from a
/// Householder QR (`R z = Qᵀ b`), which keeps the accuracy of rows of very different
/// weights where nalgebra's SVD solve lost six digits (TV-HE-1 at the default weight).
fn least_squares(m: &DMatrix<f64>, b: &DVector<f64>) -> (usize, f64, DVector<f64>) {
    let s = m.singular_values();
    let smax = s.iter().cloned().fold(0.0, f64::max);
    let smin = s.iter().cloned().fold(f64::INFINITY, f64::min);
    let rank = s.iter().filter(|&&v| v > RANK_TOLERANCE * smax).count();
    let ratio = if smax > 0.0 { smin / smax } else { 0.0 };
    let n = m.ncols();
    let z = if rank == n && m.nrows() >= n {
        let qr = m.clone().qr();
        let qtb = qr.q().transpose() * b;
        qr.r().solve_upper_triangular(&qtb)
    } else {
        None
    };
    let z = z.unwrap_or_else(|| {
        m.clone()
            .svd(true, true)
            .solve(b, RANK_TOLERANCE * smax)
            .unwrap_or_else(|_| DVector::zeros(n))
    });
    (rank, ratio, z)
}

/// The book's ART on `m z = b` (see [`Solver::Art`]). Returns z and the sweeps made.
fn art(m: &DMatrix<f64>, b: &DVector<f64>, sweeps: usize, seed: u64) -> (DVector<f64>, usize) {
    let mut rng = crate::rng::rng_for(seed, "registration/handeye/art");
    let mut z = DVector::zeros(m.ncols());
    let mut order: Vec<usize> = (0..m.nrows()).collect();
    let tol = 1e-15 * b.norm().max(1e-300);
    let mut last = f64::INFINITY;
    for k in 1..=sweeps {
        order.shuffle(&mut rng);
        kaczmarz_sweep(m, b, &mut z, &order);
        let r = (m * &z - b).norm();
        if (last - r).abs() < tol {
            return (z, k);
        }
        last = r;
    }
    (z, sweeps)
}

fn mat_from(z: &DVector<f64>, at: usize) -> Matrix3<f64> {
    Matrix3::from_column_slice(&z.as_slice()[at..at + 9])
}

fn vec_from(z: &DVector<f64>, at: usize) -> Vector3<f64> {
    Vector3::new(z[at], z[at + 1], z[at + 2])
}

/// Why the system is rank-deficient: too few poses, rotations about one axis, or a common
/// pivot (spec §8.3 "Identifiability").
fn diagnose(
    a: &[Isometry3<f64>],
    rank: usize,
    unknowns: usize,
    min_poses: usize,
    scale: f64,
) -> HandEyeError {
    if a.len() < min_poses {
        return HandEyeError::UnderDetermined {
            rank,
            unknowns,
            why: format!("{} poses; at least {min_poses} are needed", a.len()),
        };
    }
    // Relative rotation axes.
    let r0 = a[0].rotation;
    let axes: Vec<Vector3<f64>> = a[1..]
        .iter()
        .filter_map(|p| (r0.inverse() * p.rotation).axis_angle())
        .filter(|(_, angle)| *angle > 1e-6)
        .map(|(axis, _)| axis.into_inner())
        .collect();
    let two_axes = axes
        .iter()
        .any(|u| axes.iter().any(|v| u.cross(v).norm() > 1e-6));
    if !two_axes {
        return HandEyeError::UnderDetermined {
            rank,
            unknowns,
            why: "the flange rotations do not include two motions about non-parallel axes".into(),
        };
    }
    // A common pivot: t_A = R_A u + v for all poses, a 6-unknown least squares.
    let mut m = DMatrix::zeros(3 * a.len(), 6);
    let mut b = DVector::zeros(3 * a.len());
    for (i, p) in a.iter().enumerate() {
        let r = p.rotation.to_rotation_matrix().into_inner();
        m.view_mut((3 * i, 0), (3, 3)).copy_from(&dm(&r));
        m.view_mut((3 * i, 3), (3, 3))
            .copy_from(&DMatrix::identity(3, 3));
        b.rows_mut(3 * i, 3).copy_from(&p.translation.vector);
    }
    let (_, _, z) = least_squares(&m, &b);
    let fit = (&m * &z - &b).norm() / (a.len() as f64).sqrt();
    if fit < 1e-6 * scale {
        return HandEyeError::DegeneratePivot {
            rank,
            unknowns,
            pivot: Vector3::new(z[3], z[4], z[5]),
        };
    }
    HandEyeError::UnderDetermined {
        rank,
        unknowns,
        why: "the poses do not vary enough".into(),
    }
}

/// Translations with both rotations fixed: `R_A t_X − t_Y = R_Y t_B − t_A` (spec §8.6).
fn translations(
    a: &[Isometry3<f64>],
    tb: &[Vector3<f64>],
    ry: &Matrix3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let mut m = DMatrix::zeros(3 * a.len(), 6);
    let mut b = DVector::zeros(3 * a.len());
    for (i, (p, t)) in a.iter().zip(tb).enumerate() {
        let r = p.rotation.to_rotation_matrix().into_inner();
        m.view_mut((3 * i, 0), (3, 3)).copy_from(&dm(&r));
        m.view_mut((3 * i, 3), (3, 3))
            .copy_from(&(-DMatrix::<f64>::identity(3, 3)));
        b.rows_mut(3 * i, 3)
            .copy_from(&(ry * t - p.translation.vector));
    }
    let (_, _, z) = least_squares(&m, &b);
    (vec_from(&z, 0), vec_from(&z, 3))
}

fn isometry(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r)),
    )
}

/// Solves `A_i X = Y B_i` for X (flange_from_marker) and Y (robot_from_camera) from pairs
/// of flange poses `robot_from_flange[i]` and tracker poses `camera_from_marker[i]`
/// (book §5.6, spec §8.3–§8.4, §8.6).
pub fn hand_eye(
    robot_from_flange: &[Isometry3<f64>],
    camera_from_marker: &[Isometry3<f64>],
    opts: &HandEyeOptions,
) -> Result<HandEye, HandEyeError> {
    let (a, b) = (robot_from_flange, camera_from_marker);
    if a.len() != b.len() || a.is_empty() {
        return Err(HandEyeError::Counts {
            robot: a.len(),
            tracker: b.len(),
        });
    }
    for (i, p) in a.iter().enumerate() {
        check_pose(i, p)?;
    }
    for (i, p) in b.iter().enumerate() {
        check_pose(i, p)?;
    }
    let scale = length_scale(
        a.iter()
            .map(|p| &p.translation.vector)
            .chain(b.iter().map(|p| &p.translation.vector)),
    );
    let weight = match (opts.rotation_weight, opts.solver) {
        (Some(w), _) if w.is_finite() && w > 0.0 => w / scale,
        (Some(w), _) => {
            return Err(HandEyeError::Options(format!(
                "rotation weight {w}: must be a positive length"
            )));
        }
        (None, Solver::LeastSquares) => 1e-3,
        (None, Solver::Art { .. }) => 1.0,
    };
    let n = a.len();
    let mut m = DMatrix::zeros(12 * n, 24);
    let mut rhs = DVector::zeros(12 * n);
    for i in 0..n {
        let ra = a[i].rotation.to_rotation_matrix().into_inner();
        let rb = b[i].rotation.to_rotation_matrix().into_inner();
        let (rows, r) = pose_rows(
            opts.formulation,
            &ra,
            &(a[i].translation.vector / scale),
            &rb,
            &(b[i].translation.vector / scale),
        );
        m.view_mut((12 * i, 0), (12, 24)).copy_from(&rows);
        m.view_mut((12 * i, 0), (9, 24)).scale_mut(weight);
        rhs.rows_mut(12 * i, 12).copy_from(&r);
    }
    let (rank, ratio, z_ls) = least_squares(&m, &rhs);
    if rank < 24 {
        return Err(diagnose(a, rank, 24, 3, scale));
    }
    let (z, sweeps) = match opts.solver {
        Solver::LeastSquares => (z_ls, 0),
        Solver::Art { sweeps, seed } => art(&m, &rhs, sweeps.max(1), seed),
    };
    let linear_rx = mat_from(&z, 0);
    let linear_ry = mat_from(&z, 12);
    let rx = orthonormalise(&linear_rx, opts.orthonormalisation);
    let ry = orthonormalise(&linear_ry, opts.orthonormalisation);
    let tb: Vec<Vector3<f64>> = b.iter().map(|p| p.translation.vector).collect();
    let (tx, ty) = translations(a, &tb, &ry);
    let residuals = a
        .iter()
        .zip(b)
        .map(|(pa, pb)| {
            let ra = pa.rotation.to_rotation_matrix().into_inner();
            let rb = pb.rotation.to_rotation_matrix().into_inner();
            let position =
                (pa.translation.vector + ra * tx - ry * pb.translation.vector - ty).norm();
            let d = (ry * rb).transpose() * ra * rx;
            PoseResidual {
                position,
                angle: rotation_angle(&d),
            }
        })
        .collect();
    Ok(HandEye {
        flange_from_marker: isometry(&rx, &tx),
        robot_from_camera: isometry(&ry, &ty),
        linear_rx,
        linear_ry,
        rank,
        unknowns: 24,
        singular_ratio: ratio,
        sweeps,
        residuals,
    })
}

/// Solves `R_A t_X + t_A = R_Y p_B + t_Y` for Y and the translation of X from flange poses
/// and tracked points (book §5.6 end, errata §13 item 15; spec §8.5): 15 unknowns, 3 rows
/// per pose, at least 5 poses. The rotation of X stays unknown (identity in the answer).
pub fn hand_eye_position_only(
    robot_from_flange: &[Isometry3<f64>],
    camera_points: &[Vector3<f64>],
    orthonormalisation: Orthonormalisation,
) -> Result<HandEye, HandEyeError> {
    let (a, p) = (robot_from_flange, camera_points);
    if a.len() != p.len() || a.is_empty() {
        return Err(HandEyeError::Counts {
            robot: a.len(),
            tracker: p.len(),
        });
    }
    for (i, pa) in a.iter().enumerate() {
        check_pose(i, pa)?;
    }
    if let Some(i) = p.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
        return Err(HandEyeError::BadPose {
            index: i,
            what: "a non-finite tracked point".into(),
        });
    }
    let scale = length_scale(a.iter().map(|q| &q.translation.vector).chain(p.iter()));
    let n = a.len();
    let mut m = DMatrix::zeros(3 * n, 15);
    let mut rhs = DVector::zeros(3 * n);
    let i3 = DMatrix::<f64>::identity(3, 3);
    for i in 0..n {
        let ra = a[i].rotation.to_rotation_matrix().into_inner();
        m.view_mut((3 * i, 0), (3, 3)).copy_from(&dm(&ra));
        m.view_mut((3 * i, 3), (3, 9))
            .copy_from(&(-times_vector(&(p[i] / scale))));
        m.view_mut((3 * i, 12), (3, 3)).copy_from(&(-&i3));
        rhs.rows_mut(3 * i, 3)
            .copy_from(&(-a[i].translation.vector / scale));
    }
    let (rank, ratio, z) = least_squares(&m, &rhs);
    if rank < 15 {
        return Err(diagnose(a, rank, 15, 5, scale));
    }
    let linear_ry = mat_from(&z, 3);
    let ry = orthonormalise(&linear_ry, orthonormalisation);
    let (tx, ty) = translations(a, p, &ry);
    let residuals = a
        .iter()
        .zip(p)
        .map(|(pa, pb)| PoseResidual {
            position: (pa.translation.vector + pa.rotation * tx - ry * pb - ty).norm(),
            angle: 0.0,
        })
        .collect();
    Ok(HandEye {
        flange_from_marker: Isometry3::from_parts(
            Translation3::from(tx),
            UnitQuaternion::identity(),
        ),
        robot_from_camera: isometry(&ry, &ty),
        linear_rx: Matrix3::zeros(),
        linear_ry,
        rank,
        unknowns: 15,
        singular_ratio: ratio,
        sweeps: 0,
        residuals,
    })
}

/// The rotation angle of a rotation matrix (rad), robust near 0 and π.
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let s = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    )
    .norm()
        / 2.0;
    let c = (r.trace() - 1.0) / 2.0;
    s.atan2(c)
}

/// A rotation from a linear estimate (book Ex. 5.11, spec §8.6).
pub fn orthonormalise(m: &Matrix3<f64>, method: Orthonormalisation) -> Matrix3<f64> {
    match method {
        Orthonormalisation::Svd => nearest_rotation(m),
        Orthonormalisation::GramSchmidt => gram_schmidt(m),
        Orthonormalisation::EulerMedian => euler_median(m),
    }
}

/// `U diag(1, 1, det(UVᵀ)) Vᵀ`: the rotation nearest to m in the Frobenius norm.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Matrix3::identity();
    };
    let d = (u * vt).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, if d == 0.0 { 1.0 } else { d })) * vt
}

/// Gram–Schmidt on the columns in order 1, 2, 3. A column that vanishes is replaced by the
/// cross product of the others (or the identity's), so the result is always orthonormal.
pub fn gram_schmidt(m: &Matrix3<f64>) -> Matrix3<f64> {
    let unit = |v: Vector3<f64>| {
        let n = v.norm();
        if n > 1e-300 && n.is_finite() {
            Some(v / n)
        } else {
            None
        }
    };
    let c1 = unit(m.column(0).into_owned()).unwrap_or_else(Vector3::x);
    let v2 = m.column(1) - c1 * c1.dot(&m.column(1));
    let c2 = unit(v2).unwrap_or_else(|| {
        let any = if c1.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (any - c1 * c1.dot(&any)).normalize()
    });
    let v3 = m.column(2) - c1 * c1.dot(&m.column(2)) - c2 * c2.dot(&m.column(2));
    let c3 = unit(v3).unwrap_or_else(|| c1.cross(&c2));
    Matrix3::from_columns(&[c1, c2, c3])
}

/// The 12 conventions of Ex. 5.11: six proper Euler (first = last axis) and six
/// Tait–Bryan, as axis indices (0 = x, 1 = y, 2 = z), `R = R_a(α) R_b(β) R_c(γ)`.
pub const EULER_CONVENTIONS: [[usize; 3]; 12] = [
    [2, 0, 2],
    [0, 1, 0],
    [1, 2, 1],
    [2, 1, 2],
    [0, 2, 0],
    [1, 0, 1],
    [0, 1, 2],
    [1, 2, 0],
    [2, 0, 1],
    [0, 2, 1],
    [2, 1, 0],
    [1, 0, 2],
];

fn axis_rotation(axis: usize, angle: f64) -> Matrix3<f64> {
    match axis {
        0 => rot_x(angle),
        1 => rot_y(angle),
        _ => rot_z(angle),
    }
}

/// `R_a(α) R_b(β) R_c(γ)` for a convention of [`EULER_CONVENTIONS`].
pub fn euler_matrix(axes: [usize; 3], angles: [f64; 3]) -> Matrix3<f64> {
    axis_rotation(axes[0], angles[0])
        * axis_rotation(axes[1], angles[1])
        * axis_rotation(axes[2], angles[2])
}

/// The angles of m in a convention, read from the entries that convention uses (for a
/// non-orthogonal m each convention reads different entries, which is the point of
/// Ex. 5.11). The axes are relabelled to xyz / xyx by the permutation P = [e_a e_b e_c]
/// (c the remaining axis for proper Euler): `R_a(θ) = P R_x(sθ) Pᵀ` with s = det P.
pub fn euler_angles(m: &Matrix3<f64>, axes: [usize; 3]) -> [f64; 3] {
    let proper = axes[0] == axes[2];
    let third = if proper {
        3 - axes[0] - axes[1]
    } else {
        axes[2]
    };
    let mut p = Matrix3::zeros();
    p[(axes[0], 0)] = 1.0;
    p[(axes[1], 1)] = 1.0;
    p[(third, 2)] = 1.0;
    let s = p.determinant();
    let q = p.transpose() * m * p;
    let (a, b, c) = if proper {
        // R_x(a) R_y(b) R_x(c) = [[cb, sb sc, sb cc], [sa sb, ·, ·], [−ca sb, ·, ·]].
        (
            q[(1, 0)].atan2(-q[(2, 0)]),
            q[(0, 0)].clamp(-1.0, 1.0).acos(),
            q[(0, 1)].atan2(q[(0, 2)]),
        )
    } else {
        // R_x(a) R_y(b) R_z(c) = [[cb cc, −cb sc, sb], [·, ·, −sa cb], [·, ·, ca cb]].
        (
            (-q[(1, 2)]).atan2(q[(2, 2)]),
            q[(0, 2)].clamp(-1.0, 1.0).asin(),
            (-q[(0, 1)]).atan2(q[(0, 0)]),
        )
    };
    [s * a, s * b, s * c]
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The book's 12-convention Euler median (Ex. 5.11, spec §8.6 option 2).
pub fn euler_median(m: &Matrix3<f64>) -> Matrix3<f64> {
    const ZXZ: [usize; 3] = [2, 0, 2];
    let triples: Vec<[f64; 3]> = EULER_CONVENTIONS
        .iter()
        .map(|&axes| euler_angles(&euler_matrix(axes, euler_angles(m, axes)), ZXZ))
        .collect();
    let first = triples[0];
    let mut angles = [0.0; 3];
    for (k, angle) in angles.iter_mut().enumerate() {
        let mut comp: Vec<f64> = triples
            .iter()
            .map(|t| first[k] + crate::math::wrap_angle(t[k] - first[k]))
            .collect();
        *angle = median(&mut comp);
    }
    euler_matrix(ZXZ, angles)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    fn pose(xyz: [f64; 3], gamma_z: f64, beta_y: f64, alpha_x: f64) -> Isometry3<f64> {
        let r = rot_z(deg(gamma_z)) * rot_y(deg(beta_y)) * rot_x(deg(alpha_x));
        isometry(&r, &Vector3::from(xyz))
    }

    fn tv_x() -> Isometry3<f64> {
        pose([20.0, -10.0, 50.0], 30.0, -20.0, 10.0)
    }

    fn tv_y() -> Isometry3<f64> {
        pose([1500.0, 200.0, 300.0], 180.0, 0.0, 0.0)
    }

    fn tv_poses() -> Vec<Isometry3<f64>> {
        [
            ([400.0, 0.0, 500.0], 0.0, 0.0, 0.0),
            ([450.0, 100.0, 450.0], 30.0, 10.0, -20.0),
            ([350.0, -150.0, 550.0], -40.0, 25.0, 15.0),
            ([500.0, 50.0, 400.0], 15.0, -30.0, 35.0),
            ([420.0, -60.0, 600.0], 60.0, 20.0, -10.0),
            ([380.0, 120.0, 520.0], -25.0, -15.0, 40.0),
        ]
        .iter()
        .map(|&(p, g, b, a)| pose(p, g, b, a))
        .collect()
    }

    fn tracker(
        a: &[Isometry3<f64>],
        x: &Isometry3<f64>,
        y: &Isometry3<f64>,
    ) -> Vec<Isometry3<f64>> {
        a.iter().map(|ai| y.inverse() * ai * x).collect()
    }

    fn close(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let ra = a.rotation.to_rotation_matrix().into_inner();
        let rb = b.rotation.to_rotation_matrix().into_inner();
        (ra - rb)
            .abs()
            .max()
            .max((a.translation.vector - b.translation.vector).abs().max())
    }

    fn matrix_close(m: &Matrix3<f64>, rows: [[f64; 3]; 3], tol: f64) {
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (m[(i, j)] - rows[i][j]).abs() < tol,
                    "({i},{j}): {} vs {}",
                    m[(i, j)],
                    rows[i][j]
                );
            }
        }
    }

    #[test]
    fn tv_he_1_exact_recovery_in_both_forms_and_the_rank_of_two_poses() {
        let (x, y, a) = (tv_x(), tv_y(), tv_poses());
        let b = tracker(&a, &x, &y);
        let b1 = b[0].to_homogeneous();
        let b6 = b[5].to_homogeneous();
        let want1 = [
            [-0.813798, 0.543838, 0.204874, 1080.0],
            [-0.469846, -0.823173, 0.318796, 210.0],
            [0.342020, 0.163176, 0.925417, 250.0],
        ];
        let want6 = [
            [-0.639318, 0.407358, 0.652175, 1126.788367],
            [0.143561, -0.769999, 0.621684, 120.748780],
            [0.755422, 0.491081, 0.433794, 255.964635],
        ];
        for i in 0..3 {
            for j in 0..4 {
                assert!((b1[(i, j)] - want1[i][j]).abs() < 1e-5, "B1 ({i},{j})");
                assert!((b6[(i, j)] - want6[i][j]).abs() < 1e-5, "B6 ({i},{j})");
            }
        }
        for form in [Formulation::Book, Formulation::Direct] {
            let opts = HandEyeOptions {
                formulation: form,
                ..Default::default()
            };
            let he = hand_eye(&a, &b, &opts).unwrap();
            assert_eq!(he.rank, 24, "{form:?}");
            assert!(
                close(&he.flange_from_marker, &x) < 1e-9,
                "{form:?} X {} ratio {}",
                close(&he.flange_from_marker, &x),
                he.singular_ratio
            );
            assert!(close(&he.robot_from_camera, &y) < 1e-9, "{form:?} Y");
            assert!(he.rms_position() < 1e-9 && he.rms_angle() < 1e-9);
            // Noise-free, the linear rotations are already rotations.
            let rx = x.rotation.to_rotation_matrix().into_inner();
            assert!((he.linear_rx - rx).abs().max() < 1e-9);
            match hand_eye(&a[..2], &b[..2], &opts) {
                Err(HandEyeError::UnderDetermined {
                    rank: 21,
                    unknowns: 24,
                    ..
                }) => {}
                other => panic!("{form:?}, two poses: {other:?}"),
            }
        }
        // ART (lengths scaled) agrees with the least-squares solve.
        let ls = hand_eye(&a, &b, &HandEyeOptions::default()).unwrap();
        let art = hand_eye(
            &a,
            &b,
            &HandEyeOptions {
                solver: Solver::Art {
                    sweeps: 5000,
                    seed: 1,
                },
                ..Default::default()
            },
        )
        .unwrap();
        assert!(art.sweeps > 1);
        assert!((art.linear_rx - ls.linear_rx).abs().max() < 1e-8, "ART R_X");
        assert!((art.linear_ry - ls.linear_ry).abs().max() < 1e-8, "ART R_Y");
        assert!(close(&art.flange_from_marker, &ls.flange_from_marker) < 1e-6);
        assert!(close(&art.robot_from_camera, &ls.robot_from_camera) < 1e-6);
        // The AX = XB reduction holds on the same data (spec §8.2).
        let (a1, a2, b1, b2) = (a[0], a[1], b[0], b[1]);
        let lhs = (a2.inverse() * a1 * x).to_homogeneous();
        let rhs = (x * b2.inverse() * b1).to_homogeneous();
        assert!((lhs - rhs).abs().max() < 1e-9);
    }

    /// TV-HE-2 trial set-up: 20 random poses, tracker noise 0.1 mm and 0.1°.
    fn noisy_trial(
        rng: &mut impl rand::Rng,
        x: &Isometry3<f64>,
        y: &Isometry3<f64>,
    ) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
        let a: Vec<Isometry3<f64>> = (0..20)
            .map(|_| {
                let g = rng.random_range(-40.0..40.0);
                let b = rng.random_range(-40.0..40.0);
                let al = rng.random_range(-40.0..40.0);
                pose(
                    [
                        rng.random_range(300.0..550.0),
                        rng.random_range(-200.0..200.0),
                        rng.random_range(350.0..650.0),
                    ],
                    g,
                    b,
                    al,
                )
            })
            .collect();
        let b: Vec<Isometry3<f64>> = tracker(&a, x, y)
            .into_iter()
            .map(|p| {
                let mut n = |s: f64| -> Vector3<f64> {
                    Vector3::from_fn(|_, _| {
                        let z: f64 = StandardNormal.sample(&mut *rng);
                        z * s
                    })
                };
                let dt = n(0.1);
                let w = n(deg(0.1));
                Isometry3::from_parts(
                    Translation3::from(p.translation.vector + dt),
                    UnitQuaternion::from_scaled_axis(w) * p.rotation,
                )
            })
            .collect();
        (a, b)
    }

    #[test]
    fn tv_he_2_noise_monte_carlo_direct_form_within_bounds_book_form_worse() {
        let (x, y) = (tv_x(), tv_y());
        let mut rng = crate::rng::rng_for(2, "tv_he_2");
        let mut worst = [0.0f64; 5];
        let (mut book_tx, mut direct_tx) = (0.0, 0.0);
        for _ in 0..100 {
            let (a, b) = noisy_trial(&mut rng, &x, &y);
            let direct = hand_eye(&a, &b, &HandEyeOptions::default()).unwrap();
            let book = hand_eye(
                &a,
                &b,
                &HandEyeOptions {
                    formulation: Formulation::Book,
                    ..Default::default()
                },
            )
            .unwrap();
            let dtx = (direct.flange_from_marker.translation.vector - x.translation.vector).norm();
            let dty = (direct.robot_from_camera.translation.vector - y.translation.vector).norm();
            let arx = direct
                .flange_from_marker
                .rotation
                .angle_to(&x.rotation)
                .to_degrees();
            let ary = direct
                .robot_from_camera
                .rotation
                .angle_to(&y.rotation)
                .to_degrees();
            // Validation: the marker origin by A X̂ against Ŷ B on 50 fresh noise-free poses.
            let (fresh, _) = noisy_trial(&mut rng, &x, &y);
            let fresh: Vec<Isometry3<f64>> = fresh
                .into_iter()
                .chain(noisy_trial(&mut rng, &x, &y).0)
                .take(50)
                .collect();
            let truth_b = tracker(&fresh, &x, &y);
            let val = rms(fresh.iter().zip(&truth_b).map(|(ai, bi)| {
                ((ai * direct.flange_from_marker).translation.vector
                    - (direct.robot_from_camera * bi).translation.vector)
                    .norm()
            }));
            for (w, v) in worst.iter_mut().zip([dtx, arx, ary, dty, val]) {
                *w = w.max(v);
            }
            book_tx +=
                (book.flange_from_marker.translation.vector - x.translation.vector).norm() / 100.0;
            direct_tx += dtx / 100.0;
        }
        let [tx, rx, ry, ty, val] = worst;
        assert!(
            tx < 0.4 && rx < 0.15 && ry < 0.08 && ty < 2.5 && val < 2.0,
            "worst {worst:?}"
        );
        // The book form (errata item 16) is logged, not bounded (spec TV-HE-2). Its lever-arm
        // amplification of orientation noise is mostly undone here because the translations
        // are re-solved with the rotations fixed (spec §8.6), but it stays the worse form.
        eprintln!(
            "TV-HE-2: mean ‖Δt_X‖ book {book_tx:.3} mm, direct {direct_tx:.3} mm; direct worst {worst:?}"
        );
        assert!(
            book_tx > direct_tx,
            "book {book_tx} mm vs direct {direct_tx} mm"
        );
    }

    #[test]
    fn tv_he_3_position_only_recovers_y_and_the_marker_offset() {
        let (x, y, a) = (tv_x(), tv_y(), tv_poses());
        let p: Vec<Vector3<f64>> = tracker(&a, &x, &y)
            .iter()
            .map(|b| b.translation.vector)
            .collect();
        let he = hand_eye_position_only(&a, &p, Orthonormalisation::Svd).unwrap();
        assert_eq!(he.rank, 15);
        assert!(
            (he.flange_from_marker.translation.vector - x.translation.vector)
                .abs()
                .max()
                < 1e-9
        );
        assert!(close(&he.robot_from_camera, &y) < 1e-9);
        match hand_eye_position_only(&a[..4], &p[..4], Orthonormalisation::Svd) {
            Err(HandEyeError::UnderDetermined {
                rank: 12,
                unknowns: 15,
                ..
            }) => {}
            other => panic!("four points: {other:?}"),
        }
    }

    #[test]
    fn tv_he_4_a_common_pivot_is_refused_in_every_form() {
        let (x, y) = (tv_x(), tv_y());
        let u = Vector3::new(30.0, -20.0, 100.0);
        let p0 = Vector3::new(450.0, 0.0, 500.0);
        let mut rng = crate::rng::rng_for(4, "tv_he_4");
        let a: Vec<Isometry3<f64>> = (0..8)
            .map(|_| {
                let r = rot_z(deg(rng.random_range(-40.0..40.0)))
                    * rot_y(deg(rng.random_range(-40.0..40.0)))
                    * rot_x(deg(rng.random_range(-40.0..40.0)));
                isometry(&r, &(p0 - r * u))
            })
            .collect();
        let b = tracker(&a, &x, &y);
        for form in [Formulation::Book, Formulation::Direct] {
            let e = hand_eye(
                &a,
                &b,
                &HandEyeOptions {
                    formulation: form,
                    ..Default::default()
                },
            )
            .unwrap_err();
            match &e {
                HandEyeError::DegeneratePivot {
                    rank: 23,
                    unknowns: 24,
                    pivot,
                } => {
                    assert!((pivot - p0).norm() < 1e-6, "{pivot}");
                }
                other => panic!("{form:?}: {other:?}"),
            }
            assert!(e.to_string().contains("pose set degenerate: common pivot"));
        }
        let p: Vec<Vector3<f64>> = b.iter().map(|q| q.translation.vector).collect();
        match hand_eye_position_only(&a, &p, Orthonormalisation::Svd) {
            Err(HandEyeError::DegeneratePivot {
                rank: 14,
                unknowns: 15,
                ..
            }) => {}
            other => panic!("position-only: {other:?}"),
        }
    }

    #[test]
    fn tv_orth_1_gram_schmidt_svd_and_the_euler_median() {
        let r = rot_z(deg(30.0)) * rot_y(deg(-20.0)) * rot_x(deg(10.0));
        matrix_close(
            &r,
            [
                [0.813798, -0.543838, -0.204874],
                [0.469846, 0.823173, -0.318796],
                [0.342020, 0.163176, 0.925417],
            ],
            1e-6,
        );
        let e = Matrix3::new(0.02, -0.01, 0.015, 0.005, -0.02, 0.01, -0.01, 0.025, 0.0);
        let m = r + e;
        let gs = gram_schmidt(&m);
        matrix_close(
            &gs,
            [
                [0.821193, -0.542901, -0.175788],
                [0.467668, 0.816789, -0.337851],
                [0.327001, 0.195230, 0.924638],
            ],
            1e-6,
        );
        assert!((rotation_angle(&(r.transpose() * gs)).to_degrees() - 2.0515).abs() < 1e-4);
        assert!(((m - gs).norm() - 0.040418).abs() < 1e-6);
        let svd = nearest_rotation(&m);
        matrix_close(
            &svd,
            [
                [0.816630, -0.547249, -0.183397],
                [0.475273, 0.817898, -0.324281],
                [0.327462, 0.177654, 0.928013],
            ],
            1e-6,
        );
        assert!((rotation_angle(&(r.transpose() * svd)).to_degrees() - 1.2790).abs() < 1e-4);
        assert!(((m - svd).norm() - 0.031227).abs() < 1e-6);
        let med = euler_median(&m);
        for q in [gs, svd, med] {
            assert!((q.determinant() - 1.0).abs() < 1e-12);
            assert!((q.transpose() * q - Matrix3::identity()).abs().max() < 1e-12);
        }
        // The median is a rotation near R (logged, not bounded by the spec).
        let med_angle = rotation_angle(&(r.transpose() * med)).to_degrees();
        eprintln!("TV-ORTH-1: Gram–Schmidt 2.0515°, SVD 1.2790°, 12-Euler median {med_angle:.4}°");
        assert!(med_angle < 5.0);
    }

    #[test]
    fn euler_conventions_round_trip_on_rotations() {
        let mut rng = crate::rng::rng_for(5, "euler");
        for _ in 0..200 {
            let r = rot_z(rng.random_range(-3.0..3.0))
                * rot_y(rng.random_range(-1.5..1.5))
                * rot_x(rng.random_range(-3.0..3.0));
            for axes in EULER_CONVENTIONS {
                let back = euler_matrix(axes, euler_angles(&r, axes));
                assert!((back - r).abs().max() < 1e-9, "{axes:?}");
            }
            assert!((euler_median(&r) - r).abs().max() < 1e-9);
        }
    }

    #[test]
    fn bad_poses_are_errors_not_panics() {
        let (x, y, a) = (tv_x(), tv_y(), tv_poses());
        let mut b = tracker(&a, &x, &y);
        assert!(matches!(
            hand_eye(&a, &b[..5], &HandEyeOptions::default()),
            Err(HandEyeError::Counts { .. })
        ));
        assert!(matches!(
            hand_eye(&[], &[], &HandEyeOptions::default()),
            Err(HandEyeError::Counts { .. })
        ));
        b[2].translation.vector.x = f64::NAN;
        assert!(matches!(
            hand_eye(&a, &b, &HandEyeOptions::default()),
            Err(HandEyeError::BadPose { index: 2, .. })
        ));
        // Identical poses: under-determined, not a panic.
        let same = vec![a[0]; 6];
        let bs = tracker(&same, &x, &y);
        assert!(matches!(
            hand_eye(&same, &bs, &HandEyeOptions::default()),
            Err(HandEyeError::UnderDetermined { .. })
        ));
        // Huge lengths scale away.
        let big: Vec<Isometry3<f64>> = a
            .iter()
            .map(|p| {
                Isometry3::from_parts(Translation3::from(p.translation.vector * 1e9), p.rotation)
            })
            .collect();
        let xb = Isometry3::from_parts(Translation3::from(x.translation.vector * 1e9), x.rotation);
        let yb = Isometry3::from_parts(Translation3::from(y.translation.vector * 1e9), y.rotation);
        let he = hand_eye(&big, &tracker(&big, &xb, &yb), &HandEyeOptions::default()).unwrap();
        let err = (he.flange_from_marker.translation.vector - xb.translation.vector).norm();
        assert!(err < 1e-9 * xb.translation.vector.norm(), "{err}");
        assert!(gram_schmidt(&Matrix3::zeros()).determinant() > 0.99);
        assert!((nearest_rotation(&Matrix3::zeros()).determinant() - 1.0).abs() < 1e-9);
    }
}
