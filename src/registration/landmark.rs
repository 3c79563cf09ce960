//! Landmark registration by the book's linearised least squares (book §5.2, eqs. 5.2–5.5,
//! Example 5.1; spec registration.md §3.2): the rotation is replaced by its linearisation
//! about the coordinate origin (2-D: `[[1, −θ], [θ, 1]]`; 3-D: `D = I + [ω]×`), which makes
//! eq. 5.1 a linear least-squares problem in (θ, t) or (ω, t). One solve (`iterations = 1`)
//! reproduces the book; by default the solve is iterated (Gauss–Newton): the floating set
//! is moved by the estimate so far, the increment solved, and the increment turned into an
//! exact rotation by the exponential map, until ‖ω‖ < 1e-12 and ‖δt‖ < 1e-9.
//!
//! Also here: the closed form in 2-D (the SVD with its reflection guard, spec §3.3), and the
//! target registration error (spec §12). The 3-D closed forms are [`super::rigid`].

use nalgebra::{
    Matrix2, Matrix3, Matrix6, Point2, Point3, Rotation2, Rotation3, Vector2, Vector3, Vector6,
};

use super::rigid::{RegistrationError, RigidRegistration};

/// Gauss–Newton stops here (spec §3.2).
const OMEGA_TOL: f64 = 1e-12;
const SHIFT_TOL: f64 = 1e-9;

/// The iterations the iterated solve is allowed.
pub const MAX_ITERATIONS: usize = 100;

/// The normal equations of one linearised step, their right-hand side and their solution
/// (2-D: θ, t_x, t_y).
pub type NormalEquations2 = (Matrix3<f64>, Vector3<f64>, Vector3<f64>);

/// The same in 3-D (ω, t).
pub type NormalEquations3 = (Matrix6<f64>, Vector6<f64>, Vector6<f64>);

/// A 2-D rigid registration `a ≈ R(θ) b + t`.
#[derive(Clone, Debug, PartialEq)]
pub struct Registration2 {
    /// θ (rad).
    pub theta: f64,
    /// t.
    pub translation: Vector2<f64>,
    /// RMS of the residuals.
    pub fre: f64,
    /// ‖R b_i + t − a_i‖ per point.
    pub residuals: Vec<f64>,
    /// Solves made.
    pub iterations: usize,
}

fn check<const D: usize>(
    fixed: &[nalgebra::SVector<f64, D>],
    floating: &[nalgebra::SVector<f64, D>],
    min: usize,
) -> Result<(), RegistrationError> {
    if fixed.len() != floating.len() {
        return Err(RegistrationError::Mismatch {
            fixed: fixed.len(),
            floating: floating.len(),
        });
    }
    if fixed.len() < min {
        return Err(RegistrationError::TooFew(fixed.len()));
    }
    for (i, (a, b)) in fixed.iter().zip(floating).enumerate() {
        if !a.iter().chain(b.iter()).all(|v| v.is_finite()) {
            return Err(RegistrationError::NonFinite(i));
        }
    }
    Ok(())
}

/// Eqs. 5.2–5.4, 2-D: the 3 × 3 normal equations in p = (θ, t_x, t_y) for the
/// linearisation about the origin, and their solution.
pub fn linearised_step_2d(
    fixed: &[Point2<f64>],
    floating: &[Point2<f64>],
) -> Result<NormalEquations2, RegistrationError> {
    let n = fixed.len() as f64;
    let mut m = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (a, b) in fixed.iter().zip(floating) {
        let e = a - b;
        m[(0, 0)] += b.x * b.x + b.y * b.y;
        m[(0, 1)] -= b.y;
        m[(0, 2)] += b.x;
        rhs[0] += b.x * e.y - b.y * e.x;
        rhs[1] += e.x;
        rhs[2] += e.y;
    }
    m[(1, 0)] = m[(0, 1)];
    m[(2, 0)] = m[(0, 2)];
    m[(1, 1)] = n;
    m[(2, 2)] = n;
    let p = m
        .lu()
        .solve(&rhs)
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .ok_or(RegistrationError::Degenerate)?;
    Ok((m, rhs, p))
}

