//! The stack of one control task (style.md §6 "Composing the B§10.6 modes"; control spec
//! §4.8): its correctors run first and keep a [`PlanCorrection`], exactly one executor turns
//! the corrected plan into a set-point, and its safety checks run last and can only take
//! motion away. The order is fixed; the scene lists the correctors and checks of each task.
//!
//! Corrector kinds: `image_guided` (mode 2, [`super::image_guided`]) and
//! `motion_compensation` (mode 3, [`super::motion_compensation`]). Safety kinds:
//! `hold_when_stale` ([`super::hold_when_stale`]) and `beam_enable`
//! ([`super::beam_enable`]), which gates a LINAC's beam and must come last.

use nalgebra::{Isometry3, Point3};

use super::beam_enable::{BeamEnable, BeamState};
use super::motion_compensation::{MotionCompensation, MotionState};
use crate::clock::Tick;

use crate::events::RunEvent;
use crate::ids::TaskId;

use super::hold_when_stale::{HoldState, HoldWhenStale};
use super::image_guided::{ImageGuided, ImageGuidedState};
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

/// The kinds of corrector.
#[derive(Clone, Debug, PartialEq)]
pub enum CorrectorKind {
    /// Mode 2: re-registers the plan from intermittent x-ray images of the fiducials.
    ImageGuided(ImageGuided),
    /// Mode 3: follows the breathing target through correlation and prediction.
    MotionCompensation(Box<MotionCompensation>),
}

impl CorrectorKind {
    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            CorrectorKind::ImageGuided(_) => "image_guided",
            CorrectorKind::MotionCompensation(_) => "motion_compensation",
        }
    }
}

/// The state of one corrector, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum CorrectorState {
    /// Of an image-guided corrector.
    ImageGuided(ImageGuidedState),
    /// Of a motion-compensation corrector.
    MotionCompensation(Box<MotionState>),
}

impl CorrectorState {
    /// The state at tick 0.
    pub fn initial(kind: &CorrectorKind) -> Self {
        match kind {
            CorrectorKind::ImageGuided(_) => CorrectorState::ImageGuided(Default::default()),
            CorrectorKind::MotionCompensation(_) => {
                CorrectorState::MotionCompensation(Default::default())
            }
        }
    }
}

/// The kinds of safety check.
#[derive(Clone, Debug, PartialEq)]
pub enum SafetyKind {
    /// Holds the device while a tracked tool's last measurement is too old.
    HoldWhenStale(HoldWhenStale),
    /// Gates a LINAC's beam on the tracking's health.
    BeamEnable(BeamEnable),
}

impl SafetyKind {
    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            SafetyKind::HoldWhenStale(_) => "hold_when_stale",
            SafetyKind::BeamEnable(_) => "beam_enable",
        }
    }
}

/// The state of one safety check, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum SafetyState {
    /// Of a staleness hold.
    HoldWhenStale(HoldState),
    /// Of a beam enable.
    BeamEnable(BeamState),
}

impl SafetyState {
    /// The state at tick 0.
    pub fn initial(kind: &SafetyKind) -> Self {
        match kind {
            SafetyKind::HoldWhenStale(_) => SafetyState::HoldWhenStale(Default::default()),
            SafetyKind::BeamEnable(_) => SafetyState::BeamEnable(Default::default()),
        }
    }
}

/// Runs the correctors of a task in order.
pub fn correct_all(
    task: TaskId,
    kinds: &[CorrectorKind],
    states: &mut [CorrectorState],
    inbox: &Inbox<'_>,
    now: TaskTime,
    correction: &mut PlanCorrection,
    events: &mut Vec<RunEvent>,
) {
    for (kind, st) in kinds.iter().zip(states.iter_mut()) {
        match (kind, st) {
            (CorrectorKind::ImageGuided(c), CorrectorState::ImageGuided(s)) => {
                c.correct(task, s, inbox, now, correction, events)
            }
            (CorrectorKind::MotionCompensation(c), CorrectorState::MotionCompensation(s)) => {
                c.correct(task, s, inbox, now, correction, events)
            }
            // States are built from their kinds: they always match.
            _ => {}
        }
    }
}

/// Runs every safety check of a task (each one, so each reports its own transitions): the
/// device holds if any says so, and a beam enable (last) decides on the beam knowing that.
#[allow(clippy::too_many_arguments, clippy::collapsible_match)]
pub fn check_all(
    task: TaskId,
    kinds: &[SafetyKind],
    states: &mut [SafetyState],
    inbox: &Inbox<'_>,
    now: TaskTime,
    correction: &PlanCorrection,
    cmd: &Command,
    events: &mut Vec<RunEvent>,
) -> Decision {
    let mut verdict = Verdict::Pass;
    let mut beam_on = None;
    for (kind, st) in kinds.iter().zip(states.iter_mut()) {
        match (kind, st) {
            // Not a match guard: the check reports its transitions, so it runs every time.
            (SafetyKind::HoldWhenStale(c), SafetyState::HoldWhenStale(s)) => {
                if c.check(task, s, inbox, now, cmd, events) == Verdict::Hold {
                    verdict = Verdict::Hold;
                }
            }
            (SafetyKind::BeamEnable(c), SafetyState::BeamEnable(s)) => {
                let held = verdict == Verdict::Hold;
                beam_on = Some(c.check(task, s, inbox, now, correction, cmd, held, events));
            }
            _ => {}
        }
    }
    Decision { verdict, beam_on }
}
