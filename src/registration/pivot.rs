//! Pivot calibration of a tracked pointer: the tip is held in a divot while the pointer is
//! pivoted about it, so every measured pose `world_from_tool_i = (R_i, p_i)` maps the one
//! unknown tip offset `t` (tool frame) to the one unknown pivot `c` (world):
//! `R_i t + p_i = c`. Stacked, `[R_i  −I] [t; c] = −p_i` is solved by least squares (SVD),
//! and the residual RMS `sqrt(mean ‖R_i t + p_i − c‖²)` is what PLUS reports as the
//! calibration error. Not in the book; the standard method of navigation toolkits, for the
//! tracked pointer of spec registration.md §11.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector3};

/// A solved pivot calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct PivotCalibration {
    /// The tip in the tool frame.
    pub tip_in_tool: Point3<f64>,
    /// The pivot (the divot) in the world frame.
    pub pivot_in_world: Point3<f64>,
    /// `‖R_i t + p_i − c‖` per pose: how far each pose puts the tip from the pivot.
    pub residuals: Vec<f64>,
    /// The RMS of the residuals.
    pub rms: f64,
    /// The ratio of the system's largest to smallest singular value: large when the poses
    /// barely rotate, or rotate about nearly one axis.
    pub condition: f64,
}

/// Poses that do not determine the tip.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PivotError {
    /// Fewer than three poses.
    #[error("{0} poses: at least 3, pivoting about two different axes, are needed")]
    TooFew(usize),
    /// A pose is NaN or infinite.
    #[error("pose {0} is not finite")]
    NonFinite(usize),
    /// The poses rotate about one axis, or not at all: the tip is undetermined along it.
    #[error(
        "the poses rotate about one axis or not at all (condition {condition:.3e}): tilt the pointer in two directions"
    )]
    Degenerate {
        /// The system's condition number.
        condition: f64,
    },
}

/// The largest condition accepted: beyond it the tip along the poorly seen axis is noise.
const MAX_CONDITION: f64 = 1e6;

