//! Control tasks (style.md §6 "Controller"; design.md §2.1): each task names the device it
//! commands and reads only its [`Inbox`], the readings the sensors delivered; it never reads
//! the simulation's ground truth. A task is a stack ([`stack`]): correctors, then exactly one
//! executor, then safety checks.
//!
//! Executor kinds: a joint plan (`joint_trajectory`, [`joint`]), a tool path by closed-form
//! IK (`cartesian_path`, [`cartesian`]) and beam targets of a C-arm (`carm_aim`,
//! [`carm_aim`]). Each implements [`Executor`]; what they share (schedule, the command
//! buffer, the stack's order, events) is handled here, once.

pub mod beam_enable;
pub mod carm_aim;
pub mod cartesian;
pub mod contract;
pub mod drr_registration;
pub mod fixation_watchdog;
pub mod follow_reference;
pub mod frame_registration;
pub mod hold_when_stale;
pub mod image_guided;
pub mod joint;
pub mod motion_compensation;
pub mod point_registration;
pub mod replication;
pub mod solve;
pub mod stack;
pub mod task;
pub mod virtual_wall;

pub use contract::{Command, ExecInput, Executor, Inbox, TaskTime};
pub use task::{TaskKind, TaskModel};

use contract::{PlanCorrection, Verdict};
use stack::{CorrectorState, SafetyState};

use crate::clock::{ScheduleCursor, Tick};
use crate::ids::TaskId;
use crate::room::robot::RobotModel;

/// The state of one task, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    /// A joint plan.
    Joint(joint::JointState),
    /// A tool path.
    Cartesian(cartesian::CartesianState),
    /// A C-arm aim.
    Aim(carm_aim::AimState),
    /// A virtual wall.
    VirtualWall(Box<virtual_wall::WallState>),
    /// A master console.
    Console(Box<replication::ConsoleState>),
    /// A replicator.
    Replication(Box<replication::ReplicationState>),
}

/// The changing state of one task: its schedule cursor and the memory of each layer.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSlot {
    cursor: ScheduleCursor,
    /// The executor's memory.
    pub state: TaskState,
    /// What the correctors believe, held between their updates.
    pub correction: PlanCorrection,
    /// Each corrector's memory, in stack order.
    pub correctors: Vec<CorrectorState>,
    /// Each safety check's memory, in stack order.
    pub safety: Vec<SafetyState>,
    /// Whether the safety checks held the device at the last update.
    pub held: bool,
    /// Ticks the plan's clock stood still while the device was held: a held plan resumes
    /// where it stopped instead of jumping to where its clock would be.
    pub paused_ticks: Tick,
    /// The tick of the last update.
    pub last_tick: Tick,
    /// The physics step (s), for the plan's time.
    tick_s: f64,
}

impl TaskSlot {
    /// The state at tick 0, on a clock of step `tick_s` (s).
    pub fn initial(task: &TaskModel, tick_s: f64) -> Self {
        Self {
            cursor: ScheduleCursor::default(),
            state: match &task.kind {
                TaskKind::Joint(_) => TaskState::Joint(joint::JointState),
                TaskKind::Cartesian(_) => TaskState::Cartesian(Default::default()),
                TaskKind::Aim(_) => TaskState::Aim(Default::default()),
                TaskKind::VirtualWall(_) => TaskState::VirtualWall(Default::default()),
                TaskKind::Console(_) => TaskState::Console(Default::default()),
                TaskKind::Replication(_) => TaskState::Replication(Default::default()),
            },
            correction: PlanCorrection::default(),
            correctors: task
                .correctors
                .iter()
                .map(CorrectorState::initial)
                .collect(),
            safety: task.safety.iter().map(SafetyState::initial).collect(),
            held: false,
            paused_ticks: 0,
            last_tick: 0,
            tick_s,
        }
    }

    /// Where the plan's clock is at `tick`: the time, less the time it stood still while
    /// the device was held (frozen during a hold).
    pub fn plan_tick(&self, tick: Tick) -> Tick {
        let at = if self.held { self.last_tick } else { tick };
        at.saturating_sub(self.paused_ticks)
    }

    /// [`Self::plan_tick`] as a time (s).
    pub fn plan_time(&self, tick: Tick) -> TaskTime {
        let tick = self.plan_tick(tick);
        TaskTime {
            tick,
            t_s: tick as f64 * self.tick_s,
        }
    }
}

/// Runs task `id` if it is due at `now`, writing `out`: its correctors, its executor (unless
/// a corrector halted the plan) on the plan's clock, then its safety checks, which may
/// withdraw the set-point; while they do, the plan's clock stands still. Returns whether it
/// ran. The set-point computed at tick n is sent at tick n.
pub fn update(
    id: TaskId,
    task: &TaskModel,
    robots: &[RobotModel],
    slot: &mut TaskSlot,
    inbox: &Inbox<'_>,
    now: TaskTime,
    out: &mut Command,
) -> bool {
    out.fresh = false;
    out.unreachable = false;
    out.moving = false;
    out.pose_error = None;
    out.cartesian = None;
    out.torque = None;
    out.tool_enable = None;
    out.output = None;
    out.events.clear();
    out.acquire.clear();
    if !slot.cursor.due(&task.schedule, now.tick) {
        return false;
    }
    if slot.held {
        slot.paused_ticks += now.tick - slot.last_tick;
    }
    slot.last_tick = now.tick;
    slot.held = false;
    let plan_now = slot.plan_time(now.tick);
    stack::correct_all(
        id,
        &task.correctors,
        &mut slot.correctors,
        inbox,
        now,
        &mut slot.correction,
        &mut out.events,
    );
    let waits = slot.correction.awaiting;
    if !slot.correction.halted && !waits {
        let device = (task.device, &robots[task.device.index()]);
        let input = ExecInput {
            inbox,
            now: plan_now,
            correction: &slot.correction,
        };
        match (&task.kind, &mut slot.state) {
            (TaskKind::Joint(p), TaskState::Joint(s)) => p.update(id, device, s, &input, out),
            (TaskKind::Cartesian(p), TaskState::Cartesian(s)) => {
                p.update(id, device, s, &input, out)
            }
            (TaskKind::Aim(p), TaskState::Aim(s)) => p.update(id, device, s, &input, out),
            (TaskKind::VirtualWall(p), TaskState::VirtualWall(s)) => {
                p.update(id, device, s, &input, out)
            }
            (TaskKind::Console(p), TaskState::Console(s)) => p.update(id, device, s, &input, out),
            (TaskKind::Replication(p), TaskState::Replication(s)) => {
                p.update(id, device, s, &input, out)
            }
            // The slot was built from this task: the kinds always match.
            _ => {}
        }
    }
    let mut events = std::mem::take(&mut out.events);
    let decision = stack::check_all(
        id,
        &task.safety,
        &mut slot.safety,
        inbox,
        now,
        &slot.correction,
        out,
        &mut events,
    );
    out.events = events;
    slot.held = decision.verdict == Verdict::Hold || waits;
    // The beam enable gates the tool like any other safety check: what it allows is what
    // reaches the device, and a held device never has its tool on.
    if let Some(on) = decision.beam_on {
        out.tool_enable = Some(on && out.tool_enable != Some(false));
    }
    if slot.held {
        out.fresh = false;
        out.cartesian = None;
        if out.tool_enable == Some(true) {
            out.tool_enable = Some(false);
        }
    }
    true
}
