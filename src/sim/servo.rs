//! The servo model of a position-controlled joint drive.

use crate::clock::{LatencyQueue, Tick};

/// Limits of one joint, as the device enforces them (rapier ignores URDF velocity and effort
/// limits, so the device model does: style.md §6 "Device").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lowest position (rad or m); −∞ for a continuous joint.
    pub lower: f64,
    /// Highest position (rad or m); +∞ for a continuous joint.
    pub upper: f64,
    /// Speed limit (rad/s or m/s), > 0.
    pub velocity: f64,
    /// Acceleration limit (rad/s² or m/s²), > 0.
    pub acceleration: f64,
    /// Effort limit from the URDF (N·m or N); kept for force-controlled drives.
    pub effort: f64,
}

/// Static parameters of a position servo (clinical arms are position controlled).
///
/// Inputs: joint set-points from the controller. State: [`ServoState`]. Per tick n (dt):
/// the set-point sent at tick m arrives at tick `m + latency_ticks` (latency 0 = the same
/// tick); from there the drive's interpolator moves its internal set-point linearly from
/// where it was to the new one over `interpolation_ticks` (one control period, as robot
/// controllers interpolate between cycles, so a 250 Hz command stream does not kick a 1 kHz
/// drive every fourth tick); the internal set-point is clamped to the position limits; the
/// drive follows it as a first-order lag of bandwidth ω, `v* = ω (q_set − q)`, with v*
/// clamped to the speed limit and the change of v per tick to `a_max · dt`; then
/// `q[n+1] = q[n] + v · dt`.
///
/// For a reference r(t) whose speed is at most V per joint and which the limits never
/// saturate, the tracking error obeys `|r − q| ≤ V · (latency + T_ctrl + dt + 1/ω)`
/// (the interpolated set-point trails r by at most latency + T_ctrl, and the discrete lag's
/// ramp error is at most V/ω); [`Self::tracking_bound`] gives it, and the scene metric
/// `tracking_error_bound_ratio` compares the run against it.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoModel {
    /// Per-joint limits.
    pub limits: Vec<JointLimits>,
    /// Lag bandwidth ω (rad/s) = 2π · bandwidth_hz.
    pub omega_rad_s: f64,
    /// Command latency in ticks (rounded up from latency_ms).
    pub latency_ticks: Tick,
    /// Ticks over which a new set-point is interpolated (≥ 1; 1 = step at once).
    pub interpolation_ticks: Tick,
    /// Physics step (s).
    pub dt_s: f64,
}

/// Changing state of a [`ServoModel`].
#[derive(Clone, Debug, PartialEq)]
pub struct ServoState {
    /// Joint positions (rad or m).
    pub q: Vec<f64>,
    /// Joint velocities (rad/s or m/s).
    pub v: Vec<f64>,
    /// The interpolator's current set-point.
    pub active: Vec<f64>,
    /// Where the interpolation started.
    pub ramp_from: Vec<f64>,
    /// The last set-point received (where the interpolation ends).
    pub ramp_to: Vec<f64>,
    /// Ticks of the interpolation done.
    pub ramp_done: Tick,
    /// Set-points sent but not yet in force.
    pub pending: LatencyQueue<Vec<f64>>,
    /// Ticks in which any limit (position, speed, acceleration) clipped the motion.
    pub saturated_ticks: u64,
}

impl ServoModel {
    /// The state at rest at `q0` with set-point `q0`.
    pub fn initial_state(&self, q0: &[f64]) -> ServoState {
        ServoState {
            q: q0.to_vec(),
            v: vec![0.0; q0.len()],
            active: q0.to_vec(),
            ramp_from: q0.to_vec(),
            ramp_to: q0.to_vec(),
            ramp_done: self.interpolation_ticks,
            pending: LatencyQueue::default(),
            saturated_ticks: 0,
        }
    }

