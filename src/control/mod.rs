//! Controllers: they read only what sensors deliver (nothing yet in the joint-trajectory
//! mode, which runs open loop on its plan) and write set-points for the devices. They never
//! read the simulation's ground truth (shared/design.md §2).

mod joint_trajectory;

pub use joint_trajectory::JointTrajectoryState;

use crate::clock::Tick;
use crate::model::{ControlMode, ControllerModel};

/// Set-points produced by one controller update, one slot per robot (buffers reused
/// across ticks).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Commands {
    /// Joint set-point per robot (rad / m); meaningful where `fresh` is set.
    pub joint: Vec<Vec<f64>>,
    /// Which robots received a new set-point in this update.
    pub fresh: Vec<bool>,
}

impl Commands {
    /// Buffers for robots with these joint counts.
    pub fn for_robots(dofs: impl Iterator<Item = usize>) -> Self {
        let joint: Vec<Vec<f64>> = dofs.map(|n| vec![0.0; n]).collect();
        let fresh = vec![false; joint.len()];
        Self { joint, fresh }
    }
}

/// The changing state of the controller.
#[derive(Clone, Debug, PartialEq)]
pub enum ControllerState {
    /// State of [`ControlMode::JointTrajectory`].
    JointTrajectory(JointTrajectoryState),
}

impl ControllerState {
    /// The state at tick 0.
    pub fn initial(model: &ControllerModel) -> Self {
        match &model.mode {
            ControlMode::JointTrajectory { .. } => {
                ControllerState::JointTrajectory(JointTrajectoryState::default())
            }
        }
    }
}

/// Runs the controller if it is due at `tick` (dt = physics step), writing `out`. Returns
/// whether it ran.
pub fn update(
    model: &ControllerModel,
    st: &mut ControllerState,
    tick: Tick,
    dt_s: f64,
    out: &mut Commands,
) -> bool {
    out.fresh.fill(false);
    match (&model.mode, st) {
        (ControlMode::JointTrajectory { plans }, ControllerState::JointTrajectory(s)) => {
            joint_trajectory::update(plans, &model.schedule, s, tick, dt_s, out)
        }
    }
}
