//! The contracts of a task's stack (style.md §6): what a task reads ([`Inbox`], [`TaskTime`])
//! and writes ([`Command`]), what correctors keep about the plan ([`PlanCorrection`]), the
//! [`Executor`], [`Corrector`] and [`Safety`] traits, and the safety checks' [`Verdict`].
//! Apart from the kinds (`stack.rs`, `task.rs`) and the engine's loop (`mod.rs`), so that
//! a kind depends on the contract, not on the list of kinds.

use nalgebra::{Isometry3, Point3};

use crate::clock::{Stamped, Tick};
use crate::events::RunEvent;
use crate::ids::{RobotId, SensorId, StageId, TaskId};
use crate::navigation::state::StageState;
use crate::room::robot::RobotModel;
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
    /// A Cartesian set-point (where `fresh` is set), which the device resolves into joints in
    /// place of `joint`.
    pub cartesian: Option<CartesianSetpoint>,
    /// Joint torques for a torque drive (N·m / N), which the device cuts to its limits.
    pub torque: Option<Vec<f64>>,
    /// The tool (bur, beam) asked on or off; None leaves it as it is. Safety checks run
    /// after the executor and can only switch it off.
    pub tool_enable: Option<bool>,
    /// What this update tells the other tasks (they read it at their next update).
    pub output: Option<TaskOutput>,
}

/// A set-point in the room's frame that the device resolves (style.md §6 "Device").
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CartesianSetpoint {
    /// `world_from_tool`, by the arm's closed-form IK, the branch nearest its set-point.
    Pose(Isometry3<f64>),
    /// The tool point's velocity (m/s) and angular velocity (rad/s) in the world frame, held
    /// for `period_s`: joints by the arm's Jacobian (damped least squares), integrated from
    /// its last joint set-point.
    Twist {
        /// Linear velocity.
        linear: nalgebra::Vector3<f64>,
        /// Angular velocity.
        angular: nalgebra::Vector3<f64>,
        /// How long it is held (the task's period).
        period_s: f64,
    },
}

/// What a task publishes for the others (design.md §2.1: typed, read at the next update).
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutput {
    /// A master console's motion: the hand's pose at the master as measured, tremor filtered,
    /// and whether the clutch engages the replicator.
    MasterMotion(MasterMotion),
}

/// A master console's output (mode 5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MasterMotion {
    /// `world_from_master_tool` by the master's encoders.
    pub raw: Isometry3<f64>,
    /// The same with the tremor filtered out of its position.
    pub filtered: Isometry3<f64>,
    /// The clutch engages the replicator.
    pub engaged: bool,
    /// The safety clamp moved the filtered position this update.
    pub clamped: bool,
    /// When the encoders measured it.
    pub measured_at: Tick,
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
    /// What each navigation stage has delivered (digitised points, a calibrated tip), by
    /// stage index: for a task, every stage as updated in this tick.
    pub stages: &'a [StageState],
    /// What each task published at its last update before this tick, by task index.
    pub outputs: &'a [Option<TaskOutput>],
    /// The operator's switches (a clutch pedal), by input channel; other channels are None
    /// here (a hand's pose or push reaches a controller only through a sensor).
    pub switches: &'a [Option<bool>],
    /// The target poses commanded from outside (`[[task]] target.input`), by input channel;
    /// other channels are None here.
    pub targets: &'a [Option<Isometry3<f64>>],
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

    /// What navigation stage `stage` has delivered so far.
    pub fn stage(&self, stage: StageId) -> Option<&StageState> {
        self.stages.get(stage.index())
    }

    /// What task `task` last published.
    pub fn output(&self, task: TaskId) -> Option<&TaskOutput> {
        self.outputs.get(task.index())?.as_ref()
    }

    /// Whether the operator's switch on input channel `channel` is pressed (None before its
    /// first value, or for a channel that is not a switch).
    pub fn switch(&self, channel: usize) -> Option<bool> {
        *self.switches.get(channel)?
    }

    /// The latest target pose commanded on input channel `channel` (None before its first
    /// value, or for a channel that is not a task's target).
    pub fn target(&self, channel: usize) -> Option<&Isometry3<f64>> {
        self.targets.get(channel)?.as_ref()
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

/// What the correctors of a task believe about its plan, held between their updates.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanCorrection {
    /// The plan's poses were written in the room as registered; this maps them to where
    /// the anatomy is now believed to be (identity until a correction).
    pub world_from_plan: Isometry3<f64>,
    /// How many corrections were applied: an executor that solved for a target once solves
    /// again when this changes.
    pub revision: u32,
    /// A corrector stopped the plan (a deviation beyond its hard limit, which needs an
    /// operator): the executor no longer runs and the device holds.
    pub halted: bool,
    /// The correction follows moving anatomy at every tick (mode 3): an unreachable target
    /// is skipped instead of stopping the device.
    pub live: bool,
    /// A motion-compensation corrector's estimate of the moving target.
    pub tracking: Option<TrackingEstimate>,
    /// The plan waits for its registration: the executor does not run, the device holds
    /// and the plan's clock stands still (not a fault).
    pub awaiting: bool,
    /// The plan registered to a tracked reference base: what a `follow_reference`
    /// corrector needs to carry it with the base.
    pub anchor: Option<Anchor>,
}