    /// Queues a set-point sent at tick `now`.
    pub fn command(&self, st: &mut ServoState, now: Tick, setpoint: &[f64]) {
        // Until issue 6 this reused the oldest *pending* buffer once more than 8 were in
        // flight, dropping set-points: with a latency of 40 ms at 250 Hz the arm never moved.
        let mut buf = st
            .pending
            .spare()
            .unwrap_or_else(|| Vec::with_capacity(setpoint.len()));
        buf.clear();
        buf.extend_from_slice(setpoint);
        st.pending.push(now, self.latency_ticks, buf);
    }

    /// Advances the drive from tick `now` to `now + 1`. Returns true if a limit clipped the
    /// motion in this tick.
    pub fn step(&self, st: &mut ServoState, now: Tick) -> bool {
        while let Some(sp) = st.pending.pop_due(now) {
            st.ramp_from.copy_from_slice(&st.active);
            let old = std::mem::replace(&mut st.ramp_to, sp.value);
            st.pending.recycle(old);
            st.ramp_done = 0;
        }
        let steps = self.interpolation_ticks.max(1);
        if st.ramp_done < steps {
            st.ramp_done += 1;
            let f = st.ramp_done as f64 / steps as f64;
            for j in 0..st.active.len() {
                st.active[j] = st.ramp_from[j] + (st.ramp_to[j] - st.ramp_from[j]) * f;
            }
        }
        let dt = self.dt_s;
        let mut saturated = false;
        for (j, lim) in self.limits.iter().enumerate() {
            let target = st.active[j].clamp(lim.lower, lim.upper);
            saturated |= target != st.active[j];
            let mut v = self.omega_rad_s * (target - st.q[j]);
            if v.abs() > lim.velocity {
                v = v.signum() * lim.velocity;
                saturated = true;
            }
            let dv_max = lim.acceleration * dt;
            let dv = v - st.v[j];
            if dv.abs() > dv_max {
                v = st.v[j] + dv.signum() * dv_max;
                saturated = true;
            }
            let mut q = st.q[j] + v * dt;
            if q < lim.lower || q > lim.upper {
                q = q.clamp(lim.lower, lim.upper);
                v = 0.0;
                saturated = true;
            }
            st.q[j] = q;
            st.v[j] = v;
        }
        if saturated {
            st.saturated_ticks += 1;
        }
        saturated
    }

