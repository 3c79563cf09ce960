//! Controllers: they read only what sensors deliver (here the joint encoders of each
//! device) and write set-points for the devices. They never read the simulation's ground
//! truth (shared/design.md §2). One update per due control tick, for every robot's task:
//! a joint plan (`joint_trajectory`), a tool path by closed-form IK (`cartesian_path`,
//! [`cartesian`]) or beam targets of a C-arm (`carm_aim`, [`carm_aim`]).

pub mod carm_aim;
pub mod cartesian;
pub mod solve;

use crate::clock::{ScheduleCursor, Tick};
use crate::model::{ControllerModel, RobotModel, RobotTask};

/// Set-points produced by one controller update, one slot per robot (buffers reused
/// across ticks).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Commands {
    /// Joint set-point per robot (rad / m); meaningful where `fresh` is set.
    pub joint: Vec<Vec<f64>>,
    /// Which robots received a new set-point in this update.
    pub fresh: Vec<bool>,
    /// Events of this update: (robot, kind, message), e.g. an unreachable target.
    pub events: Vec<(usize, &'static str, String)>,
}

impl Commands {
    /// Buffers for robots with these joint counts.
    pub fn for_robots(dofs: impl Iterator<Item = usize>) -> Self {
        let joint: Vec<Vec<f64>> = dofs.map(|n| vec![0.0; n]).collect();
        let fresh = vec![false; joint.len()];
        Self {
            joint,
            fresh,
            events: Vec::new(),
        }
    }
}

/// What controllers read: the joint encoders of every device (rad / m), in robot order.
pub struct Inbox<'a> {
    /// Encoder reading per robot.
    pub encoders: &'a [Vec<f64>],
}

/// The per-robot state of a task.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    /// Joint plans need no state.
    Joint,
    /// State of a tool path.
    Cartesian(cartesian::CartesianState),
    /// State of a C-arm aim.
    Aim(carm_aim::AimState),
}

/// The changing state of the controller (style.md §3.1: parameters in the model, memory here).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    cursor: ScheduleCursor,
    /// One per robot.
    pub tasks: Vec<TaskState>,
}

impl ControllerState {
    /// The state at tick 0.
    pub fn initial(model: &ControllerModel) -> Self {
        Self {
            cursor: ScheduleCursor::default(),
            tasks: model
                .tasks
                .iter()
                .map(|t| match t {
                    RobotTask::Joint(_) => TaskState::Joint,
                    RobotTask::Cartesian(_) => {
                        TaskState::Cartesian(cartesian::CartesianState::default())
                    }
                    RobotTask::Aim(_) => TaskState::Aim(carm_aim::AimState::default()),
                })
                .collect(),
        }
    }
}

/// Runs the controller if it is due at `tick` (dt = physics step), writing `out`. Returns
/// whether it ran. The set-points computed at tick n are sent at tick n.
pub fn update(
    model: &ControllerModel,
    robots: &[RobotModel],
    st: &mut ControllerState,
    inbox: &Inbox<'_>,
    tick: Tick,
    dt_s: f64,
    out: &mut Commands,
) -> bool {
    out.fresh.fill(false);
    out.events.clear();
    if !st.cursor.due(&model.schedule, tick) {
        return false;
    }
    let t_s = tick as f64 * dt_s;
    for (i, (task, state)) in model.tasks.iter().zip(st.tasks.iter_mut()).enumerate() {
        let q = &inbox.encoders[i];
        match (task, state) {
            (RobotTask::Joint(plan), _) => {
                plan.trajectory.eval_into(t_s, &mut out.joint[i], None);
                out.fresh[i] = true;
            }
            (RobotTask::Cartesian(plan), TaskState::Cartesian(s)) => {
                match cartesian::update(plan, &robots[i], s, q, t_s, &mut out.joint[i]) {
                    Ok(true) => out.fresh[i] = true,
                    Ok(false) => {}
                    Err(msg) => out.events.push((i, "ik_failure", msg)),
                }
            }
            (RobotTask::Aim(plan), TaskState::Aim(s)) => {
                match carm_aim::update(plan, &robots[i], s, q, t_s, &mut out.joint[i]) {
                    Ok(true) => out.fresh[i] = true,
                    Ok(false) => {}
                    Err(msg) => out.events.push((i, "ik_failure", msg)),
                }
            }
            _ => {}
        }
    }
    true
}
