//! `mode = "joint_trajectory"`: the device follows a joint-space plan of cubic segments
//! through timed waypoints (book Ex. 4.8; spec kinematics.md §4.6). Open loop: it reads no
//! sensor, it sends the plan's value at each control tick. A joint plan has no pose to
//! correct, so validation gives it no correctors.

use crate::ids::{RobotId, TaskId};
use crate::model::{JointPlan, RobotModel};

use super::{Command, ExecInput, Executor};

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
