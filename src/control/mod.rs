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
pub mod hold_when_stale;
pub mod image_guided;
pub mod joint;
pub mod motion_compensation;
pub mod solve;
pub mod stack;

use stack::{CorrectorState, PlanCorrection, SafetyState, Verdict};

use crate::clock::{ScheduleCursor, Stamped, Tick};
use crate::events::RunEvent;
use crate::ids::{RobotId, SensorId, TaskId};
use crate::model::{RobotModel, TaskKind, TaskModel};
use crate::sensors::Reading;

/// What a task writes in one update: a joint set-point for its device (when `fresh`) and
/// the events of the update. Buffers are reused across ticks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Command {
    /// Joint set-point (rad / m); meaningful where `fresh` is set.
    pub joint: Vec<f64>,
    /// Whether this update produced a new set-point.
    pub fresh: bool,
    /// Events of this update, e.g. an unreachable target.
    pub events: Vec<RunEvent>,
    /// On-request sensors to sample at the next tick (an x-ray image, say).
    pub acquire: Vec<SensorId>,
    /// The executor could not reach its (moving) target this update.
    pub unreachable: bool,
    /// The plan moves the tool between its poses now (a beam stays off until it dwells).
    pub moving: bool,
    /// How far the tool is, by its encoders, from the pose asked (m, rad), for executors
    /// that serve a pose.
    pub pose_error: Option<(f64, f64)>,
}

/// What a task reads: the latest delivered reading of each sensor, by sensor index, and
/// the map from devices to their encoders. Built by the engine; a test can fill one by hand.
pub struct Inbox<'a> {
    /// Latest delivered sample of each sensor (None before the first one arrives).
    pub latest: &'a [Option<Stamped<Reading>>],
    /// The encoder sensor of each robot, by robot index.
    pub encoder_of: &'a [usize],
    /// Per sensor, per tool: when the tool was last measured in a delivered reading.
    pub tool_seen_at: &'a [Vec<Option<Tick>>],
}

impl Inbox<'_> {
    /// The latest joint reading of `robot`'s encoders (rad / m).
    pub fn encoders(&self, robot: RobotId) -> Option<&[f64]> {
        let s = *self.encoder_of.get(robot.index())?;
        match self.latest.get(s)?.as_ref()?.value {
            Reading::Joints(ref q) => Some(q),
            _ => None,
        }
    }

    /// The latest delivered reading of a sensor, with its stamps.
    pub fn reading(&self, sensor: SensorId) -> Option<&Stamped<Reading>> {
        self.latest.get(sensor.index())?.as_ref()
    }

    /// How old (ticks) the last delivered measurement of tool `tool` of tracker `sensor` is
    /// at `now`: the staleness a controller watches. None if it was never measured.
    pub fn tool_age(&self, sensor: SensorId, tool: usize, now: Tick) -> Option<Tick> {
        let seen = (*self.tool_seen_at.get(sensor.index())?.get(tool)?)?;
        Some(now.saturating_sub(seen))
    }
}

/// When a task runs: the tick and the time (s) of the update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskTime {
    /// The tick.
    pub tick: Tick,
    /// Its time (s).
    pub t_s: f64,
}

/// What an executor reads in one update: its inbox, the time, and the correctors' belief
/// about its plan.
#[derive(Clone, Copy)]
pub struct ExecInput<'a> {
    /// The delivered readings.
    pub inbox: &'a Inbox<'a>,
    /// When the update is due.
    pub now: TaskTime,
    /// The plan correction to apply to every planned pose or target.
    pub correction: &'a PlanCorrection,
}

/// The contract of every executor kind: parameters in `&self` (the model), memory in
/// `State`, inputs only from the inbox and the correctors' [`PlanCorrection`].
pub trait Executor {
    /// What the executor remembers between updates.
    type State;
    /// One update, due at `input.now`: writes `out.joint` and sets `out.fresh` for a new
    /// set-point, for the plan as `input.correction` maps it; failures become events in
    /// `out.events` (the device then holds).
    fn update(
        &self,
        id: TaskId,
        device: (RobotId, &RobotModel),
        st: &mut Self::State,
        input: &ExecInput<'_>,
        out: &mut Command,
    );
}

/// The state of one task, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    /// A joint plan.
    Joint(joint::JointState),
    /// A tool path.
    Cartesian(cartesian::CartesianState),
    /// A C-arm aim.
    Aim(carm_aim::AimState),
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
    /// The beam of a task with a `beam_enable` check, as decided at the last update (None
    /// for a task without a beam).
    pub beam_on: Option<bool>,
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
            },
            correction: PlanCorrection::default(),
            correctors: task
                .correctors
                .iter()
                .map(CorrectorState::initial)
                .collect(),
            safety: task.safety.iter().map(SafetyState::initial).collect(),
            held: false,
            beam_on: None,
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
    if !slot.correction.halted {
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
    slot.held = decision.verdict == Verdict::Hold;
    slot.beam_on = decision.beam_on;
    if slot.held {
        out.fresh = false;
    }
    true
}
