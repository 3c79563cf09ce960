//! Motion replication (book ch. 9, §10.3; spec planning-replication-control.md §3.1, §3.3):
//! the clutch and scaling map from a master's (filtered) pose to the replicator's tool pose,
//! the speed limit of the tool, the hand-held laparoscope's reversal it avoids, and the
//! admittance law by which an actuated arm follows the operator's force once the payload's
//! gravity is taken out. Lengths in the caller's unit.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::statics::Wrench;

/// Spec §3.1 scaling: factor `s ∈ (0, 1]` and the rotation `R_map` from the master's
/// (display) frame to the replicator's (camera) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaling {
    /// s (book: 0.1, 1 cm of hand motion → 1 mm).
    pub scale: f64,
    /// R_map.
    pub tool_from_master: UnitQuaternion<f64>,
}

/// What the clutch stored when it engaged: the filtered master pose and the tool pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClutchAnchor {
    /// `X_m(t₀)` (filtered).
    pub master: Isometry3<f64>,
    /// `X_t(t₀)`.
    pub tool: Isometry3<f64>,
}

impl Scaling {
    /// Spec §3.1: the tool pose for the filtered master pose `master`:
    /// `p = p_t(t₀) + s R_map (p_m − p_m(t₀))` and, 1:1 incrementally,
    /// `R = R_map R_m R_m(t₀)ᵀ R_mapᵀ R_t(t₀)`.
    pub fn tool_pose(&self, anchor: &ClutchAnchor, master: &Isometry3<f64>) -> Isometry3<f64> {
        let r = self.tool_from_master;
        let dp = master.translation.vector - anchor.master.translation.vector;
        let p = anchor.tool.translation.vector + r * dp * self.scale;
        let rot = r
            * master.rotation
            * anchor.master.rotation.inverse()
            * r.inverse()
            * anchor.tool.rotation;
        Isometry3::from_parts(Translation3::from(p), rot)
    }
}

/// Moves `from` towards `to` by at most `max_speed · dt`; returns the new point and whether
/// the limit cut the step (spec §3.1 limits: a flag when saturating).
pub fn slew_limit(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    max_speed: f64,
    dt: f64,
) -> (Vector3<f64>, bool) {
    let d = to - from;
    let n = d.norm();
    let max = max_speed * dt;
    if n > max && n.is_finite() {
        (from + d * (max / n), true)
    } else if !n.is_finite() {
        (*from, true)
    } else {
        (*to, false)
    }
}

/// Spec TV-23 (book Fig. 10.5): the tip of a rigid tool through a fixed pivot at the origin,
/// `L_in` beyond it, when the hand is at `hand`: `T = −L_in H/‖H‖`. Moving the hand left moves
/// the tip right: the reversal a robotic mapping removes.
pub fn laparoscope_tip(hand: &Vector3<f64>, l_in: f64) -> Vector3<f64> {
    -hand.normalize() * l_in
}

/// Spec §3.3: the admittance by which an actuated arm follows its operator,
/// `v = K_v f_op`, `ω = K_ω m_op`, with a dead-band on the force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Admittance {
    /// K_v (length/(N·s)).
    pub k_v: f64,
    /// K_ω (rad/(N·m·s)).
    pub k_w: f64,
    /// Forces below this (N) are no push (spec [P] 0.5 N).
    pub dead_band_n: f64,
}

impl Admittance {
    /// The operator's wrench: the measured one less the payload's gravity (spec §3.3), so
    /// a payload alone never reads as a push.
    pub fn operator(measured: &Wrench, payload_gravity: &Wrench) -> Wrench {
        Wrench {
            force: measured.force - payload_gravity.force,
            moment: measured.moment - payload_gravity.moment,
        }
    }