/// A plan registered to a tracked reference base (book §1.1.2 "dynamic reference"): its
/// poses sit fixed in the base's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchor {
    /// The tracker that sees the base.
    pub tracker: SensorId,
    /// The base: its index among the tracker's tools.
    pub reference: usize,
    /// The room's calibration of the tracker.
    pub world_from_tracker: Isometry3<f64>,
    /// The plan in the base's frame.
    pub reference_from_plan: Isometry3<f64>,
}

/// What a motion-compensation corrector believes about the moving target at its last update
/// (the controller's own belief: metrics compare it with the truth).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackingEstimate {
    /// The correlation model exists.
    pub model_ready: bool,
    /// Every axis' predictor has warmed up (always, without prediction).
    pub predicting: bool,
    /// The surrogate features are within the model's training range (with a margin): the
    /// model was checked there.
    pub in_range: bool,
    /// The last x-ray pair's model residual (m), None before the first scored pair.
    pub residual_m: Option<f64>,
    /// The acquisition tick of the last x-ray the model was checked against.
    pub model_at: Option<Tick>,
    /// The measurement tick of the surrogate reading used.
    pub surrogate_at: Option<Tick>,
    /// The target estimated from the surrogate (world, m), at the surrogate's time.
    pub estimated_m: Option<Point3<f64>>,
    /// The target predicted over the horizon (world, m).
    pub predicted_m: Option<Point3<f64>>,
    /// The horizon of the prediction, from the surrogate's time (s).
    pub horizon_s: f64,
}

impl Default for PlanCorrection {
    fn default() -> Self {
        Self {
            world_from_plan: Isometry3::identity(),
            revision: 0,
            halted: false,
            live: false,
            tracking: None,
            awaiting: false,
            anchor: None,
        }
    }
}

/// The contract of a corrector: parameters in `&self`, memory in `State`, inputs from the
/// inbox; it updates the task's correction and reports what it did as events.
pub trait Corrector {
    /// What it remembers between updates.
    type State;
    /// One update at `now`.
    fn correct(
        &self,
        task: TaskId,
        st: &mut Self::State,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    );
}

/// What a safety check decides about the executor's command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The command goes to the device.
    Pass,
    /// No new set-point: the device holds the last one.
    Hold,
}

/// What the safety checks of a task decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decision {
    /// Whether the set-point goes to the device.
    pub verdict: Verdict,
    /// The beam, for a task with a `beam_enable` check: whether it may be on.
    pub beam_on: Option<bool>,
}

/// The contract of a safety check: it reads the command but cannot change it, so it can
/// only take motion away (a [`Verdict::Hold`]).
pub trait Safety {
    /// What it remembers between updates.
    type State;
    /// The verdict on `cmd` at `now`; transitions are reported as events.
    fn check(
        &self,
        task: TaskId,
        st: &mut Self::State,
        inbox: &Inbox<'_>,
        now: TaskTime,
        cmd: &Command,
        events: &mut Vec<RunEvent>,
    ) -> Verdict;
}
