//! Rotation parametrisations of the book (§2.2, §2.7, Ex. 2.5–2.7, Sol. 2.5/2.7; spec
//! kinematics.md §1): elementary rotations, yaw-pitch-roll, Euler ZYZ, axis-angle,
//! scalar-first quaternions, orientation interpolation and linearised rotations.

use nalgebra::{Matrix3, Vector3};

/// Degenerate-case flag of an angle extraction (gimbal lock, undefined axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Extraction {
    /// All angles determined.
    Regular,
    /// Only a sum or difference of two angles is determined; one was set by convention.
    Degenerate,
}

/// `R(x, θ)` (eq. 2.17).
pub fn rot_x(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// `R(y, θ)` (eq. 2.18).
pub fn rot_y(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// `R(z, θ)` (eq. 2.18).
pub fn rot_z(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Yaw-pitch-roll angles of the book: rotations α about x, then β about y, then γ about z,
/// all about the fixed base axes (§2.2, eq. 2.6). The book calls α "yaw" and γ "roll"
/// (spec K-A18); the fields are named by axis to avoid the clash with aerospace naming.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ypr {
    /// Rotation about x (rad), applied first.
    pub alpha_x: f64,
    /// Rotation about y (rad).
    pub beta_y: f64,
    /// Rotation about z (rad), applied last.
    pub gamma_z: f64,
}

impl Ypr {
    /// `R = R(z,γ) R(y,β) R(x,α)` (eq. 2.46, B.4).
    pub fn matrix(&self) -> Matrix3<f64> {
        rot_z(self.gamma_z) * rot_y(self.beta_y) * rot_x(self.alpha_x)
    }

    /// Extracts the angles from R (B.5–B.11 in a robust form [X]). `beta_branch = +1` gives
    /// β ∈ [−π/2, π/2] (the default), −1 the alternative.
    ///
    /// The book's route (β from n_z, then α and γ from ratios over cβ) breaks down near
    /// β = ±90°: cβ = √(1 − n_z²) is 1e-8 from round-off alone and the ratios are noise. Here
    /// cβ = ±‖(n_x, n_y)‖, γ = atan2(n_y, n_x) and α comes from `R(z,γ)ᵀ R = R(y,β) R(x,α)`,
    /// whose second row is (0, cα, −sα): every angle is exact to round-off and the angles
    /// reproduce R at and near gimbal lock. At gimbal lock (‖(n_x, n_y)‖ < 1e-12) α is set to
    /// `alpha_pref` and γ solved from the determined sum/difference.
    pub fn from_matrix(r: &Matrix3<f64>, beta_branch: f64, alpha_pref: f64) -> (Self, Extraction) {
        let k = if beta_branch < 0.0 { -1.0 } else { 1.0 };
        let (nx, ny, nz) = (r[(0, 0)], r[(1, 0)], r[(2, 0)]);
        let cb = k * nx.hypot(ny);
        let beta = (-nz).atan2(cb);
        if cb.abs() < 1e-12 {
            // β = ±π/2: only α ∓ γ is fixed (B.10–B.11). With α given, R R(x,α)ᵀ = R(z,γ) R(y,β),
            // whose second column is (−sγ, cγ, 0).
            let alpha = alpha_pref;
            let (sa, ca) = alpha.sin_cos();
            let m01 = r[(0, 1)] * ca - r[(0, 2)] * sa;
            let m11 = r[(1, 1)] * ca - r[(1, 2)] * sa;
            return (
                Self {
                    alpha_x: wrap(alpha),
                    beta_y: beta,
                    gamma_z: (-m01).atan2(m11),
                },
                Extraction::Degenerate,
            );
        }
        let gamma = (k * ny).atan2(k * nx);
        let (sg, cg) = gamma.sin_cos();
        let alpha = (sg * r[(0, 2)] - cg * r[(1, 2)]).atan2(cg * r[(1, 1)] - sg * r[(0, 1)]);
        (
            Self {
                alpha_x: alpha,
                beta_y: beta,
                gamma_z: gamma,
            },
            Extraction::Regular,
        )
    }
}

/// Euler ZYZ angles: α about z, β about the new y, γ about the new z,
/// `R = R(z,α) R(y,β) R(z,γ)` (Ex. 2.6, eq. 2.47). The spherical wrists of the six- and
/// seven-joint robots are ZYZ mechanisms (spec §1.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerZyz {
    /// First rotation, about z (rad).
    pub alpha: f64,
    /// Second, about the new y (rad).
    pub beta: f64,
    /// Third, about the new z (rad).
    pub gamma: f64,
}

impl EulerZyz {
    /// The rotation matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        rot_z(self.alpha) * rot_y(self.beta) * rot_z(self.gamma)
    }

    /// Extraction [X]: `branch = +1` gives β ∈ [0, π]; if sβ = 0, α = `alpha_pref` and γ takes
    /// the determined sum (β = 0) or difference (β = π).
    pub fn from_matrix(r: &Matrix3<f64>, branch: f64, alpha_pref: f64) -> (Self, Extraction) {
        let k = branch.signum();
        let (ax, ay, az) = (r[(0, 2)], r[(1, 2)], r[(2, 2)]);
        let sb = k * (ax * ax + ay * ay).sqrt();
        let beta = sb.atan2(az);
        if sb.abs() < 1e-12 {
            // β = 0: R = R(z, α + γ). β = π: R(0,0) = −cos(α − γ), R(1,0) = −sin(α − γ).
            let gamma = if az > 0.0 {
                r[(1, 0)].atan2(r[(0, 0)]) - alpha_pref
            } else {
                alpha_pref - (-r[(1, 0)]).atan2(-r[(0, 0)])
            };
            return (
                Self {
                    alpha: wrap(alpha_pref),
                    beta,
                    gamma: wrap(gamma),
                },
                Extraction::Degenerate,
            );
        }
        // γ from `R(z,α)ᵀ R = R(y,β) R(z,γ)`, whose second row is (sγ, cγ, 0): exact to
        // round-off near β = 0 or π, where the ratios of the book's formula are noise.
        let alpha = (k * ay).atan2(k * ax);
        let (sa, ca) = alpha.sin_cos();
        let gamma = (ca * r[(1, 0)] - sa * r[(0, 0)]).atan2(ca * r[(1, 1)] - sa * r[(0, 1)]);
        (Self { alpha, beta, gamma }, Extraction::Regular)
    }
}

