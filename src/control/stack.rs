//! The stack of one control task (style.md §6 "Composing the B§10.6 modes"; control spec
//! §4.8): its correctors run first and keep a [`PlanCorrection`], exactly one executor turns
//! the corrected plan into a set-point, and its safety checks run last and can only take
//! motion away. The order is fixed; the scene lists the correctors and checks of each task.
//!
//! Corrector kinds: `image_guided` (mode 2, [`super::image_guided`]),
//! `motion_compensation` (mode 3, [`super::motion_compensation`]), `point_registration`
//! ([`super::point_registration`]), `follow_reference` ([`super::follow_reference`]) and
//! `drr_registration` (mode 2 on the CT's DRRs, [`super::drr_registration`]). Safety kinds:
//! `hold_when_stale` ([`super::hold_when_stale`]) and `beam_enable`
//! ([`super::beam_enable`]), which gates a LINAC's beam and must come last.

use super::beam_enable::{BeamEnable, BeamState};
use super::drr_registration::{DrrRegistration, DrrRegistrationState};
use super::follow_reference::{FollowReference, FollowState};
use super::motion_compensation::{MotionCompensation, MotionState};
use super::point_registration::{PointRegistration, PointRegistrationState};

use crate::events::RunEvent;
use crate::ids::TaskId;

use super::contract::{Command, Inbox, TaskTime};
use super::hold_when_stale::{HoldState, HoldWhenStale};
use super::image_guided::{ImageGuided, ImageGuidedState};

pub use super::contract::{Corrector, Decision, PlanCorrection, Safety, TrackingEstimate, Verdict};

/// The kinds of corrector.
#[derive(Clone, Debug, PartialEq)]
pub enum CorrectorKind {
    /// Mode 2: re-registers the plan from intermittent x-ray images of the fiducials.
    ImageGuided(ImageGuided),
    /// Mode 3: follows the breathing target through correlation and prediction.
    MotionCompensation(Box<MotionCompensation>),
    /// Registers the plan on landmarks and surface points a tracked pointer digitised.
    PointRegistration(Box<PointRegistration>),
    /// Carries a registered plan with its tracked reference base.
    FollowReference(FollowReference),
    /// Mode 2 without fiducials: registers stereo x-rays to the CT's DRRs.
    DrrRegistration(Box<DrrRegistration>),
}

impl CorrectorKind {
    /// The scene's names of the kinds, in the enum's order: what `correctors` may list, and
    /// the key of each kind's parameter table in a `[[task]]`.
    pub const NAMES: [&'static str; 5] = [
        "image_guided",
        "motion_compensation",
        "point_registration",
        "follow_reference",
        "drr_registration",
    ];

    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        Self::NAMES[match self {
            CorrectorKind::ImageGuided(_) => 0,
            CorrectorKind::MotionCompensation(_) => 1,
            CorrectorKind::PointRegistration(_) => 2,
            CorrectorKind::FollowReference(_) => 3,
            CorrectorKind::DrrRegistration(_) => 4,
        }]
    }
}

/// The state of one corrector, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum CorrectorState {
    /// Of an image-guided corrector.
    ImageGuided(ImageGuidedState),
    /// Of a motion-compensation corrector.
    MotionCompensation(Box<MotionState>),
    /// Of a point registration.
    PointRegistration(Box<PointRegistrationState>),
    /// Of a reference follower.
    FollowReference(FollowState),
    /// Of a DRR registration.
    DrrRegistration(Box<DrrRegistrationState>),
}

impl CorrectorState {
    /// The state at tick 0.
    pub fn initial(kind: &CorrectorKind) -> Self {
        match kind {
            CorrectorKind::ImageGuided(_) => CorrectorState::ImageGuided(Default::default()),
            CorrectorKind::MotionCompensation(_) => {
                CorrectorState::MotionCompensation(Default::default())
            }
            CorrectorKind::PointRegistration(_) => {
                CorrectorState::PointRegistration(Default::default())
            }
            CorrectorKind::FollowReference(_) => {
                CorrectorState::FollowReference(Default::default())
            }
            CorrectorKind::DrrRegistration(_) => {
                CorrectorState::DrrRegistration(Default::default())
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
    /// The scene's names of the kinds, in the enum's order: what `safety` may list, and the
    /// key of each kind's parameter table in a `[[task]]`.
    pub const NAMES: [&'static str; 2] = ["hold_when_stale", "beam_enable"];

    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        Self::NAMES[match self {
            SafetyKind::HoldWhenStale(_) => 0,
            SafetyKind::BeamEnable(_) => 1,
        }]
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
            (CorrectorKind::PointRegistration(c), CorrectorState::PointRegistration(s)) => {
                c.correct(task, s, inbox, now, correction, events)
            }
            (CorrectorKind::FollowReference(c), CorrectorState::FollowReference(s)) => {
                c.correct(task, s, inbox, now, correction, events)
            }
            (CorrectorKind::DrrRegistration(c), CorrectorState::DrrRegistration(s)) => {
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