    /// The commanded linear and angular velocity for the operator's wrench `op`.
    pub fn velocity(&self, op: &Wrench) -> (Vector3<f64>, Vector3<f64>) {
        if !(op.force.norm() >= self.dead_band_n) {
            return (Vector3::zeros(), Vector3::zeros());
        }
        (op.force * self.k_v, op.moment * self.k_w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::statics::payload_gravity_wrench;
    use approx::assert_relative_eq;
    use nalgebra::Point3;

    fn anchor() -> ClutchAnchor {
        ClutchAnchor {
            master: Isometry3::translation(0.3, 0.1, 0.2),
            tool: Isometry3::translation(-1.0, 2.0, 0.5),
        }
    }

    #[test]
    fn tv_22_scaling_and_mapping() {
        let s = Scaling {
            scale: 0.1,
            tool_from_master: UnitQuaternion::identity(),
        };
        let a = anchor();
        let moved = Isometry3::translation(10.0, 0.0, 0.0) * a.master;
        let tool = s.tool_pose(&a, &moved);
        assert_relative_eq!(
            tool.translation.vector - a.tool.translation.vector,
            Vector3::new(1.0, 0.0, 0.0),
            epsilon = 1e-12
        );
        let rz = Scaling {
            scale: 0.1,
            tool_from_master: UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                std::f64::consts::FRAC_PI_2,
            ),
        };
        let tool = rz.tool_pose(&a, &moved);
        assert_relative_eq!(
            tool.translation.vector - a.tool.translation.vector,
            Vector3::new(0.0, 1.0, 0.0),
            epsilon = 1e-12
        );
        // Orientation 1:1 incrementally: a master turn of 20° about its x turns the tool 20°
        // about the mapped axis (y under R_z(90°)).
        let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.35);
        let turned = Isometry3::from_parts(a.master.translation, turn * a.master.rotation);
        let tool = rz.tool_pose(&a, &turned);
        let delta = tool.rotation * a.tool.rotation.inverse();
        assert_relative_eq!(delta.angle(), 0.35, epsilon = 1e-12);
        assert_relative_eq!(
            delta.axis().unwrap().into_inner(),
            Vector3::y(),
            epsilon = 1e-12
        );
        // At engage the tool stays where it was (clutch).
        assert_relative_eq!(rz.tool_pose(&a, &a.master), a.tool, epsilon = 1e-12);
    }

    #[test]
    fn tv_23_laparoscope_reversal() {
        let tip = laparoscope_tip(&Vector3::new(10.0, 0.0, 200.0), 100.0);
        assert_relative_eq!(tip, Vector3::new(-4.9938, 0.0, -99.8752), epsilon = 1e-4);
        // The robotic mapping with s = 0.5 is not reversed: +5 mm for the hand's +10 mm.
        let s = Scaling {
            scale: 0.5,
            tool_from_master: UnitQuaternion::identity(),
        };
        let a = anchor();
        let t = s.tool_pose(&a, &(Isometry3::translation(10.0, 0.0, 0.0) * a.master));
        assert_relative_eq!(t.translation.x - a.tool.translation.x, 5.0, epsilon = 1e-12);
    }

    #[test]
    fn slew_limit_cuts_fast_steps() {
        let (p, cut) = slew_limit(&Vector3::zeros(), &Vector3::new(3.0, 4.0, 0.0), 50.0, 0.01);
        assert!(cut);
        assert_relative_eq!(p, Vector3::new(0.3, 0.4, 0.0), epsilon = 1e-12);
        let (p, cut) = slew_limit(&Vector3::zeros(), &Vector3::new(0.3, 0.0, 0.0), 50.0, 0.01);
        assert!(!cut);
        assert_eq!(p.x, 0.3);
        let (p, cut) = slew_limit(
            &Vector3::zeros(),
            &Vector3::new(f64::NAN, 0.0, 0.0),
            50.0,
            0.01,
        );
        assert!(cut);
        assert_eq!(p, Vector3::zeros());
    }