/// Solves the pivot calibration from the delivered tool poses (any length unit; the result
/// is in it).
pub fn pivot_calibration(
    world_from_tool: &[Isometry3<f64>],
) -> Result<PivotCalibration, PivotError> {
    let n = world_from_tool.len();
    if n < 3 {
        return Err(PivotError::TooFew(n));
    }
    if let Some(i) = world_from_tool.iter().position(|p| {
        !(p.translation.vector.iter().all(|c| c.is_finite())
            && p.rotation.coords.iter().all(|c| c.is_finite()))
    }) {
        return Err(PivotError::NonFinite(i));
    }
    let mut a = DMatrix::<f64>::zeros(3 * n, 6);
    let mut b = DVector::<f64>::zeros(3 * n);
    for (i, pose) in world_from_tool.iter().enumerate() {
        let r = pose.rotation.to_rotation_matrix();
        a.view_mut((3 * i, 0), (3, 3)).copy_from(r.matrix());
        a.view_mut((3 * i, 3), (3, 3))
            .copy_from(&(-nalgebra::Matrix3::identity()));
        b.rows_mut(3 * i, 3).copy_from(&(-pose.translation.vector));
    }
    // Bounded iterations; the input is finite.
    let Some(svd) = nalgebra::linalg::SVD::try_new(a, true, true, f64::EPSILON, 1000) else {
        return Err(PivotError::Degenerate {
            condition: f64::INFINITY,
        });
    };
    let (s_max, s_min) = svd
        .singular_values
        .iter()
        .fold((0.0f64, f64::INFINITY), |(hi, lo), &s| {
            (hi.max(s), lo.min(s))
        });
    let condition = if s_min > 0.0 {
        s_max / s_min
    } else {
        f64::INFINITY
    };
    if !(condition <= MAX_CONDITION) {
        return Err(PivotError::Degenerate { condition });
    }
    let Ok(x) = svd.solve(&b, 0.0) else {
        return Err(PivotError::Degenerate { condition });
    };
    let tip = Vector3::new(x[0], x[1], x[2]);
    let pivot = Point3::new(x[3], x[4], x[5]);
    let residuals: Vec<f64> = world_from_tool
        .iter()
        .map(|pose| (pose * Point3::from(tip) - pivot).norm())
        .collect();
    let rms = (residuals.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
    Ok(PivotCalibration {
        tip_in_tool: Point3::from(tip),
        pivot_in_world: pivot,
        residuals,
        rms,
        condition,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};

    /// A pointer of tip `tip` (tool frame) pivoting in a divot at `pivot`: `n` poses tilted
    /// up to `max_tilt_deg` in two directions and spun about the shaft.
    fn pivoting(
        seed: u64,
        n: usize,
        tip: Vector3<f64>,
        pivot: Point3<f64>,
        max_tilt_deg: f64,
    ) -> Vec<Isometry3<f64>> {
        let mut rng = crate::rng::rng_for(seed, "pivot/poses");
        (0..n)
            .map(|_| {
                let tilt = max_tilt_deg.to_radians();
                let r = UnitQuaternion::from_euler_angles(
                    tilt * (2.0 * rng.random::<f64>() - 1.0),
                    tilt * (2.0 * rng.random::<f64>() - 1.0),
                    std::f64::consts::PI * (2.0 * rng.random::<f64>() - 1.0),
                );
                // R t + p = c  ⇒  p = c − R t.
                Isometry3::from_parts(Translation3::from(pivot.coords - r * tip), r)
            })
            .collect()
    }

    #[test]
    fn noise_free_poses_give_the_tip_and_the_pivot_exactly() {
        let tip = Vector3::new(3.0, -2.0, 150.0);
        let pivot = Point3::new(400.0, -120.0, 900.0);
        let poses = pivoting(1, 30, tip, pivot, 30.0);
        let c = pivot_calibration(&poses).unwrap();
        assert!((c.tip_in_tool.coords - tip).norm() < 1e-9, "{c:?}");
        assert!((c.pivot_in_world - pivot).norm() < 1e-9, "{c:?}");
        assert!(c.rms < 1e-9 && c.residuals.len() == 30);
    }

    /// Tracker noise on every pose (0.1 mm per coordinate on the position, 0.1° about a
    /// random axis on the orientation, about the optical tracker's tool-pose noise of
    /// spec §10.2): over 10 seeds of 200 poses the tip is within 0.1 mm, and the residual
    /// RMS is the size of the per-pose tip noise.
    #[test]
    fn tracker_noise_leaves_the_tip_within_a_tenth_of_a_millimetre() {
        let tip = Vector3::new(0.0, 0.0, 150.0);
        let pivot = Point3::new(0.0, 0.0, 1500.0);
        let position = Normal::new(0.0, 0.1).unwrap();
        let angle = Normal::new(0.0, 0.1f64.to_radians()).unwrap();
        for seed in 0..10 {
            let mut rng = crate::rng::rng_for(seed, "pivot/noise");
            let poses: Vec<_> = pivoting(seed, 200, tip, pivot, 25.0)
                .into_iter()
                .map(|p| {
                    let axis = nalgebra::Unit::new_normalize(Vector3::new(
                        position.sample(&mut rng),
                        position.sample(&mut rng),
                        position.sample(&mut rng),
                    ));
                    let dr = UnitQuaternion::from_axis_angle(&axis, angle.sample(&mut rng));
                    let dp = Vector3::new(
                        position.sample(&mut rng),
                        position.sample(&mut rng),
                        position.sample(&mut rng),
                    );
                    Isometry3::from_parts(
                        Translation3::from(p.translation.vector + dp),
                        p.rotation * dr,
                    )
                })
                .collect();
            let c = pivot_calibration(&poses).unwrap();
            let err = (c.tip_in_tool.coords - tip).norm();
            assert!(err < 0.1, "seed {seed}: tip error {err} mm");
            // Per pose: 0.1 mm × √3 of position, about 150 mm × 0.1° × √2 of tilt.
            let per_pose = (3.0 * 0.01 + 2.0 * (150.0 * 0.1f64.to_radians()).powi(2)).sqrt();
            assert!(
                c.rms > 0.5 * per_pose && c.rms < 1.5 * per_pose,
                "seed {seed}: rms {} vs {per_pose}",
                c.rms
            );
        }
    }

    #[test]
    fn poses_about_one_axis_too_few_or_not_finite_are_refused() {
        let tip = Vector3::new(0.0, 0.0, 150.0);
        let pivot = Point3::new(0.0, 0.0, 1000.0);
        // Spun about the shaft only: the tip along the shaft is undetermined.
        let spun: Vec<_> = (0..20)
            .map(|k| {
                let r = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3 * k as f64);
                Isometry3::from_parts(Translation3::from(pivot.coords - r * tip), r)
            })
            .collect();
        assert!(matches!(
            pivot_calibration(&spun),
            Err(PivotError::Degenerate { .. })
        ));
        // Not rotated at all.
        let still = vec![Isometry3::translation(1.0, 2.0, 3.0); 10];
        assert!(matches!(
            pivot_calibration(&still),
            Err(PivotError::Degenerate { .. })
        ));
        let poses = pivoting(2, 10, tip, pivot, 20.0);
        assert_eq!(pivot_calibration(&poses[..2]), Err(PivotError::TooFew(2)));
        let mut bad = poses.clone();
        bad[4].translation.vector.y = f64::NAN;
        assert_eq!(pivot_calibration(&bad), Err(PivotError::NonFinite(4)));
    }
}
