//! Navigation stages (spec registration.md §1, §11): calibrations that run in the room on
//! what the sensors delivered, beside the control tasks and before them in each tick, and
//! command no device. Like a controller, a stage reads only its [`Inbox`]; the probes compare
//! what it found with the truth.
//!
//! Kinds: the pivot calibration of a tracked pointer ([`pivot`]), the digitiser of
//! landmarks and surface points ([`digitise`]), the hand-eye calibration ([`handeye`]) and
//! the C-arm's focal-length calibration on a sphere phantom ([`carm_focal`]). What they remember is plain data
//! ([`state`]), which a task's inbox carries to a registering corrector.

pub mod carm_focal;
pub mod digitise;
pub mod handeye;
pub mod pivot;
pub mod state;

pub use state::StageState;

use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::StageId;

/// The kinds of calibration stage.
#[derive(Clone, Debug, PartialEq)]
pub enum StageKind {
    /// A tracked pointer pivoted in a divot: its tip offset.
    Pivot(pivot::PivotStage),
    /// A tracked pointer digitising landmarks and surface points.
    Digitise(digitise::DigitiseStage),
    /// The arm calibrating the tracker to itself (`A X = Y B`).
    HandEye(handeye::HandEyeStage),
    /// The C-arm's focal length from a tracked sphere phantom (Ex. 5.9).
    CarmFocal(carm_focal::CarmFocalStage),
}

impl StageKind {
    /// The kind's name in a scene (`kind = "pivot"`).
    pub fn name(&self) -> &'static str {
        match self {
            StageKind::Pivot(_) => "pivot",
            StageKind::Digitise(_) => "digitise",
            StageKind::HandEye(_) => "handeye",
            StageKind::CarmFocal(_) => "carm_focal",
        }
    }

    /// Every kind's name, as scene messages list them.
    pub const NAMES: [&'static str; 4] = ["pivot", "digitise", "handeye", "carm_focal"];
}

/// A calibration stage of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct StageModel {
    /// Scene id (its metrics are `<id>.<metric>`).
    pub id: String,
    /// What it calibrates, from which sensors, when.
    pub kind: StageKind,
}

/// The state of a stage at tick 0.
pub fn initial(model: &StageModel) -> StageState {
    match &model.kind {
        StageKind::Pivot(_) => StageState::Pivot(Default::default()),
        StageKind::Digitise(_) => StageState::Digitise(Default::default()),
        StageKind::HandEye(_) => StageState::HandEye(Default::default()),
        StageKind::CarmFocal(_) => StageState::CarmFocal(Default::default()),
    }
}

/// One update of stage `id` at `now`, on the delivered readings.
pub fn update(
    id: StageId,
    model: &StageModel,
    st: &mut StageState,
    inbox: &Inbox<'_>,
    robots: &[crate::room::robot::RobotModel],
    now: TaskTime,
    events: &mut Vec<RunEvent>,
) {
    match (&model.kind, st) {
        (StageKind::Pivot(p), StageState::Pivot(s)) => p.update(id, s, inbox, now, events),
        (StageKind::Digitise(d), StageState::Digitise(s)) => d.update(id, s, inbox, now, events),
        (StageKind::HandEye(h), StageState::HandEye(s)) => {
            h.update(id, s, inbox, robots, now, events)
        }
        (StageKind::CarmFocal(f), StageState::CarmFocal(s)) => f.update(id, s, inbox, now, events),
        // States are built from their kinds: they always match.
        _ => {}
    }
}
