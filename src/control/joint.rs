//! `mode = "joint_trajectory"`: the device follows a joint-space plan of cubic segments
//! through timed waypoints (book Ex. 4.8; spec kinematics.md §4.6). Open loop: it reads no
//! sensor, it sends the plan's value at each control tick. A joint plan has no pose to
//! correct, so validation gives it no correctors.

use crate::ids::{RobotId, TaskId};
use crate::kinematics::CubicTrajectory;
use crate::room::robot::RobotModel;

use super::contract::{Command, ExecInput, Executor};

/// A robot's joint-space plan and the points where it must have settled.
#[derive(Clone, Debug)]
pub struct JointPlan {
    /// Reference trajectory (rad / m).
    pub trajectory: CubicTrajectory,
    /// Settling checks, in time order.
    pub settle_checks: Vec<SettleCheck>,
}

/// "At `t_s` the arm rests at `q`", for the settled-error metric.
#[derive(Clone, Debug, PartialEq)]
pub struct SettleCheck {
    /// Label used in metric names (`wp2`: waypoint index 2).
    pub label: String,
    /// When it is checked (s): end of the hold, or the end of the run for the last waypoint.
    /// A check after the end of the run is not measured (the metric is null).
    pub t_s: f64,
    /// The waypoint (rad / m).
    pub q: Vec<f64>,
}

/// A joint plan needs no memory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointState;

impl Executor for JointPlan {
    type State = JointState;

    fn update(
        &self,
        _id: TaskId,
        _device: (RobotId, &RobotModel),
        _st: &mut JointState,
        input: &ExecInput<'_>,
        out: &mut Command,
    ) {
        let now = input.now;
        self.trajectory.eval_into(now.t_s, &mut out.joint, None);
        out.fresh = true;
    }
}