/// Rodrigues matrix for a unit axis u and angle θ (Ex. 2.7b, eq. 2.48).
pub fn axis_angle_matrix(u: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (u.x, u.y, u.z);
    Matrix3::new(
        c + x * x * t,
        x * y * t - z * s,
        x * z * t + y * s,
        y * x * t + z * s,
        c + y * y * t,
        y * z * t - x * s,
        z * x * t - y * s,
        z * y * t + x * s,
        c + z * z * t,
    )
}

/// Matrix → (unit axis, angle ∈ [0, π]), Sol. 2.7c with the corrections of spec K-A15
/// (`θ = arccos((tr − 1)/2)`, third axis component `n_y − o_x`). Near θ = 0 the axis is
/// e_z; where arccos is ill-conditioned (|cos θ| > 0.9) both come from the quaternion route.
pub fn axis_angle_from_matrix(r: &Matrix3<f64>) -> (Vector3<f64>, f64) {
    let cos_t = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let theta = cos_t.acos();
    if theta < 1e-12 {
        return (Vector3::z(), 0.0);
    }
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    if cos_t.abs() < 0.9 {
        return (v / (2.0 * theta.sin()), theta);
    }
    let q = Quat::from_matrix(r);
    let axis = Vector3::new(q.0[1], q.0[2], q.0[3]);
    let n = axis.norm();
    (axis / n, 2.0 * n.atan2(q.0[0]))
}

/// A quaternion stored scalar first, `a1 + a2 i + a3 j + a4 k` (§2.7, spec §1.4). nalgebra's
/// quaternion stores `[i, j, k, w]`; this type keeps the book's order for I/O and tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat(pub [f64; 4]);

impl Quat {
    /// The identity rotation (1, 0, 0, 0).
    pub const IDENTITY: Quat = Quat([1.0, 0.0, 0.0, 0.0]);