    /// TV-31: a 1-kg payload alone commands no motion in any orientation; a 5-N push along +x
    /// at K_v = 2 mm/(N·s) gives 10 mm/s.
    #[test]
    fn tv_31_gravity_compensation_and_admittance() {
        let adm = Admittance {
            k_v: 2.0,
            k_w: 0.0,
            dead_band_n: 0.5,
        };
        let g = Vector3::new(0.0, 0.0, -9.81);
        for k in 0..24 {
            let r = UnitQuaternion::from_euler_angles(0.3 * k as f64, -0.2 * k as f64, 0.1);
            let c = Point3::from(r * Vector3::new(0.0, 0.0, 0.08));
            let sensor = Point3::origin();
            let payload = payload_gravity_wrench(1.0, &c, &sensor, &g);
            let op = Admittance::operator(&payload, &payload);
            assert_eq!(adm.velocity(&op).0, Vector3::zeros());
            let measured = Wrench {
                force: payload.force + Vector3::new(5.0, 0.0, 0.0),
                moment: payload.moment,
            };
            let v = adm.velocity(&Admittance::operator(&measured, &payload)).0;
            assert_relative_eq!(v, Vector3::new(10.0, 0.0, 0.0), epsilon = 1e-12);
        }
        // Below the dead-band, and NaN, is no push.
        let small = Wrench::force(Vector3::new(0.4, 0.0, 0.0));
        assert_eq!(adm.velocity(&small).0, Vector3::zeros());
        let nan = Wrench::force(Vector3::new(f64::NAN, 0.0, 0.0));
        assert_eq!(adm.velocity(&nan).0, Vector3::zeros());
    }
    /// TV-43: a 20-mm circle at 0.5 Hz with a 0.1-mm 10-Hz tremor (and σ = 0.01 mm noise),
    /// TF-B at 160 Hz with J = 4 and every band removed, scaled by 0.1: a circle of radius
    /// 20 · 0.1 · 0.99591 = 1.99182 mm, lagging 46.875 ms, with no 10-Hz left; with noise the
    /// tool follows 0.1 × MA16(intended) to within 0.1 × the noise's share.
    #[test]
    fn tv_43_scaled_tremor_free_circle() {
        use crate::motion::tremor::{BandFilter, amplitude_at};
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let fs = 160.0;
        let tau = std::f64::consts::TAU;
        let intended = |n: usize| {
            let t = n as f64 / fs;
            Vector3::new(
                20.0 * (tau * 0.5 * t).cos(),
                20.0 * (tau * 0.5 * t).sin(),
                0.0,
            )
        };
        let tremor = |n: usize| {
            let t = n as f64 / fs;
            Vector3::new(
                0.1 * (tau * 10.0 * t).sin(),
                0.1 * (tau * 10.0 * t + 0.7).sin(),
                0.0,
            )
        };
        let s = Scaling {
            scale: 0.1,
            tool_from_master: UnitQuaternion::identity(),
        };
        let pi = std::f64::consts::PI;
        let gain = (pi * 0.5 * 16.0 / fs).sin() / (16.0 * (pi * 0.5 / fs).sin());
        assert!((gain - 0.99591).abs() < 5e-6);
        for noisy in [false, true] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43);
            let normal = Normal::new(0.0, 0.01).unwrap();
            let mut filter = BandFilter::new(vec![0.0; 4]);
            let mut anchor = None;
            let mut radius = Vec::new();
            let (mut resid_x, mut err2, mut count) = (Vec::new(), 0.0, 0);
            let mut raw_hist: Vec<Vector3<f64>> = Vec::new();
            for n in 0..3200 {
                let noise = if noisy {
                    Vector3::new(normal.sample(&mut rng), normal.sample(&mut rng), 0.0)
                } else {
                    Vector3::zeros()
                };
                let m = intended(n) + tremor(n) + noise;
                raw_hist.push(intended(n));
                let f = filter.filter(&m);
                if n < 15 {
                    continue;
                }
                let pose = Isometry3::translation(f.x, f.y, f.z);
                let a = *anchor.get_or_insert(ClutchAnchor {
                    master: Isometry3::translation(0.0, 0.0, 0.0),
                    tool: Isometry3::translation(0.0, 0.0, 0.0),
                });
                let tool = s.tool_pose(&a, &pose).translation.vector;
                radius.push(tool.norm());
                // The intended circle delayed by 7.5 samples and scaled by the MA's gain.
                let t = n as f64 / fs - 0.046875;
                let ideal =
                    Vector3::new((tau * 0.5 * t).cos(), (tau * 0.5 * t).sin(), 0.0) * (2.0 * gain);
                resid_x.push(tool.x - ideal.x);
                let ma16: Vector3<f64> = raw_hist[n - 15..=n].iter().sum::<Vector3<f64>>() / 16.0;
                err2 += (tool - ma16 * 0.1).norm_squared();
                count += 1;
            }
            let r_mean = radius.iter().sum::<f64>() / radius.len() as f64;
            assert!((r_mean - 1.99182).abs() < 1e-4, "{r_mean}");
            if !noisy {
                assert!(radius.iter().all(|r| (r - 1.99182).abs() < 1e-4));
                assert!(resid_x.iter().all(|r| r.abs() < 1e-12), "lag 46.875 ms");
                assert!(amplitude_at(&resid_x, 10.0, fs) < 1e-9);
                assert!((err2 / count as f64).sqrt() < 1e-12);
            } else {
                // σ/√16 = 2.5 µm of noise at the master, 0.25 µm at the tool.
                assert!(
                    (err2 / count as f64).sqrt() <= 0.001,
                    "{}",
                    (err2 / count as f64).sqrt()
                );
            }
        }
    }
}
