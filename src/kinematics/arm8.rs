//! The eight-joint robot of §3.4 (Fig. 3.17): a two-joint positioning unit R1 carrying a
//! six-joint robot R2 on its flange. The book leaves the flange transform F and R1's link
//! length open (spec K-A29): both are parameters here. IK follows the book's scheme (spec
//! §4.6): choose (θ1, θ2) by a heuristic, then solve R2 in closed form.

use nalgebra::Isometry3;

use crate::kinematics::arm6::{Elbow6, Prefs6};
use crate::kinematics::dh::dh_transform;
use crate::kinematics::ik::{Config, IkError, joint_margin, within_limits};

/// R1 (rows (−90, 0, 0, θ1) and (0, a2_r1, 0, θ2)), the flange transform F (which must include
/// the height of R2's first link, as R2's base frame is at its shoulder), and R2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EightJoint {
    /// R1's link length.
    pub a2_r1: f64,
    /// `r1_flange_from_r2_base` [A: configurable, default identity].
    pub flange: Isometry3<f64>,
    /// The six-joint robot on R1's flange.
    pub r2: Elbow6,
}

impl EightJoint {
    /// `base_from_r2_base` for R1's joints.
    pub fn r2_base(&self, t1: f64, t2: f64) -> Isometry3<f64> {
        dh_transform(-std::f64::consts::FRAC_PI_2, 0.0, 0.0, t1)
            * dh_transform(0.0, self.a2_r1, 0.0, t2)
            * self.flange
    }

    /// Flange pose `⁰M₂^{R1}(θ1, θ2) · F · FK_R2(θ3..θ8)`.
    pub fn fk(&self, q: &[f64; 8]) -> Isometry3<f64> {
        self.r2_base(q[0], q[1]) * self.r2.fk(&[q[2], q[3], q[4], q[5], q[6], q[7]])
    }

    /// IK: keep the current (θ1, θ2) if R2 reaches `t` within `limits` with `cfg`; otherwise
    /// search (θ1, θ2) on a grid of `grid_step` rad within their limits for the solution with
    /// the largest sum of normalised joint-limit margins [A].
    pub fn ik(
        &self,
        t: &Isometry3<f64>,
        cfg: Config,
        current: &[f64; 8],
        limits: &[(f64, f64); 8],
        grid_step: f64,
    ) -> Result<[f64; 8], IkError> {
        let attempt = |t1: f64, t2: f64| -> Option<([f64; 8], f64)> {
            let local = self.r2_base(t1, t2).inverse() * t;
            let s = self
                .r2
                .ik(
                    &local,
                    cfg,
                    Prefs6 {
                        theta1: current[2],
                        theta4: current[5],
                    },
                )
                .ok()?;
            let q = [t1, t2, s[0], s[1], s[2], s[3], s[4], s[5]];
            if !within_limits(&q, limits) {
                return None;
            }
            let margin: f64 = q
                .iter()
                .zip(limits)
                .map(|(v, (lo, hi))| joint_margin(*v, *lo, *hi))
                .sum();
            Some((q, margin))
        };
        if let Some((q, _)) = attempt(current[0], current[1]) {
            return Ok(q);
        }
        let mut best: Option<([f64; 8], f64)> = None;
        let (lo1, hi1) = limits[0];
        let (lo2, hi2) = limits[1];
        let steps = |lo: f64, hi: f64| (((hi - lo) / grid_step).floor() as usize).min(10_000);
        for i in 0..=steps(lo1, hi1) {
            for k in 0..=steps(lo2, hi2) {
                let (t1, t2) = (lo1 + i as f64 * grid_step, lo2 + k as f64 * grid_step);
                if let Some((q, m)) = attempt(t1, t2)
                    && best.is_none_or(|(_, bm)| m > bm)
                {
                    best = Some((q, m));
                }
            }
        }
        best.map(|(q, _)| q).ok_or(IkError::OutsideLimits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_joint_ik_reproduces_the_pose_keeping_or_searching_the_positioning_unit() {
        let robot = EightJoint {
            a2_r1: 500.0,
            flange: Isometry3::translation(0.0, 0.0, 300.0),
            r2: Elbow6 {
                a2: 400.0,
                d4: 350.0,
                d6: 100.0,
            },
        };
        let q = [0.3, -0.4, 0.2, -0.5, 0.4, 0.3, 0.8, -0.2];
        let t = robot.fk(&q);
        let cfg = robot.r2.config(&[q[2], q[3], q[4], q[5], q[6], q[7]]);
        let limits = [(-std::f64::consts::PI, std::f64::consts::PI); 8];
        let kept = robot.ik(&t, cfg, &q, &limits, 0.1).unwrap();
        assert!((robot.fk(&kept).translation.vector - t.translation.vector).norm() < 1e-9);
        assert_eq!((kept[0], kept[1]), (q[0], q[1]));
        // From a positioning-unit pose that cannot reach, the grid search finds another.
        let far = [2.5, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let found = robot
            .ik(&t, cfg, &far, &limits, 10f64.to_radians())
            .unwrap();
        assert!((robot.fk(&found).translation.vector - t.translation.vector).norm() < 1e-9);
        assert!(robot.fk(&found).rotation.angle_to(&t.rotation) < 1e-9);
    }
}
