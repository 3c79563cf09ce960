//! Singularities and the dexterity measure (§4.5, eq. 4.100; spec kinematics.md §6.1–6.2).

use nalgebra::DMatrix;

/// The book's dexterity `d = √|det(JᵀJ)|` for a 6×m Jacobian with m ≤ 6, and
/// `√det(JJᵀ)` (Yoshikawa's manipulability) when the arm is redundant (more columns than
/// rows), where det(JᵀJ) ≡ 0 (spec K-A22).
pub fn dexterity(j: &DMatrix<f64>) -> f64 {
    let g = if j.ncols() <= j.nrows() {
        j.transpose() * j
    } else {
        j * j.transpose()
    };
    g.determinant().abs().sqrt()
}

/// Dexterity on a subset of the rows (e.g. only v_x, v_y for a planar arm), which avoids
/// mixing lengths with the dimensionless angular rows (spec §6.2 [A]).
pub fn dexterity_of_rows(j: &DMatrix<f64>, rows: &[usize]) -> f64 {
    let sub = DMatrix::from_fn(rows.len(), j.ncols(), |r, c| j[(rows[r], c)]);
    dexterity(&sub)
}

/// `σ_min < tol · σ_max` (spec §6.1 API, tol = 1e-9 by default): rank deficiency of J.
pub fn is_singular(j: &DMatrix<f64>, tol: f64) -> bool {
    let sv = j.clone().svd(false, false).singular_values;
    let max = sv.max();
    let needed = j.nrows().min(j.ncols());
    let min = if sv.len() < needed {
        0.0
    } else {
        sv.iter()
            .take(needed)
            .copied()
            .fold(f64::INFINITY, f64::min)
    };
    max == 0.0 || min < tol * max
}

