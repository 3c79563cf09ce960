//! `mode = "joint_trajectory"`: each robot follows timed joint waypoints, interpolated by
//! cubics (book Ex. 4.8, spec kinematics.md §5.9).
//!
//! Inputs: none (open loop). Output: a joint set-point per robot, `r(t_n)` of its plan.
//! State: the schedule cursor. Runs at `controller.rate_hz`; the set-point computed at tick
//! n is sent at tick n and held by the servo until the next update.

use crate::clock::{Schedule, ScheduleCursor, Tick};
use crate::control::Commands;
use crate::model::JointPlan;

/// State of the joint-trajectory controller.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointTrajectoryState {
    cursor: ScheduleCursor,
}

pub(super) fn update(
    plans: &[JointPlan],
    schedule: &Schedule,
    st: &mut JointTrajectoryState,
    tick: Tick,
    dt_s: f64,
    out: &mut Commands,
) -> bool {
    if !st.cursor.due(schedule, tick) {
        return false;
    }
    let t_s = tick as f64 * dt_s;
    for (i, plan) in plans.iter().enumerate() {
        plan.trajectory.eval_into(t_s, &mut out.joint[i], None);
        out.fresh[i] = true;
    }
    true
}