/// The book's 2-D method (spec §3.2): `iterations = 1` is the one-shot solve of eq. 5.4;
/// more iterate Gauss–Newton up to that many solves (stopping once converged).
pub fn linearised_2d(
    fixed: &[Point2<f64>],
    floating: &[Point2<f64>],
    iterations: usize,
) -> Result<Registration2, RegistrationError> {
    let (a, b): (Vec<_>, Vec<_>) = (
        fixed.iter().map(|p| p.coords).collect(),
        floating.iter().map(|p| p.coords).collect(),
    );
    check(&a, &b, 2)?;
    let mut rot = Rotation2::identity();
    let mut t = Vector2::zeros();
    let mut done = 0;
    for _ in 0..iterations.clamp(1, MAX_ITERATIONS) {
        let moved: Vec<Point2<f64>> = floating.iter().map(|p| rot * p + t).collect();
        let (_, _, p) = linearised_step_2d(fixed, &moved)?;
        done += 1;
        let inc = Rotation2::new(p[0]);
        let shift = Vector2::new(p[1], p[2]);
        if iterations == 1 {
            // The book's answer: the linearised θ and t as they come.
            return Ok(finish_2d(fixed, floating, p[0], shift, done));
        }
        rot = inc * rot;
        t = inc * t + shift;
        if p[0].abs() < OMEGA_TOL && shift.norm() < SHIFT_TOL {
            break;
        }
    }
    Ok(finish_2d(fixed, floating, rot.angle(), t, done))
}

fn finish_2d(
    fixed: &[Point2<f64>],
    floating: &[Point2<f64>],
    theta: f64,
    translation: Vector2<f64>,
    iterations: usize,
) -> Registration2 {
    let r = Rotation2::new(theta);
    let residuals: Vec<f64> = fixed
        .iter()
        .zip(floating)
        .map(|(a, b)| (r * b + translation - a).norm())
        .collect();
    let fre = (residuals.iter().map(|x| x * x).sum::<f64>() / residuals.len() as f64).sqrt();
    Registration2 {
        theta,
        translation,
        fre,
        residuals,
        iterations,
    }
}

/// The 2-D closed form (spec §3.3): `H = Σ (b_i − b̄)(a_i − ā)ᵀ`, `R = V diag(1, det(V Uᵀ)) Uᵀ`.
pub fn closed_form_2d(
    fixed: &[Point2<f64>],
    floating: &[Point2<f64>],
) -> Result<Registration2, RegistrationError> {
    let (a, b): (Vec<_>, Vec<_>) = (
        fixed.iter().map(|p| p.coords).collect(),
        floating.iter().map(|p| p.coords).collect(),
    );
    check(&a, &b, 2)?;
    let n = a.len() as f64;
    let (a_bar, b_bar) = (
        a.iter().sum::<Vector2<f64>>() / n,
        b.iter().sum::<Vector2<f64>>() / n,
    );
    let mut h = Matrix2::zeros();
    for (p, q) in a.iter().zip(&b) {
        h += (q - b_bar) * (p - a_bar).transpose();
    }
    if !(h.norm() > 0.0) {
        return Err(RegistrationError::Degenerate);
    }
    // In 2-D the optimal angle is atan2 of the antisymmetric over the symmetric part.
    let theta = (h[(0, 1)] - h[(1, 0)]).atan2(h[(0, 0)] + h[(1, 1)]);
    let t = a_bar - Rotation2::new(theta) * b_bar;
    Ok(finish_2d(fixed, floating, theta, t, 1))
}

/// Eq. 5.5, 3-D: the 6 × 6 normal equations `(Σ JᵢᵀJᵢ) p = Σ Jᵢᵀ(aᵢ − bᵢ)` in p = (α, β, γ,
/// t_x, t_y, t_z), with `Jᵢ = [−[bᵢ]× | I]`, and their solution.
pub fn linearised_step_3d(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
) -> Result<NormalEquations3, RegistrationError> {
    let mut m = Matrix6::zeros();
    let mut rhs = Vector6::zeros();
    for (a, b) in fixed.iter().zip(floating) {
        let mut j = nalgebra::Matrix3x6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-b.coords.cross_matrix()));
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        m += j.transpose() * j;
        rhs += j.transpose() * (a - b);
    }
    let p = m
        .lu()
        .solve(&rhs)
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .ok_or(RegistrationError::Degenerate)?;
    Ok((m, rhs, p))
}

