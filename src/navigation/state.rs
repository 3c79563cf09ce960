//! What the navigation stages remember and deliver: plain data, apart from the stages' code,
//! so that a task's inbox can carry it (a registering corrector reads the digitised points
//! the way it reads a sensor) without the contract depending on the stages.

use nalgebra::{Isometry3, Point3};

use crate::clock::Tick;
use crate::registration::pivot::{PivotCalibration, PivotError};

/// What a stage remembers, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum StageState {
    /// A pivot calibration's poses and result.
    Pivot(PivotState),
    /// A digitiser's points.
    Digitise(DigitiseState),
    /// A hand-eye calibration's pose pairs and results.
    HandEye(HandEyeState),
    /// A C-arm focal-length calibration's estimates and result.
    CarmFocal(CarmFocalState),
}

impl StageState {
    /// The digitised points, for a digitiser.
    pub fn digitised(&self) -> Option<&DigitiseState> {
        match self {
            StageState::Digitise(d) => Some(d),
            _ => None,
        }
    }

    /// The C-arm's calibrated focal length (mm), once solved.
    pub fn focal_mm(&self) -> Option<f64> {
        match self {
            StageState::CarmFocal(c) => c.outcome.as_ref()?.as_ref().ok().copied(),
            _ => None,
        }
    }

    /// The pivot calibration, once solved.
    pub fn pivot(&self) -> Option<&PivotCalibration> {
        match self {
            StageState::Pivot(p) => p.outcome.as_ref()?.as_ref().ok(),
            _ => None,
        }
    }
}

/// What a pivot calibration remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PivotState {
    /// The poses collected (m).
    pub poses: Vec<Isometry3<f64>>,
    /// The measurement tick of the last reading looked at.
    pub(super) last_measured_at: Option<Tick>,
    /// The measurement tick of the last pose used.
    pub(super) last_used_at: Option<Tick>,
    /// Readings in the window that lacked the pointer or the reference.
    pub missed: u64,
    /// The result, once solved.
    pub outcome: Option<Result<PivotCalibration, PivotError>>,
    /// When it was solved.
    pub solved_at: Option<Tick>,
}

/// A digitised point: the pointer's tip in the reference base's frame (or the tracker's,
/// without a reference), as the tracker delivered it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DigitisedPoint {
    /// The tip (m), `reference_from_tip`.
    pub at: Point3<f64>,
    /// The measurement tick (of the last reading averaged, for a landmark).
    pub measured_at: Tick,
    /// Readings averaged.
    pub samples: u32,
}

/// What a digitiser remembers and delivers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DigitiseState {
    /// Each landmark, once its pedal press was digitised (in the order of the protocol).
    pub landmarks: Vec<Option<DigitisedPoint>>,
    /// The surface points of the swipes, in order.
    pub surface: Vec<DigitisedPoint>,
    /// Readings inside a pedal's window or a swipe that lacked the pointer or the reference.
    pub missed: u64,
    /// Pedal presses whose window passed without one usable reading.
    pub failed_landmarks: u32,
    /// Changes each time a point is added: a corrector re-registers when it changes.
    pub revision: u32,
    /// The running sum of the pending landmark: (landmark, sum of tips, samples).
    pub(super) pending: Option<(usize, nalgebra::Vector3<f64>, u32)>,
    /// The measurement tick of the last reading looked at.
    pub(super) last_measured_at: Option<Tick>,
    /// The measurement tick of the last surface point taken.
    pub(super) last_swipe_at: Option<Tick>,
    /// The next pedal press to close.
    pub(super) next_pedal: usize,
    /// The measurement tick of the pending landmark's last reading.
    pub(super) pending_last: Tick,
    /// The swipes have ended (and were reported).
    pub swipes_done: bool,
}

impl DigitiseState {
    /// The landmarks digitised so far, with their index in the protocol.
    pub fn landmarks_done(&self) -> impl Iterator<Item = (usize, &DigitisedPoint)> {
        self.landmarks
            .iter()
            .enumerate()
            .filter_map(|(k, p)| p.as_ref().map(|p| (k, p)))
    }
}

/// What a hand-eye calibration remembers: the pose pairs and the two solutions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HandEyeState {
    /// `A_i`, by the arm's kinematics (m).
    pub base_from_flange: Vec<Isometry3<f64>>,
    /// `B_i`, as the tracker delivered them (m).
    pub tracker_from_plate: Vec<Isometry3<f64>>,
    /// The next rest pose to take.
    pub(super) next: usize,
    /// Rest poses whose reading lacked the plate (or the encoders).
    pub missed: u64,
    /// The spec's direct least-squares solution `(X, Y)`, once solved.
    pub robust: Option<(Isometry3<f64>, Isometry3<f64>)>,
    /// The book's solution, where it exists.
    pub book: Option<(Isometry3<f64>, Isometry3<f64>)>,
    /// Why it could not solve.
    pub failed: Option<String>,
    /// When it solved (or failed).
    pub solved_at: Option<Tick>,
}

/// What a C-arm focal-length calibration remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CarmFocalState {
    /// Recent readings of the phantom relative to the C-arm's marker: (tick, pose, m).
    pub(super) seen: std::collections::VecDeque<(Tick, Isometry3<f64>)>,
    /// The measurement ticks of the last tracker reading and the last shot looked at.
    pub(super) last_tracked_at: Option<Tick>,
    /// See `last_tracked_at`.
    pub(super) last_shot_at: Option<Tick>,
    /// Each usable shot's f̂ (mm) and RMS reprojection residual (px).
    pub focal_mm: Vec<f64>,
    /// See `focal_mm`.
    pub residual_px: Vec<f64>,
    /// Shots in the window that could not be used.
    pub missed: u64,
    /// The mean f̂ (mm), or why there is none.
    pub outcome: Option<Result<f64, String>>,
    /// When it solved (or failed).
    pub solved_at: Option<Tick>,
}
