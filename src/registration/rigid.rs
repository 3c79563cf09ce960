//! Closed-form point registration (spec registration.md §3.3; book §5.2, Notes refs Arun
//! and Horn): the rotation and translation minimising eq. 5.1, Σ‖R b_i + t − a_i‖².

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, UnitQuaternion, Vector3};

/// A rigid registration mapping the floating set onto the fixed one: `a ≈ R b + t`.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidRegistration {
    /// R, a proper rotation.
    pub rotation: Rotation3<f64>,
    /// t.
    pub translation: Vector3<f64>,
    /// Fiducial registration error: RMS of the residuals.
    pub fre: f64,
    /// ‖R b_i + t − a_i‖ per point.
    pub residuals: Vec<f64>,
}

impl RigidRegistration {
    /// `fixed_from_floating` as an isometry.
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(
            self.translation.into(),
            UnitQuaternion::from_rotation_matrix(&self.rotation),
        )
    }
}

/// Point sets that do not determine a rigid transform.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// The sets have different sizes.
    #[error("{fixed} fixed points but {floating} floating points")]
    Mismatch {
        /// Fixed points.
        fixed: usize,
        /// Floating points.
        floating: usize,
    },
    /// Fewer than three points.
    #[error("{0} points: at least 3 non-collinear points are needed")]
    TooFew(usize),
    /// A coordinate is NaN or infinite.
    #[error("point {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// The points are (nearly) collinear or coincident, so a rotation about their line is
    /// undetermined.
    #[error("the points are collinear or coincident: the rotation is undetermined")]
    Degenerate,
}

/// Centroids ā, b̄ and the centred cross-covariance `H = Σ (b_i − b̄)(a_i − ā)ᵀ`.
type Centred = (Vector3<f64>, Vector3<f64>, Matrix3<f64>);

/// [`Centred`] with the input checks and the degeneracy test shared by both solvers.
fn prepare(fixed: &[Point3<f64>], floating: &[Point3<f64>]) -> Result<Centred, RegistrationError> {
    if fixed.len() != floating.len() {
        return Err(RegistrationError::Mismatch {
            fixed: fixed.len(),
            floating: floating.len(),
        });
    }
    let n = fixed.len();
    if n < 3 {
        return Err(RegistrationError::TooFew(n));
    }
    for (i, (a, b)) in fixed.iter().zip(floating).enumerate() {
        if !(a
            .coords
            .iter()
            .chain(b.coords.iter())
            .all(|v| v.is_finite()))
        {
            return Err(RegistrationError::NonFinite(i));
        }
    }
    let mean = |s: &[Point3<f64>]| s.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let (a_bar, b_bar) = (mean(fixed), mean(floating));
    let mut h = Matrix3::zeros();
    let mut spread_b = Matrix3::zeros();
    for (a, b) in fixed.iter().zip(floating) {
        let (da, db) = (a.coords - a_bar, b.coords - b_bar);
        h += db * da.transpose();
        spread_b += db * db.transpose();
    }
    // The floating set must span a plane: its second principal spread is not negligible
    // against the first (collinear sets leave the rotation about their line free).
    let ev = spread_b.symmetric_eigenvalues();
    let mut sorted = [ev[0], ev[1], ev[2]];
    sorted.sort_by(|x, y| y.total_cmp(x));
    let (hi, mid) = (sorted[0], sorted[1]);
    if !(hi > 0.0) || !(mid > 1e-20 * hi) {
        return Err(RegistrationError::Degenerate);
    }
    if !h.iter().all(|v| v.is_finite()) {
        return Err(RegistrationError::NonFinite(0));
    }
    Ok((a_bar, b_bar, h))
}