/// The book's 3-D method (spec §3.2; see [`linearised_2d`] for `iterations`). The one-shot
/// answer's rotation is the exact rotation of the linearised angles, R(z,γ)R(y,β)R(x,α).
pub fn linearised_3d(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
    iterations: usize,
) -> Result<(RigidRegistration, usize), RegistrationError> {
    let (a, b): (Vec<_>, Vec<_>) = (
        fixed.iter().map(|p| p.coords).collect(),
        floating.iter().map(|p| p.coords).collect(),
    );
    check(&a, &b, 3)?;
    let mut rot = Rotation3::identity();
    let mut t = Vector3::zeros();
    let mut done = 0;
    for _ in 0..iterations.clamp(1, MAX_ITERATIONS) {
        let moved: Vec<Point3<f64>> = floating.iter().map(|p| rot * p + t).collect();
        let (_, _, p) = linearised_step_3d(fixed, &moved)?;
        done += 1;
        let omega = Vector3::new(p[0], p[1], p[2]);
        let shift = Vector3::new(p[3], p[4], p[5]);
        if iterations == 1 {
            let r = Rotation3::from_euler_angles(p[0], p[1], p[2]);
            return Ok((finish_3d(fixed, floating, r, shift), done));
        }
        let inc = Rotation3::new(omega);
        rot = inc * rot;
        t = inc * t + shift;
        if omega.norm() < OMEGA_TOL && shift.norm() < SHIFT_TOL {
            break;
        }
    }
    Ok((finish_3d(fixed, floating, rot, t), done))
}