    /// Worst-case tracking error (per joint, same unit as q) for a reference of speed at most
    /// `ref_speed[j]` commanded every `control_period_s`: see the type's documentation.
    pub fn tracking_bound(&self, ref_speed: &[f64], control_period_s: f64) -> Vec<f64> {
        let lag_s = self.latency_ticks as f64 * self.dt_s
            + control_period_s
            + self.dt_s
            + 1.0 / self.omega_rad_s;
        ref_speed.iter().map(|v| v * lag_s).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(latency_ticks: Tick) -> ServoModel {
        servo_with_accel(latency_ticks, 10.0)
    }

    fn servo_with_accel(latency_ticks: Tick, acceleration: f64) -> ServoModel {
        let lim = JointLimits {
            lower: -2.0,
            upper: 2.0,
            velocity: 1.0,
            acceleration,
            effort: 10.0,
        };
        ServoModel {
            limits: vec![lim],
            omega_rad_s: 2.0 * std::f64::consts::PI * 10.0,
            latency_ticks,
            interpolation_ticks: 1,
            dt_s: 1e-3,
        }
    }

    #[test]
    fn latency_zero_acts_in_the_same_tick_and_latency_two_two_ticks_later() {
        for lat in [0, 2] {
            let m = servo(lat);
            let mut st = m.initial_state(&[0.0]);
            m.command(&mut st, 5, &[0.1]);
            let mut first_move = None;
            for n in 5..12 {
                m.step(&mut st, n);
                if first_move.is_none() && st.q[0] != 0.0 {
                    first_move = Some(n);
                }
            }
            assert_eq!(first_move, Some(5 + lat));
        }
    }

    /// Regression (cause: the queue reused its oldest pending buffer past 8 in flight):
    /// with 100 set-points in flight every one still takes effect, in order.
    #[test]
    fn long_latency_delivers_every_setpoint() {
        let mut m = servo(400);
        m.interpolation_ticks = 4;
        let mut st = m.initial_state(&[0.0]);
        let mut applied = Vec::new();
        for n in 0..1200u64 {
            if n % 4 == 0 && n < 800 {
                m.command(&mut st, n, &[n as f64 * 1e-3]);
            }
            m.step(&mut st, n);
            if st.ramp_done == 1 {
                applied.push((n, st.ramp_to[0]));
            }
        }
        let want: Vec<(u64, f64)> = (0..200u64)
            .map(|k| (4 * k + 400, 4.0 * k as f64 * 1e-3))
            .collect();
        assert_eq!(applied, want);
        assert!(st.pending.is_empty());
    }

    #[test]
    fn settles_below_1e_4_rad_and_respects_speed_and_acceleration_limits() {
        let m = servo(2);
        let mut st = m.initial_state(&[0.0]);
        m.command(&mut st, 0, &[1.5]);
        let mut prev_v = 0.0;
        for n in 0..4000 {
            m.step(&mut st, n);
            assert!(st.v[0].abs() <= 1.0 + 1e-12);
            assert!((st.v[0] - prev_v).abs() <= 10.0 * 1e-3 + 1e-12);
            prev_v = st.v[0];
        }
        assert!(
            (st.q[0] - 1.5).abs() < 1e-4,
            "settled error {}",
            (st.q[0] - 1.5).abs()
        );
        assert!(st.saturated_ticks > 0);
    }

    #[test]
    fn interpolation_spreads_a_new_setpoint_over_the_control_period() {
        let mut m = servo(0);
        m.interpolation_ticks = 4;
        let mut st = m.initial_state(&[0.0]);
        m.command(&mut st, 0, &[0.4]);
        let mut seen = Vec::new();
        for n in 0..6 {
            m.step(&mut st, n);
            seen.push(st.active[0]);
        }
        let expect = [0.1, 0.2, 0.3, 0.4, 0.4, 0.4];
        for (a, b) in seen.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{seen:?}");
        }
    }

    #[test]
    fn position_limits_clip_the_setpoint() {
        let m = servo(0);
        let mut st = m.initial_state(&[0.0]);
        m.command(&mut st, 0, &[5.0]);
        for n in 0..10_000 {
            m.step(&mut st, n);
        }
        assert!(st.q[0] <= 2.0 && (st.q[0] - 2.0).abs() < 1e-6);
    }

    #[test]
    fn ramp_tracking_error_stays_within_the_bound() {
        // A ramp from rest needs ω·V of acceleration at its start; give the drive that much so
        // the limits never clip (the bound's premise).
        let ctrl_every = 4;
        let mut m = servo_with_accel(3, 100.0);
        m.interpolation_ticks = ctrl_every;
        let mut st = m.initial_state(&[0.0]);
        let speed = 0.5;
        let bound = m.tracking_bound(&[speed], ctrl_every as f64 * m.dt_s)[0];
        let mut worst: f64 = 0.0;
        for n in 0..3000u64 {
            if n % ctrl_every == 0 {
                m.command(&mut st, n, &[speed * n as f64 * m.dt_s]);
            }
            m.step(&mut st, n);
            let r = speed * (n + 1) as f64 * m.dt_s;
            worst = worst.max((r - st.q[0]).abs());
        }
        assert!(worst <= bound, "worst {worst} > bound {bound}");
        // The bound is not vacuous: the lag alone accounts for most of it.
        assert!(worst > 0.5 * bound, "worst {worst} ≪ bound {bound}");
    }
}