    /// Hamilton product (eq. 2.37).
    pub fn mul(&self, b: &Quat) -> Quat {
        let [a1, a2, a3, a4] = self.0;
        let [b1, b2, b3, b4] = b.0;
        Quat([
            a1 * b1 - a2 * b2 - a3 * b3 - a4 * b4,
            a1 * b2 + a2 * b1 + a3 * b4 - a4 * b3,
            a1 * b3 - a2 * b4 + a3 * b1 + a4 * b2,
            a1 * b4 + a2 * b3 - a3 * b2 + a4 * b1,
        ])
    }

    /// Conjugate `(a1, −a2, −a3, −a4)`.
    pub fn conj(&self) -> Quat {
        let [a1, a2, a3, a4] = self.0;
        Quat([a1, -a2, -a3, -a4])
    }

    /// Euclidean norm (eq. 2.40).
    pub fn norm(&self) -> f64 {
        self.0.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// Inverse `ā / ‖a‖²` (eq. 2.41 corrected: the book divides by ‖a‖, spec K-A14).
    pub fn inverse(&self) -> Quat {
        let n2 = self.0.iter().map(|v| v * v).sum::<f64>();
        let c = self.conj();
        Quat(c.0.map(|v| v / n2))
    }

    /// `a (0, p) a⁻¹` (eq. 2.42): p rotated by a.
    pub fn rotate(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = self.mul(&Quat([0.0, p.x, p.y, p.z])).mul(&self.inverse());
        Vector3::new(r.0[1], r.0[2], r.0[3])
    }

    /// Rotation by θ about the unit axis u: `(cos θ/2, sin θ/2 · u)` (eq. 2.43).
    pub fn from_axis_angle(u: &Vector3<f64>, theta: f64) -> Quat {
        let (s, c) = (theta / 2.0).sin_cos();
        Quat([c, s * u.x, s * u.y, s * u.z])
    }

    /// Rotation matrix of a unit quaternion, in the direct polynomial form [X] (equal to the
    /// book's route through axis-angle, without its singularity at θ = 0).
    pub fn matrix(&self) -> Matrix3<f64> {
        let [a1, a2, a3, a4] = self.0;
        Matrix3::new(
            1.0 - 2.0 * (a3 * a3 + a4 * a4),
            2.0 * (a2 * a3 - a1 * a4),
            2.0 * (a2 * a4 + a1 * a3),
            2.0 * (a2 * a3 + a1 * a4),
            1.0 - 2.0 * (a2 * a2 + a4 * a4),
            2.0 * (a3 * a4 - a1 * a2),
            2.0 * (a2 * a4 - a1 * a3),
            2.0 * (a3 * a4 + a1 * a2),
            1.0 - 2.0 * (a2 * a2 + a3 * a3),
        )
    }

    /// Unit quaternion of a rotation matrix by Shepperd's largest-diagonal method [X], with
    /// the sign chosen so that a1 ≥ 0 [A].
    pub fn from_matrix(r: &Matrix3<f64>) -> Quat {
        let (m00, m11, m22) = (r[(0, 0)], r[(1, 1)], r[(2, 2)]);
        let tr = m00 + m11 + m22;
        let q = if tr >= m00.max(m11).max(m22) {
            let s = (1.0 + tr).sqrt() * 2.0;
            [
                s / 4.0,
                (r[(2, 1)] - r[(1, 2)]) / s,
                (r[(0, 2)] - r[(2, 0)]) / s,
                (r[(1, 0)] - r[(0, 1)]) / s,
            ]
        } else if m00 >= m11 && m00 >= m22 {
            let s = (1.0 + m00 - m11 - m22).sqrt() * 2.0;
            [
                (r[(2, 1)] - r[(1, 2)]) / s,
                s / 4.0,
                (r[(0, 1)] + r[(1, 0)]) / s,
                (r[(0, 2)] + r[(2, 0)]) / s,
            ]
        } else if m11 >= m22 {
            let s = (1.0 + m11 - m00 - m22).sqrt() * 2.0;
            [
                (r[(0, 2)] - r[(2, 0)]) / s,
                (r[(0, 1)] + r[(1, 0)]) / s,
                s / 4.0,
                (r[(1, 2)] + r[(2, 1)]) / s,
            ]
        } else {
            let s = (1.0 + m22 - m00 - m11).sqrt() * 2.0;
            [
                (r[(1, 0)] - r[(0, 1)]) / s,
                (r[(0, 2)] + r[(2, 0)]) / s,
                (r[(1, 2)] + r[(2, 1)]) / s,
                s / 4.0,
            ]
        };
        let q = Quat(q);
        let n = q.norm();
        let sign = if q.0[0] < 0.0 { -1.0 } else { 1.0 };
        Quat(q.0.map(|v| sign * v / n))
    }

    /// The same rotation with the canonical sign of spec registration §10.2 [A]: w > 0, or,
    /// when w = 0, the first non-zero component positive.
    pub fn canonical(&self) -> Quat {
        let first = self.0.iter().copied().find(|v| *v != 0.0).unwrap_or(1.0);
        if first < 0.0 {
            Quat(self.0.map(|v| -v))
        } else {
            *self
        }
    }

    /// Spherical linear interpolation between unit quaternions [X] (not from the book),
    /// along the shorter arc; `t ∈ [0, 1]`.
    pub fn slerp(&self, b: &Quat, t: f64) -> Quat {
        let mut dot: f64 = self.0.iter().zip(&b.0).map(|(x, y)| x * y).sum();
        let mut b = *b;
        if dot < 0.0 {
            dot = -dot;
            b = Quat(b.0.map(|v| -v));
        }
        if dot > 1.0 - 1e-12 {
            let mut out = [0.0; 4];
            for i in 0..4 {
                out[i] = self.0[i] + t * (b.0[i] - self.0[i]);
            }
            let q = Quat(out);
            let n = q.norm();
            return Quat(q.0.map(|v| v / n));
        }
        let omega = dot.acos();
        let (wa, wb) = (
            ((1.0 - t) * omega).sin() / omega.sin(),
            (t * omega).sin() / omega.sin(),
        );
        let mut out = [0.0; 4];
        for i in 0..4 {
            out[i] = wa * self.0[i] + wb * b.0[i];
        }
        Quat(out)
    }
}

/// The book's orientation interpolation (§4.1 Example 4.1): extract YPR of both ends (α := 0
/// at gimbal lock, spec K-A19), interpolate the triples linearly, rebuild. Returns the n
/// intermediate matrices `O_1 … O_n` (excluding O, including O′ when `k = n`).
pub fn ypr_interpolate(o: &Matrix3<f64>, o2: &Matrix3<f64>, n: usize) -> Vec<Matrix3<f64>> {
    let (a, _) = Ypr::from_matrix(o, 1.0, 0.0);
    let (b, _) = Ypr::from_matrix(o2, 1.0, 0.0);
    (1..=n)
        .map(|k| {
            let f = k as f64 / n as f64;
            Ypr {
                alpha_x: a.alpha_x + f * (b.alpha_x - a.alpha_x),
                beta_y: a.beta_y + f * (b.beta_y - a.beta_y),
                gamma_z: a.gamma_z + f * (b.gamma_z - a.gamma_z),
            }
            .matrix()
        })
        .collect()
}

/// `[v]×`, the skew matrix with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vector of a skew(-symmetric part of a) matrix: inverse of [`skew`].
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) / 2.0
}

