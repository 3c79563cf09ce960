//! The stack of one control task (style.md §6 "Composing the B§10.6 modes"; control spec
//! §4.8): its correctors run first and keep a [`PlanCorrection`], exactly one executor turns
//! the corrected plan into a set-point, and its safety checks run last and can only take
//! motion away. The order is fixed; the scene lists the correctors and checks of each task.
//!
//! Corrector kinds: `image_guided` (mode 2, [`super::image_guided`]). Safety kinds:
//! `hold_when_stale` ([`super::hold_when_stale`]). Motion compensation (mode 3) is the next
//! corrector.

use nalgebra::Isometry3;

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
}

impl Default for PlanCorrection {
    fn default() -> Self {
        Self {
            world_from_plan: Isometry3::identity(),
            revision: 0,
            halted: false,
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
}

impl CorrectorKind {
    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            CorrectorKind::ImageGuided(_) => "image_guided",
        }
    }
}

/// The state of one corrector, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum CorrectorState {
    /// Of an image-guided corrector.
    ImageGuided(ImageGuidedState),
}

impl CorrectorState {
    /// The state at tick 0.
    pub fn initial(kind: &CorrectorKind) -> Self {
        match kind {
            CorrectorKind::ImageGuided(_) => CorrectorState::ImageGuided(Default::default()),
        }
    }
}

/// The kinds of safety check.
#[derive(Clone, Debug, PartialEq)]
pub enum SafetyKind {
    /// Holds the device while a tracked tool's last measurement is too old.
    HoldWhenStale(HoldWhenStale),
}

impl SafetyKind {
    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            SafetyKind::HoldWhenStale(_) => "hold_when_stale",
        }
    }
}

/// The state of one safety check, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum SafetyState {
    /// Of a staleness hold.
    HoldWhenStale(HoldState),
}

impl SafetyState {
    /// The state at tick 0.
    pub fn initial(kind: &SafetyKind) -> Self {
        match kind {
            SafetyKind::HoldWhenStale(_) => SafetyState::HoldWhenStale(Default::default()),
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
        }
    }
}

/// Runs every safety check of a task (each one, so each reports its own transitions) and
/// holds if any says so.
pub fn check_all(
    task: TaskId,
    kinds: &[SafetyKind],
    states: &mut [SafetyState],
    inbox: &Inbox<'_>,
    now: TaskTime,
    cmd: &Command,
    events: &mut Vec<RunEvent>,
) -> Verdict {
    let mut verdict = Verdict::Pass;
    for (kind, st) in kinds.iter().zip(states.iter_mut()) {
        let v = match (kind, st) {
            (SafetyKind::HoldWhenStale(c), SafetyState::HoldWhenStale(s)) => {
                c.check(task, s, inbox, now, cmd, events)
            }
        };
        if v == Verdict::Hold {
            verdict = Verdict::Hold;
        }
    }
    verdict
}