fn finish_3d(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
    rotation: Rotation3<f64>,
    translation: Vector3<f64>,
) -> RigidRegistration {
    let residuals: Vec<f64> = fixed
        .iter()
        .zip(floating)
        .map(|(a, b)| (rotation * b + translation - a).norm())
        .collect();
    let fre = (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt();
    RigidRegistration {
        rotation,
        translation,
        fre,
        residuals,
    }
}

/// TRE(p) (spec §12): `‖T_est(p) − T_true(p)‖` at a target not used for the registration.
pub fn tre(estimate: &RigidRegistration, truth: &RigidRegistration, target: &Point3<f64>) -> f64 {
    let est = estimate.rotation * target + estimate.translation;
    let tru = truth.rotation * target + truth.translation;
    (est - tru).norm()
}

/// The rotation error between two rotations (spec §0): `atan2(‖vee(Q − Qᵀ)‖/2, (tr Q − 1)/2)`
/// with `Q = R1ᵀR2` (rad), exact near 0 where acos is not.
pub fn rotation_error(r1: &Rotation3<f64>, r2: &Rotation3<f64>) -> f64 {
    let q = r1.matrix().transpose() * r2.matrix();
    let vee = Vector3::new(
        q[(2, 1)] - q[(1, 2)],
        q[(0, 2)] - q[(2, 0)],
        q[(1, 0)] - q[(0, 1)],
    );
    (vee.norm() / 2.0).atan2((q.trace() - 1.0) / 2.0)
}

/// The order of the moving landmarks `b` with the least FRE against `a` (every one of the
/// n! orders, by Heap's algorithm; meant for n ≤ 6): a diagnostic for a swapped landmark,
/// which otherwise fails silently (book Example 5.1, spec §13 item 28).
pub fn best_order(a: &[Point3<f64>], b: &[Point3<f64>], dim: usize) -> Option<(Vec<usize>, f64)> {
    let n = a.len();
    let mut perm: Vec<usize> = (0..n).collect();
    let mut best: Option<(Vec<usize>, f64)> = None;
    // Heap's algorithm over every order.
    let mut c = vec![0usize; n];
    let mut try_it = |p: &[usize]| {
        let bp: Vec<Point3<f64>> = p.iter().map(|&i| b[i]).collect();
        if let Some((r, t)) = rigid_fit(a, &bp, dim) {
            let e: Vec<f64> = a
                .iter()
                .zip(&bp)
                .map(|(x, y)| (r * y.coords + t - x.coords).norm())
                .collect();
            let f = (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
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

/// The closed-form rigid fit of `b` onto `a` in `dim` (2 or 3) dimensions, as a 3-D rotation
/// and translation.
fn rigid_fit(
    a: &[Point3<f64>],
    b: &[Point3<f64>],
    dim: usize,
) -> Option<(Rotation3<f64>, Vector3<f64>)> {
    if dim == 2 {
        let to2 = |s: &[Point3<f64>]| -> Vec<Point2<f64>> {
            s.iter().map(|p| Point2::new(p.x, p.y)).collect()
        };
        let r = closed_form_2d(&to2(a), &to2(b)).ok()?;
        Some((
            Rotation3::from_axis_angle(&Vector3::z_axis(), r.theta),
            Vector3::new(r.translation.x, r.translation.y, 0.0),
        ))
    } else {
        super::kabsch(a, b)
            .ok()
            .map(|r| (r.rotation, r.translation))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::rigid::{horn, kabsch};
    use rand::{RngExt, SeedableRng};

    fn deg(x: f64) -> f64 {
        x.to_radians()
    }

    /// TV-PR-1: the 2-D rectangle moved by θ = 5°, t = (2, −1).
    #[test]
    fn tv_pr_1_the_2d_normal_equations_the_one_shot_and_the_iterated_answer() {
        let b: Vec<Point2<f64>> = [(0.0, 0.0), (10.0, 0.0), (10.0, 5.0), (0.0, 5.0)]
            .iter()
            .map(|&(x, y)| Point2::new(x, y))
            .collect();
        let r = Rotation2::new(deg(5.0));
        let t = Vector2::new(2.0, -1.0);
        let a: Vec<Point2<f64>> = b.iter().map(|p| r * p + t).collect();
        assert!((a[1] - Point2::new(11.961946981, -0.128442573)).norm() < 1e-9);
        let (m, rhs, _) = linearised_step_2d(&a, &b).unwrap();
        let want = Matrix3::new(250.0, -10.0, 20.0, -10.0, 4.0, 0.0, 20.0, 0.0, 4.0);
        assert!((m - want).amax() < 1e-12);
        assert!((rhs - Vector3::new(-18.211064313, 7.052336534, -2.294938164)).amax() < 1e-8);
        let one = linearised_2d(&a, &b, 1).unwrap();
        assert!((one.theta.to_degrees() - 4.993656220).abs() < 1e-8);
        assert!((one.translation - Vector2::new(1.980973490, -1.009513255)).amax() < 1e-8);
        let f: f64 = one.residuals.iter().map(|r| r * r).sum();
        assert!((f - 1.80393e-3).abs() < 1e-7, "{f}");
        let it = linearised_2d(&a, &b, MAX_ITERATIONS).unwrap();
        assert!((it.theta.to_degrees() - 5.0).abs() < 1e-9);
        assert!((it.translation - t).amax() < 1e-9);
        let f: f64 = it.residuals.iter().map(|r| r * r).sum();
        assert!(f < 1e-14);
        let cf = closed_form_2d(&a, &b).unwrap();
        assert!((cf.theta - deg(5.0)).abs() < 1e-12 && (cf.translation - t).amax() < 1e-12);
    }

    type Sets = (
        Vec<Point3<f64>>,
        Vec<Point3<f64>>,
        Rotation3<f64>,
        Vector3<f64>,
    );

    fn tv_pr_2_sets() -> Sets {
        let b = vec![
            Point3::new(0.0, 90.0, 0.0),
            Point3::new(-75.0, 0.0, 0.0),
            Point3::new(75.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 100.0),
        ];
        let r = Rotation3::from_euler_angles(deg(3.0), deg(-5.0), deg(10.0));
        let t = Vector3::new(12.0, -7.5, 30.0);
        let a = b.iter().map(|p| r * p + t).collect();
        (a, b, r, t)
    }

    /// TV-PR-2: four head landmarks (Example 5.1).
    #[test]
    fn tv_pr_2_the_3d_normal_equations_the_one_shot_and_the_iterated_answer() {
        let (a, b, r, t) = tv_pr_2_sets();
        let want_r = Matrix3::new(
            0.981060, -0.177902, -0.076626, 0.172987, 0.982666, -0.066655, 0.087156, 0.052137,
            0.994829,
        );
        assert!((r.matrix() - want_r).amax() < 1e-6);
        assert!((a[0] - Point3::new(-4.011205, 80.939943, 34.692312)).norm() < 1e-5);
        let (m, _, p) = linearised_step_3d(&a, &b).unwrap();
        #[rustfmt::skip]
        let want = Matrix6::from_row_slice(&[
            18100.0, 0.0, 0.0, 0.0, -100.0, 90.0,
            0.0, 21250.0, 0.0, 100.0, 0.0, 0.0,
            0.0, 0.0, 19350.0, -90.0, 0.0, 0.0,
            0.0, 100.0, -90.0, 4.0, 0.0, 0.0,
            -100.0, 0.0, 0.0, 0.0, 4.0, 0.0,
            90.0, 0.0, 0.0, 0.0, 0.0, 4.0,
        ]);
        assert!((m - want).amax() < 1e-9);
        let angles = [p[0], p[1], p[2]].map(f64::to_degrees);
        for (got, want) in angles.iter().zip([3.331270, -4.735772, 10.055052]) {
            assert!((got - want).abs() < 1e-6, "{angles:?}");
        }
        let one = linearised_3d(&a, &b, 1).unwrap().0;
        assert!((one.translation - Vector3::new(12.096529, -8.102837, 29.735628)).amax() < 1e-6);
        // The spec's bound after at most 4 iterations: 4 solves.
        let (it, n) = linearised_3d(&a, &b, 4).unwrap();
        assert!(n <= 4, "{n} solves");
        assert!(rotation_error(&it.rotation, &r).to_degrees() < 1e-8);
        assert!((it.translation - t).norm() < 1e-9);
    }

    /// TV-PR-2, noisy: the closed forms' answer, FRE and TRE.
    #[test]
    fn tv_pr_2_noisy_fre_and_tre() {
        let (mut a, b, r, t) = tv_pr_2_sets();
        for (p, n) in a.iter_mut().zip([
            (0.3, -0.2, 0.1),
            (-0.1, 0.4, -0.3),
            (0.2, 0.1, -0.2),
            (-0.4, -0.3, 0.4),
        ]) {
            *p += Vector3::new(n.0, n.1, n.2);
        }
        let want_r = Matrix3::new(
            0.981343, -0.175524, -0.078465, 0.170291, 0.982969, -0.069094, 0.089257, 0.054443,
            0.994520,
        );
        let truth = RigidRegistration {
            rotation: r,
            translation: t,
            fre: 0.0,
            residuals: vec![],
        };
        for reg in [
            kabsch(&a, &b).unwrap(),
            horn(&a, &b).unwrap(),
            linearised_3d(&a, &b, MAX_ITERATIONS).unwrap().0,
        ] {
            assert!((reg.rotation.matrix() - want_r).amax() < 1e-6);
            assert!(
                (reg.translation - Vector3::new(11.992478, -7.445817, 29.955853)).amax() < 1e-6
            );
            assert!((reg.fre - 0.388324).abs() < 1e-6, "{}", reg.fre);
            let f: f64 = reg.residuals.iter().map(|r| r * r).sum();
            assert!((f - 0.603182).abs() < 1e-6);
            let target = Point3::new(0.0, 40.0, 50.0);
            assert!((tre(&reg, &truth, &target) - 0.064690).abs() < 1e-6);
        }
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&horn(&a, &b).unwrap().rotation);
        let q = if q.w < 0.0 {
            -q.into_inner()
        } else {
            q.into_inner()
        };
        assert!(
            (nalgebra::Vector4::new(q.w, q.i, q.j, q.k)
                - nalgebra::Vector4::new(0.994841, 0.031044, -0.042148, 0.086902))
            .amax()
                < 1e-6
        );
    }

    /// TV-PR-3 (a), (b), (d), (e): random motions are recovered exactly, R is proper on
    /// noisy coplanar sets, the reverse registration is the inverse, and the one-shot
    /// linearisation's error is small at 1°.
    #[test]
    fn tv_pr_3_properties_of_the_solvers() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(33);
        let cube = |rng: &mut rand_chacha::ChaCha8Rng, n: usize, half: f64| -> Vec<Point3<f64>> {
            (0..n)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-half..half),
                        rng.random_range(-half..half),
                        rng.random_range(-half..half),
                    )
                })
                .collect()
        };
        for n in 3..=50 {
            let b = cube(&mut rng, n, 100.0);
            let axis = nalgebra::Unit::new_normalize(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ));
            let r = Rotation3::from_axis_angle(&axis, rng.random_range(-3.0..3.0));
            let t = Vector3::new(
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
            );
            let a: Vec<Point3<f64>> = b.iter().map(|p| r * p + t).collect();
            let k = kabsch(&a, &b).unwrap();
            assert!(
                rotation_error(&k.rotation, &r) < 1e-9 && (k.translation - t).norm() < 1e-9,
                "n {n}"
            );
            // (d) The reverse registration is the inverse.
            let back = kabsch(&b, &a).unwrap();
            assert!(rotation_error(&back.rotation, &r.inverse()) < 1e-9);
            assert!((back.translation + r.inverse() * t).norm() < 1e-9);
        }
        // (b) Coplanar points with noise: never a reflection.
        for _ in 0..50 {
            let b: Vec<Point3<f64>> = cube(&mut rng, 6, 50.0)
                .into_iter()
                .map(|p| Point3::new(p.x, p.y, 0.0))
                .collect();
            let a: Vec<Point3<f64>> = b
                .iter()
                .map(|p| {
                    p + Vector3::new(
                        rng.random_range(-0.5..0.5),
                        rng.random_range(-0.5..0.5),
                        rng.random_range(-0.5..0.5),
                    )
                })
                .collect();
            assert!((kabsch(&a, &b).unwrap().rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        }
        // (e) The one-shot linearisation at 1°.
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let b = cube(&mut rng, 6, 100.0);
            let axis = nalgebra::Unit::new_normalize(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ));
            let r = Rotation3::from_scaled_axis(axis.into_inner() * deg(1.0));
            let a: Vec<Point3<f64>> = b.iter().map(|p| r * p).collect();
            let one = linearised_3d(&a, &b, 1).unwrap().0;
            worst = worst.max(rotation_error(&one.rotation, &r).to_degrees());
        }
        assert!(worst < 0.01, "{worst}°");
    }

    /// TV-PR-3 (c): with isotropic noise σ on the fixed set, E[FRE²] = (1 − p/(d n)) d σ²
    /// (Fitzpatrick), within 5 % over 4000 seeded trials.
    #[test]
    fn tv_pr_3c_the_fre_statistics_match_the_prediction() {
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.5).unwrap();
        let sigma2 = 0.25;
        for n in [4usize, 10] {
            let (mut sum3, mut sum2) = (0.0, 0.0);
            for _ in 0..4000 {
                let b: Vec<Point3<f64>> = (0..n)
                    .map(|_| {
                        Point3::new(
                            rng.random_range(-100.0..100.0),
                            rng.random_range(-100.0..100.0),
                            rng.random_range(-100.0..100.0),
                        )
                    })
                    .collect();
                let a: Vec<Point3<f64>> = b
                    .iter()
                    .map(|p| {
                        p + Vector3::new(
                            noise.sample(&mut rng),
                            noise.sample(&mut rng),
                            noise.sample(&mut rng),
                        )
                    })
                    .collect();
                sum3 += kabsch(&a, &b).unwrap().fre.powi(2);
                let b2: Vec<Point2<f64>> = b.iter().map(|p| Point2::new(p.x, p.y)).collect();
                let a2: Vec<Point2<f64>> = b2
                    .iter()
                    .map(|p| p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)))
                    .collect();
                sum2 += closed_form_2d(&a2, &b2).unwrap().fre.powi(2);
            }
            let (m3, m2) = (sum3 / 4000.0, sum2 / 4000.0);
            let p3 = (1.0 - 6.0 / (3.0 * n as f64)) * 3.0 * sigma2;
            let p2 = (1.0 - 3.0 / (2.0 * n as f64)) * 2.0 * sigma2;
            assert!((m3 - p3).abs() < 0.05 * p3, "3-D n {n}: {m3} vs {p3}");
            assert!((m2 - p2).abs() < 0.05 * p2, "2-D n {n}: {m2} vs {p2}");
        }
    }

    #[test]
    fn bad_sets_are_refused() {
        let p2 = vec![Point2::new(0.0, 0.0)];
        assert_eq!(closed_form_2d(&p2, &p2), Err(RegistrationError::TooFew(1)));
        let same = vec![Point2::new(1.0, 1.0); 3];
        assert!(closed_form_2d(&same, &same).is_err());
        let mut bad = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert!(linearised_3d(&bad, &bad, 5).is_ok());
        bad[1].x = f64::INFINITY;
        assert_eq!(
            linearised_3d(&bad, &bad, 5).map(|r| r.1),
            Err(RegistrationError::NonFinite(1))
        );
        let line: Vec<Point3<f64>> = (0..4).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert_eq!(
            linearised_3d(&line, &line, 1).map(|r| r.1),
            Err(RegistrationError::Degenerate)
        );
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
