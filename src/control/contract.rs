//! The contracts of a task's stack (style.md §6): what correctors keep about the plan
//! ([`PlanCorrection`]), the [`Corrector`] and [`Safety`] traits, and the safety checks'
//! [`Verdict`]. Apart from the kinds (`stack.rs`) so that a kind depends on the
//! contract, not on the list of kinds.

use nalgebra::{Isometry3, Point3};

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::TaskId;

use super::{Command, Inbox, TaskTime};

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