fn finish(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
    rotation: Rotation3<f64>,
    a_bar: Vector3<f64>,
    b_bar: Vector3<f64>,
) -> RigidRegistration {
    let translation = a_bar - rotation * b_bar;
    let residuals: Vec<f64> = fixed
        .iter()
        .zip(floating)
        .map(|(a, b)| (rotation * b.coords + translation - a.coords).norm())
        .collect();
    let fre = (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt();
    RigidRegistration {
        rotation,
        translation,
        fre,
        residuals,
    }
}

/// Spec §3.3 "SVD (Arun/Kabsch)": `H = U S Vᵀ`, `R = V diag(1, 1, det(V Uᵀ)) Uᵀ` (the
/// reflection guard is mandatory), `t = ā − R b̄`.
pub fn kabsch(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
) -> Result<RigidRegistration, RegistrationError> {
    let (a_bar, b_bar, h) = prepare(fixed, floating)?;
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(RegistrationError::Degenerate);
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    // The product of orthogonal factors is orthogonal to round-off already.
    let r = Rotation3::from_matrix_unchecked(r);
    Ok(finish(fixed, floating, r, a_bar, b_bar))
}

/// Spec §3.3 "Horn unit quaternion": q is the eigenvector of the largest eigenvalue of the
/// symmetric 4×4 N built from `S = Σ (b_i−b̄)(a_i−ā)ᵀ`. Equal to [`kabsch`].
pub fn horn(
    fixed: &[Point3<f64>],
    floating: &[Point3<f64>],
) -> Result<RigidRegistration, RegistrationError> {
    let (a_bar, b_bar, s) = prepare(fixed, floating)?;
    let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
    let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
    let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
    #[rustfmt::skip]
    let n = Matrix4::new(
        sxx + syy + szz, syz - szy,        szx - sxz,        sxy - syx,
        syz - szy,       sxx - syy - szz,  sxy + syx,        szx + sxz,
        szx - sxz,       sxy + syx,        -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,        syz + szy,        -sxx - syy + szz,
    );
    let eig = n.symmetric_eigen();
    let mut best = 0;
    for i in 1..4 {
        if eig.eigenvalues[i] > eig.eigenvalues[best] {
            best = i;
        }
    }
    let q = eig.eigenvectors.column(best);
    let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    Ok(finish(
        fixed,
        floating,
        uq.to_rotation_matrix(),
        a_bar,
        b_bar,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::rng_for;
    use rand::RngExt;

    fn random_set(seed: u64, n: usize) -> Vec<Point3<f64>> {
        let mut r = rng_for(seed, "points");
        (0..n)
            .map(|_| {
                Point3::new(
                    r.random::<f64>() * 100.0,
                    r.random::<f64>() * 100.0,
                    r.random::<f64>() * 100.0,
                )
            })
            .collect()
    }

    #[test]
    fn kabsch_and_horn_recover_a_known_motion_and_agree() {
        let mut r = rng_for(11, "motions");
        for i in 0..200 {
            let axis = Vector3::new(
                r.random::<f64>() - 0.5,
                r.random::<f64>() - 0.5,
                r.random::<f64>() - 0.5,
            );
            // Angles up to π, including the half turn where R → q is delicate.
            let angle = if i == 0 {
                std::f64::consts::PI
            } else {
                r.random::<f64>() * std::f64::consts::PI
            };
            let rot = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let t = Vector3::new(10.0, -20.0, 5.0);
            let b = random_set(i, 3 + (i as usize % 5));
            let a: Vec<Point3<f64>> = b.iter().map(|p| rot * p + t).collect();
            for reg in [kabsch(&a, &b).unwrap(), horn(&a, &b).unwrap()] {
                assert!(
                    (reg.rotation.matrix() - rot.matrix()).amax() < 1e-9,
                    "case {i}"
                );
                assert!((reg.translation - t).amax() < 1e-7);
                assert!(reg.fre < 1e-7);
                assert!((reg.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn kabsch_never_returns_a_reflection() {
        // A mirrored set is best fitted by a reflection; the guard keeps R proper.
        let b = random_set(3, 6);
        let a: Vec<Point3<f64>> = b.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let reg = kabsch(&a, &b).unwrap();
        assert!((reg.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        assert!(reg.fre > 1.0);
    }

    #[test]
    fn degenerate_sets_are_refused() {
        let line: Vec<Point3<f64>> = (0..5)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        assert_eq!(kabsch(&line, &line), Err(RegistrationError::Degenerate));
        let same = vec![Point3::new(1.0, 1.0, 1.0); 4];
        assert_eq!(horn(&same, &same), Err(RegistrationError::Degenerate));
        let two = random_set(1, 2);
        assert_eq!(kabsch(&two, &two), Err(RegistrationError::TooFew(2)));
        let mut bad = random_set(1, 4);
        bad[2].y = f64::NAN;
        assert_eq!(
            kabsch(&bad, &random_set(2, 4)),
            Err(RegistrationError::NonFinite(2))
        );
        assert!(matches!(
            kabsch(&random_set(1, 4), &random_set(1, 3)),
            Err(RegistrationError::Mismatch { .. })
        ));
    }
}