/// Linearised rotation for small fixed-axis increments (eq. 4.15):
/// `D = I + [(dα, dβ, dγ)]×`. Its error is second order (TV-K34).
pub fn linearised_rotation(d_alpha: f64, d_beta: f64, d_gamma: f64) -> Matrix3<f64> {
    Matrix3::identity() + skew(&Vector3::new(d_alpha, d_beta, d_gamma))
}

fn wrap(a: f64) -> f64 {
    crate::math::wrap_angle(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn rng() -> rand_chacha::ChaCha8Rng {
        rand_chacha::ChaCha8Rng::seed_from_u64(2)
    }

    fn random_rotation(r: &mut rand_chacha::ChaCha8Rng) -> Matrix3<f64> {
        let u = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        axis_angle_matrix(&u, r.random_range(0.0..PI))
    }

    #[test]
    fn tv_k01_rotation_about_y_by_minus_90() {
        let r = rot_y(-FRAC_PI_2);
        assert_relative_eq!(
            r,
            Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0),
            epsilon = 1e-15
        );
        // x_S = +z_B, z_S = −x_B.
        assert_relative_eq!(r.column(0).into_owned(), Vector3::z(), epsilon = 1e-15);
        assert_relative_eq!(r.column(2).into_owned(), -Vector3::x(), epsilon = 1e-15);
    }

    #[test]
    fn tv_k02_saw_frame_ypr_and_zyz() {
        let r = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0);
        assert_relative_eq!(r, rot_y(FRAC_PI_2), epsilon = 1e-15);
        let (ypr, _) = Ypr::from_matrix(&r, 1.0, 0.0);
        assert_relative_eq!(ypr.alpha_x, 0.0, epsilon = 1e-12);
        assert_relative_eq!(ypr.beta_y, FRAC_PI_2, epsilon = 1e-12);
        assert_relative_eq!(ypr.gamma_z, 0.0, epsilon = 1e-12);
        assert_relative_eq!(ypr.matrix(), r, epsilon = 1e-12);
        let (zyz, _) = EulerZyz::from_matrix(&r, 1.0, 0.0);
        assert_relative_eq!(zyz.alpha, 0.0, epsilon = 1e-12);
        assert_relative_eq!(zyz.beta, FRAC_PI_2, epsilon = 1e-12);
        assert_relative_eq!(zyz.gamma, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn tv_k03_directions_and_points() {
        let r = rot_y(FRAC_PI_2);
        let p = Vector3::new(5.0, -2.0, 7.0);
        // Directions: no translation.
        assert_relative_eq!(r * Vector3::z(), Vector3::x(), epsilon = 1e-15);
        // Points: translation added (Ex. 2.1).
        let m = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(p),
            nalgebra::UnitQuaternion::from_matrix(&r),
        );
        assert_relative_eq!(
            m * nalgebra::Point3::new(0.0, 0.0, 1.0),
            nalgebra::Point3::from(Vector3::x() + p),
            epsilon = 1e-12
        );
    }

    #[test]
    fn tv_k05_std_atan2_agrees_with_the_books_modulo_two_pi() {
        let book = |x: f64, y: f64| -> f64 {
            let a = y.atan2(x);
            if a < 0.0 { a + 2.0 * PI } else { a }
        };
        for (x, y, b) in [
            (1.0, 0.0, 0.0),
            (0.0, 1.0, FRAC_PI_2),
            (-1.0, 0.0, PI),
            (0.0, -1.0, 1.5 * PI),
            (-1.0, -1.0, 1.25 * PI),
            (0.0, 0.0, 0.0),
        ] {
            assert_relative_eq!(book(x, y), b, epsilon = 1e-12);
            assert_relative_eq!(
                crate::math::wrap_angle(book(x, y)),
                crate::math::wrap_angle(y.atan2(x)),
                epsilon = 1e-12
            );
        }
        let mut r = rng();
        for _ in 0..1000 {
            let (x, y): (f64, f64) = (r.random_range(-5.0..5.0), r.random_range(-5.0..5.0));
            let lhs = crate::math::wrap_angle(y.atan2(x) + PI);
            let rhs = crate::math::wrap_angle((-y).atan2(-x));
            assert!((lhs - rhs).abs() < 1e-12 || (lhs - rhs).abs() > 2.0 * PI - 1e-12);
        }
    }

    #[test]
    fn tv_k06_ypr_inverse_both_branches_and_gimbal_lock() {
        let mut r = rng();
        for _ in 0..1000 {
            let y = Ypr {
                alpha_x: r.random_range(-PI..PI),
                beta_y: r.random_range(-1.5..1.5),
                gamma_z: r.random_range(-PI..PI),
            };
            let m = y.matrix();
            for branch in [1.0, -1.0] {
                let (e, flag) = Ypr::from_matrix(&m, branch, 0.0);
                assert_eq!(flag, Extraction::Regular);
                assert_relative_eq!(e.matrix(), m, epsilon = 1e-12);
            }
        }
        // β = +90°: only α − γ determined; α := 0.
        let (a, g) = (0.4, -0.3);
        let m = Ypr {
            alpha_x: a,
            beta_y: FRAC_PI_2,
            gamma_z: g,
        }
        .matrix();
        assert_relative_eq!(
            m.column(0).into_owned(),
            Vector3::new(0.0, 0.0, -1.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            m.column(1).into_owned(),
            Vector3::new((a - g).sin(), (a - g).cos(), 0.0),
            epsilon = 1e-12
        );
        let (e, flag) = Ypr::from_matrix(&m, 1.0, 0.0);
        assert_eq!(flag, Extraction::Degenerate);
        assert_relative_eq!(e.alpha_x, 0.0);
        assert_relative_eq!(e.gamma_z, -(m[(0, 1)]).atan2(m[(1, 1)]), epsilon = 1e-12);
        assert_relative_eq!(e.matrix(), m, epsilon = 1e-12);
    }

    #[test]
    fn tv_k07_quaternion_half_turn_about_z() {
        let a = Quat([0.0, 0.0, 0.0, 1.0]);
        assert_relative_eq!(a.rotate(&Vector3::x()), -Vector3::x(), epsilon = 1e-15);
        assert_relative_eq!(a.rotate(&Vector3::z()), Vector3::z(), epsilon = 1e-15);
        assert_relative_eq!(
            a.matrix(),
            Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
            epsilon = 1e-15
        );
    }

    #[test]
    fn tv_k08_quaternion_algebra() {
        let (i, j, k) = (
            Quat([0.0, 1.0, 0.0, 0.0]),
            Quat([0.0, 0.0, 1.0, 0.0]),
            Quat([0.0, 0.0, 0.0, 1.0]),
        );
        assert_eq!(i.mul(&j), k);
        assert_eq!(j.mul(&k), i);
        assert_eq!(k.mul(&i), j);
        assert_eq!(j.mul(&i), Quat([0.0, 0.0, 0.0, -1.0]));
        let a = Quat([FRAC_PI_4.cos(), 0.0, 0.0, FRAC_PI_4.sin()]);
        assert_relative_eq!(a.rotate(&Vector3::x()), Vector3::y(), epsilon = 1e-15);
        assert_relative_eq!(a.rotate(&Vector3::y()), -Vector3::x(), epsilon = 1e-15);
        let b = Quat([1.0, 2.0, 3.0, 4.0]);
        let p = b.mul(&b.inverse());
        for (x, y) in p.0.iter().zip([1.0, 0.0, 0.0, 0.0]) {
            assert_relative_eq!(*x, y, epsilon = 1e-15);
        }
        // The book's ā/‖a‖ (K-A14) would give (√30, 0, 0, 0).
        let book = b.mul(&Quat(b.conj().0.map(|v| v / b.norm())));
        assert_relative_eq!(book.0[0], 5.4772256, epsilon = 1e-7);
    }

    #[test]
    fn tv_k09_axis_angle_matrix_quaternion() {
        let u = Vector3::new(1.0, 2.0, 3.0).normalize();
        let r = axis_angle_matrix(&u, 0.7);
        let q = Quat::from_axis_angle(&u, 0.7);
        let v = Vector3::new(0.3, -1.1, 2.0);
        assert_relative_eq!(r * v, q.rotate(&v), epsilon = 1e-14);
        let (axis, theta) = axis_angle_from_matrix(&r);
        assert_relative_eq!(theta, 0.7, epsilon = 1e-12);
        assert_relative_eq!(axis, u, epsilon = 1e-12);
        assert_relative_eq!(r[(1, 0)] - r[(0, 1)], 1.0330465149, epsilon = 1e-9);
        // The book's "n_y − a_x" and trace formula without −1 (K-A15).
        assert_relative_eq!(r[(1, 0)] - r[(0, 2)], 0.1553774325, epsilon = 1e-9);
        assert_relative_eq!(q.matrix(), Quat(q.0.map(|x| -x)).matrix(), epsilon = 1e-15);
    }

    #[test]
    fn tv_k34_linearised_rotation_error_is_second_order() {
        let err = |k: f64| {
            let (a, b, g) = (1e-3 * k, 2e-3 * k, -1.5e-3 * k);
            (rot_z(g) * rot_y(b) * rot_x(a) - linearised_rotation(a, b, g))
                .abs()
                .max()
        };
        assert_relative_eq!(err(1.0), 3.125e-6, epsilon = 2e-9);
        assert_relative_eq!(err(2.0) / err(1.0), 4.0, epsilon = 0.01);
        let s = linearised_rotation(1e-3, 2e-3, -1.5e-3) - Matrix3::identity();
        assert_relative_eq!(s + s.transpose(), Matrix3::zeros());
    }

    #[test]
    fn tv_k35_example_4_1_ypr_interpolation() {
        let o = Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
        let o2 = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let (a, flag) = Ypr::from_matrix(&o, 1.0, 0.0);
        assert_eq!(flag, Extraction::Degenerate);
        assert_relative_eq!(a.beta_y, -FRAC_PI_2, epsilon = 1e-12);
        assert_relative_eq!(a.gamma_z, 0.0, epsilon = 1e-12);
        let (b, _) = Ypr::from_matrix(&o2, 1.0, 0.0);
        assert_relative_eq!(b.gamma_z, FRAC_PI_2, epsilon = 1e-12);
        let mid = ypr_interpolate(&o, &o2, 2)[0];
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert_relative_eq!(
            mid,
            Matrix3::new(0.5, -h, -0.5, 0.5, h, -0.5, h, 0.0, h),
            epsilon = 1e-9
        );
    }

    #[test]
    fn tv_k33_example_4_3_angular_velocities_cancel() {
        let t = 0.83;
        let w = Vector3::z()
            + rot_z(t) * Vector3::x()
            + rot_z(t) * rot_x(t) * (-Vector3::x())
            + rot_z(t) * (-Vector3::z());
        assert_relative_eq!(w, Vector3::zeros(), epsilon = 1e-15);
        assert_relative_eq!(
            rot_z(t) * rot_x(t) * rot_x(-t) * rot_z(-t),
            Matrix3::identity(),
            epsilon = 1e-15
        );
    }

    /// TV-Q-1 (registration spec §10.4): π about z is the quaternion (0, 0, 0, 1) both ways,
    /// and R → q → R holds for 1000 random rotations and at θ = π and θ = 0 exactly.
    #[test]
    fn tv_q_1_half_turn_about_z_and_round_trips_to_1e_12() {
        let half_turn = axis_angle_matrix(&Vector3::z(), PI);
        let q = Quat::from_matrix(&half_turn);
        let sign = q.0[3].signum();
        for (got, want) in q.0.iter().zip([0.0, 0.0, 0.0, 1.0]) {
            assert!((got * sign - want).abs() < 1e-12, "{q:?}");
        }
        assert_relative_eq!(
            Quat([0.0, 0.0, 0.0, 1.0]).matrix(),
            half_turn,
            epsilon = 1e-12
        );
        let mut r = rng();
        let mut cases: Vec<Matrix3<f64>> = (0..1000).map(|_| random_rotation(&mut r)).collect();
        cases.push(Matrix3::identity());
        for u in [
            Vector3::x(),
            Vector3::y(),
            Vector3::new(1.0, -2.0, 0.5).normalize(),
        ] {
            cases.push(axis_angle_matrix(&u, PI));
        }
        for m in cases {
            assert_relative_eq!(Quat::from_matrix(&m).matrix(), m, epsilon = 1e-12);
        }
    }

    #[test]
    fn pt_k10_rotation_round_trips() {
        let mut r = rng();
        for _ in 0..1000 {
            let m = random_rotation(&mut r);
            for branch in [1.0, -1.0] {
                assert_relative_eq!(
                    EulerZyz::from_matrix(&m, branch, 0.0).0.matrix(),
                    m,
                    epsilon = 1e-12
                );
            }
            let (u, th) = axis_angle_from_matrix(&m);
            assert_relative_eq!(axis_angle_matrix(&u, th), m, epsilon = 1e-12);
            let q = Quat::from_matrix(&m);
            assert!(q.0[0] >= 0.0);
            assert_relative_eq!(q.matrix(), m, epsilon = 1e-12);
            let v = Vector3::new(r.random_range(-1.0..1.0), 0.4, -0.2);
            assert_relative_eq!(q.rotate(&v), m * v, epsilon = 1e-12);
            let m2 = random_rotation(&mut r);
            let q2 = Quat::from_matrix(&m2);
            assert_relative_eq!(q.mul(&q2).matrix(), m * m2, epsilon = 1e-12);
            let (a, b) = (Quat([0.3, -1.0, 2.0, 0.5]), Quat([1.5, 0.2, -0.7, 1.0]));
            assert_relative_eq!(a.mul(&b).norm(), a.norm() * b.norm(), epsilon = 1e-12);
        }
        // Shepperd near θ = 0 and θ = π.
        for th in [1e-9, 1e-5, PI - 1e-9, PI] {
            let u = Vector3::new(0.2, -0.5, 0.8).normalize();
            let m = axis_angle_matrix(&u, th);
            assert_relative_eq!(Quat::from_matrix(&m).matrix(), m, epsilon = 1e-12);
            let (uu, t2) = axis_angle_from_matrix(&m);
            assert_relative_eq!(axis_angle_matrix(&uu, t2), m, epsilon = 1e-9);
        }
        // ZYZ gimbal cases.
        for beta in [0.0, PI] {
            let m = EulerZyz {
                alpha: 0.3,
                beta,
                gamma: -0.8,
            }
            .matrix();
            let (e, flag) = EulerZyz::from_matrix(&m, 1.0, 0.1);
            assert_eq!(flag, Extraction::Degenerate);
            assert_relative_eq!(e.matrix(), m, epsilon = 1e-12);
        }
    }

    #[test]
    fn slerp_ends_and_midpoint() {
        let a = Quat::IDENTITY;
        let b = Quat::from_axis_angle(&Vector3::z(), 1.0);
        assert_relative_eq!(a.slerp(&b, 0.5).matrix(), rot_z(0.5), epsilon = 1e-12);
        assert_relative_eq!(a.slerp(&b, 1.0).matrix(), rot_z(1.0), epsilon = 1e-12);
    }

    /// Issue 6: near β = ±90° the book's extraction returned angles up to 125° off. Every
    /// extraction (YPR and ZYZ, both branches) must reproduce R at, and up to 1e-3 rad from,
    /// gimbal lock, including the 1e-8 band where √(1 − n_z²) is only round-off.
    #[test]
    fn euler_extraction_reproduces_r_at_and_near_gimbal_lock() {
        let mut r = rng();
        for i in 0..4000 {
            let off = match i % 4 {
                0 => 0.0,
                1 => 10f64.powf(r.random_range(-16.0..-3.0)),
                2 => -(10f64.powf(r.random_range(-16.0..-3.0))),
                _ => r.random_range(-1e-7..1e-7),
            };
            let sign = if i % 8 < 4 { 1.0 } else { -1.0 };
            let (a, g) = (r.random_range(-PI..PI), r.random_range(-PI..PI));
            let m = Ypr {
                alpha_x: a,
                beta_y: sign * FRAC_PI_2 + off,
                gamma_z: g,
            }
            .matrix();
            for branch in [1.0, -1.0] {
                let (e, _) = Ypr::from_matrix(&m, branch, 0.0);
                assert_relative_eq!(e.matrix(), m, epsilon = 1e-11);
            }
            // ZYZ: gimbal lock at β = 0 and π.
            let z = EulerZyz {
                alpha: a,
                beta: if sign > 0.0 {
                    off.abs()
                } else {
                    PI - off.abs()
                },
                gamma: g,
            }
            .matrix();
            for branch in [1.0, -1.0] {
                let (e, _) = EulerZyz::from_matrix(&z, branch, 0.0);
                assert_relative_eq!(e.matrix(), z, epsilon = 1e-11);
            }
        }
    }
}
