//! A control task as compiled from the scene: its device, its rate, and its stack (the
//! correctors, the one executor with its plan, the safety checks; style.md §6).

use crate::clock::Schedule;
use crate::ids::RobotId;

use super::carm_aim::AimPlan;
use super::cartesian::CartesianPlan;
use super::joint::JointPlan;
use super::replication::{ConsolePlan, ReplicationPlan};
use super::stack::{CorrectorKind, SafetyKind};
use super::virtual_wall::WallPlan;

/// A control task: what it does and the device it commands.
#[derive(Clone, Debug)]
pub struct TaskModel {
    /// Scene id (`<robot>.<kind>` for tasks written per robot).
    pub id: String,
    /// The device commanded.
    pub device: RobotId,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// When it runs.
    pub schedule: Schedule,
    /// Its executor: what it does.
    pub kind: TaskKind,
    /// Correctors, run before the executor in this order (style.md §6).
    pub correctors: Vec<CorrectorKind>,
    /// Safety checks, run after it.
    pub safety: Vec<SafetyKind>,
}

/// The kinds of control task.
#[derive(Clone, Debug)]
pub enum TaskKind {
    /// Follow a joint plan (`joint_trajectory`; robots without a task hold still).
    Joint(JointPlan),
    /// Follow a tool path by closed-form IK (`cartesian_path`).
    Cartesian(CartesianPlan),
    /// Aim a C-arm's beam at targets (`carm_aim`).
    Aim(AimPlan),
    /// Mode 4: the surgeon pushes a bur held inside the planned region (`virtual_wall`).
    VirtualWall(Box<WallPlan>),
    /// Mode 5's master: the hand's motion filtered and published, force fed back
    /// (`master_console`).
    Console(Box<ConsolePlan>),
    /// Mode 5's replicator: the master's motion scaled (`replication`).
    Replication(Box<ReplicationPlan>),
}

impl TaskKind {
    /// The scene's names of the executors (`executor = …`), in the enum's order.
    pub const NAMES: [&'static str; 6] = [
        "joint_trajectory",
        "cartesian_path",
        "carm_aim",
        "virtual_wall",
        "master_console",
        "replication",
    ];

    /// The scene's name of the executor.
    pub fn name(&self) -> &'static str {
        Self::NAMES[match self {
            TaskKind::Joint(_) => 0,
            TaskKind::Cartesian(_) => 1,
            TaskKind::Aim(_) => 2,
            TaskKind::VirtualWall(_) => 3,
            TaskKind::Console(_) => 4,
            TaskKind::Replication(_) => 5,
        }]
    }

    /// The joint plan, for joint tasks.
    pub fn joint_plan(&self) -> Option<&JointPlan> {
        match self {
            TaskKind::Joint(p) => Some(p),
            _ => None,
        }
    }
}
