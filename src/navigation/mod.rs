//! Navigation stages (spec registration.md §1, §11): calibrations that run in the room on
//! what the sensors delivered, beside the control tasks and before them in each tick, and
//! command no device. Like a controller, a stage reads only its [`Inbox`]; the probes compare
//! what it found with the truth.
//!
//! Kinds: the pivot calibration of a tracked pointer ([`pivot`]).

pub mod pivot;

use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::CalibrationId;

/// The kinds of calibration stage.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationKind {
    /// A tracked pointer pivoted in a divot: its tip offset.
    Pivot(pivot::PivotStage),
}

impl CalibrationKind {
    /// The kind's name in a scene (`kind = "pivot"`).
    pub fn name(&self) -> &'static str {
        match self {
            CalibrationKind::Pivot(_) => "pivot",
        }
    }

    /// Every kind's name, as scene messages list them.
    pub const NAMES: [&'static str; 1] = ["pivot"];
}

/// A calibration stage of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationModel {
    /// Scene id (its metrics are `<id>.<metric>`).
    pub id: String,
    /// What it calibrates, from which sensors, when.
    pub kind: CalibrationKind,
}

/// What a stage remembers, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationState {
    /// A pivot calibration's poses and result.
    Pivot(pivot::PivotState),
}

impl CalibrationState {
    /// The state at tick 0.
    pub fn initial(model: &CalibrationModel) -> Self {
        match &model.kind {
            CalibrationKind::Pivot(_) => CalibrationState::Pivot(pivot::PivotState::default()),
        }
    }
}

/// One update of stage `id` at `now`, on the delivered readings.
pub fn update(
    id: CalibrationId,
    model: &CalibrationModel,
    st: &mut CalibrationState,
    inbox: &Inbox<'_>,
    now: TaskTime,
    events: &mut Vec<RunEvent>,
) {
    match (&model.kind, st) {
        (CalibrationKind::Pivot(p), CalibrationState::Pivot(s)) => {
            p.update(id, s, inbox, now, events)
        }
    }
}