/// `n` nearly uniform unit directions on the sphere (Fibonacci lattice).
pub fn fibonacci_directions(n: usize) -> Vec<nalgebra::Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            nalgebra::Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// A pose at `p` whose z axis (the tool approach) is `approach`; the roll about it is
/// arbitrary (spec §6.3: the last roll joint supplies it).
pub fn pose_with_approach(
    p: &nalgebra::Vector3<f64>,
    approach: &nalgebra::Vector3<f64>,
) -> nalgebra::Isometry3<f64> {
    let z = approach.normalize();
    let helper = if z.x.abs() < 0.9 {
        nalgebra::Vector3::x()
    } else {
        nalgebra::Vector3::y()
    };
    let x = helper.cross(&z).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::from(*p),
        nalgebra::UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The solid-angle dexterity of the seven-joint arm at point `p` (book §3.8, Example 3.2;
/// spec §6.3): the share of `directions` along which the flange can point at `p` with some
/// branch (elbow, hand, b3 = +1; plus shoulder) and some Δ of `deltas`, within `limits`
/// (joint 7, the roll, is not checked). Δ = [0] with joint 3 locked at 0 is the book's
/// "six-joint version".
pub fn reachable_fraction_lbr7(
    robot: &crate::kinematics::arm7::Lbr7,
    p: &nalgebra::Vector3<f64>,
    directions: &[nalgebra::Vector3<f64>],
    deltas: &[f64],
    limits: &[(f64, f64); 7],
) -> f64 {
    use crate::kinematics::arm7::{Lbr7, Prefs7};
    let configs = Lbr7::configs();
    let reached = directions
        .iter()
        .filter(|d| {
            let t = pose_with_approach(p, d);
            deltas.iter().any(|&delta| {
                robot
                    .ik_all_array(&t, delta, Prefs7::default())
                    .iter()
                    .zip(&configs)
                    .any(|(q, c)| {
                        c.b3 == 1
                            && q.is_some_and(|q| {
                                q.iter()
                                    .zip(limits)
                                    .take(6)
                                    .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
                            })
                    })
            })
        })
        .count();
    reached as f64 / directions.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::dh::{DhChain, DhRow};
    use approx::assert_relative_eq;

    fn planar(l: &[f64]) -> DhChain {
        DhChain::new(
            l.iter()
                .map(|&li| DhRow::revolute_deg(0.0, li, 0.0, 0.0))
                .collect(),
        )
    }

    #[test]
    fn tv_k28_two_link_jacobian_and_inverse() {
        let j = planar(&[1.0, 1.0])
            .jacobian(&[std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2])
            .unwrap();
        let tip = planar(&[1.0, 1.0])
            .fk(&[std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2])
            .unwrap();
        assert_relative_eq!(tip.translation.x, 1.0, epsilon = 1e-15);
        assert_relative_eq!(tip.translation.y, 1.0, epsilon = 1e-15);
        let j2 = nalgebra::Matrix2::new(j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]);
        assert_relative_eq!(
            j2,
            nalgebra::Matrix2::new(-1.0, 0.0, 1.0, 1.0),
            epsilon = 1e-15
        );
        let inv = j2.try_inverse().unwrap();
        assert_relative_eq!(inv, j2, epsilon = 1e-15);
        let d = inv * nalgebra::Vector2::new(1e-4, 0.0);
        assert_relative_eq!(d, nalgebra::Vector2::new(-1e-4, 1e-4), epsilon = 1e-18);
    }

    #[test]
    fn tv_k29_two_link_inverse_closed_form() {
        let (l1, l2, t) = (0.7, 0.5, [0.4, 1.1]);
        let j = planar(&[l1, l2]).jacobian(&t).unwrap();
        let j2 = nalgebra::Matrix2::new(j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]);
        assert_relative_eq!(j2.determinant(), 0.3119225760, epsilon = 1e-9);
        let v = j2.try_inverse().unwrap() * nalgebra::Vector2::new(1.0, 0.0);
        assert_relative_eq!(
            v,
            nalgebra::Vector2::new(0.1133890380, -2.1803849702),
            epsilon = 1e-9
        );
        // eq. 4.34: (c12/(l1 s2), −c1/(l2 s2) − c12/(l1 s2)).
        let (c1, c12, s2) = (t[0].cos(), (t[0] + t[1]).cos(), t[1].sin());
        assert_relative_eq!(
            v,
            nalgebra::Vector2::new(c12 / (l1 * s2), -c1 / (l2 * s2) - c12 / (l1 * s2)),
            epsilon = 1e-12
        );
    }

    #[test]
    fn tv_k30_tv_k31_tv_k32_dexterity_of_planar_arms() {
        let j3 = planar(&[0.7, 0.5, 0.3])
            .jacobian(&[0.4, 1.1, -0.6])
            .unwrap();
        assert_relative_eq!(
            dexterity_of_rows(&j3, &[0, 1, 5]),
            0.3119225760,
            epsilon = 1e-9
        );
        let j2 = planar(&[0.7, 0.5]).jacobian(&[0.4, 1.1]).unwrap();
        assert_relative_eq!(dexterity(&j2), 0.7663521993, epsilon = 1e-9);
        assert_relative_eq!(
            dexterity(&j2),
            0.7 * (1.0 + 0.25 * 1.1f64.sin().powi(2)).sqrt(),
            epsilon = 1e-12
        );
        let stretched = planar(&[0.7, 0.5]).jacobian(&[0.4, 0.0]).unwrap();
        assert_relative_eq!(dexterity(&stretched), 0.7, epsilon = 1e-12);
        assert_relative_eq!(
            dexterity_of_rows(&j2, &[0, 1]),
            0.3119225760,
            epsilon = 1e-9
        );
        assert!(is_singular(
            &DMatrix::from_fn(2, 2, |r, c| stretched[(r, c)]),
            1e-9
        ));
        let one = planar(&[1.0]).jacobian(&[0.3]).unwrap();
        let want = [-(0.3f64.sin()), 0.3f64.cos(), 0.0, 0.0, 0.0, 1.0];
        for (i, w) in want.iter().enumerate() {
            assert_relative_eq!(one[(i, 0)], *w, epsilon = 1e-15);
        }
    }
}
