//! The stack of one control task (style.md §6 "Composing the B§10.6 modes"; control spec
//! §4.8): its correctors run first and keep a [`PlanCorrection`], exactly one executor turns
//! the corrected plan into a set-point, and its safety checks run last and can only take
//! motion away. The order is fixed; the scene lists the correctors and checks of each task.
//!
//! Corrector kinds: `image_guided` (mode 2, [`super::image_guided`]),
//! `motion_compensation` (mode 3, [`super::motion_compensation`]), `point_registration`
//! ([`super::point_registration`]), `follow_reference` ([`super::follow_reference`]) and
//! `drr_registration` (mode 2 on the CT's DRRs, [`super::drr_registration`]) and
//! `frame_registration` (mode 1, [`super::frame_registration`]). Safety kinds:
//! `hold_when_stale` ([`super::hold_when_stale`]), `fixation_watchdog`
//! ([`super::fixation_watchdog`]) and `beam_enable` ([`super::beam_enable`]), which gates a
//! LINAC's beam (or a tool) and must come last.

use super::beam_enable::{BeamEnable, BeamState};
use super::drr_registration::{DrrRegistration, DrrRegistrationState};
use super::fixation_watchdog::{FixationState, FixationWatchdog};
use super::follow_reference::{FollowReference, FollowState};
use super::frame_registration::{FrameRegistration, FrameRegistrationState};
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
    /// Mode 1: registers a plan on CT slices to the stereotaxic frame, once.
    FrameRegistration(Box<FrameRegistration>),
}

impl CorrectorKind {
    /// The scene's names of the kinds, in the enum's order: what `correctors` may list, and
    /// the key of each kind's parameter table in a `[[task]]`.
    pub const NAMES: [&'static str; 6] = [
        "image_guided",
        "motion_compensation",
        "point_registration",
        "follow_reference",
        "drr_registration",
        "frame_registration",
    ];

    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        Self::NAMES[match self {
            CorrectorKind::ImageGuided(_) => 0,
            CorrectorKind::MotionCompensation(_) => 1,
            CorrectorKind::PointRegistration(_) => 2,
            CorrectorKind::FollowReference(_) => 3,
            CorrectorKind::DrrRegistration(_) => 4,
            CorrectorKind::FrameRegistration(_) => 5,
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
    /// Of a frame registration.
    FrameRegistration(Box<FrameRegistrationState>),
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
            CorrectorKind::FrameRegistration(_) => {
                CorrectorState::FrameRegistration(Default::default())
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
    /// Holds the device for good once the stereotaxic frame has moved (mode 1).
    FixationWatchdog(FixationWatchdog),
}

impl SafetyKind {
    /// The scene's names of the kinds, in the enum's order: what `safety` may list, and the
    /// key of each kind's parameter table in a `[[task]]`.
    pub const NAMES: [&'static str; 3] = ["hold_when_stale", "beam_enable", "fixation_watchdog"];

    /// The scene's name of the kind.
    pub fn name(&self) -> &'static str {
        Self::NAMES[match self {
            SafetyKind::HoldWhenStale(_) => 0,
            SafetyKind::BeamEnable(_) => 1,
            SafetyKind::FixationWatchdog(_) => 2,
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
    /// Of a fixation watchdog.
    FixationWatchdog(FixationState),
}

impl SafetyState {
    /// The state at tick 0.
    pub fn initial(kind: &SafetyKind) -> Self {
        match kind {
            SafetyKind::HoldWhenStale(_) => SafetyState::HoldWhenStale(Default::default()),
            SafetyKind::BeamEnable(_) => SafetyState::BeamEnable(Default::default()),
            SafetyKind::FixationWatchdog(_) => SafetyState::FixationWatchdog(Default::default()),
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
            (CorrectorKind::FrameRegistration(c), CorrectorState::FrameRegistration(s)) => {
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
            (SafetyKind::FixationWatchdog(c), SafetyState::FixationWatchdog(s)) => {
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
