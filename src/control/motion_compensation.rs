//! `correctors = ["motion_compensation"]`: control mode 3, predictive motion compensation
//! (book §10.6 L6368, §7.1 Example 7.1, ch. 8; control spec §4.5; motion spec §1.1). Every
//! control tick it
//!
//! 1. reads the surrogate: the mean of the chest markers the tracker delivered (camera
//!    frame), reduced to one coordinate `s` along the surrogate's principal direction of
//!    motion (spec §3.1's "coordinate of largest excursion", for a camera not aligned with
//!    the patient) and its velocity `v = (s(t) − s(t − 0.2 s)) / 0.2 s`;
//! 2. estimates the target through the correlation model `p̂ = f(s, v)`;
//! 3. predicts it over the total latency (the reading's age, the control period the drive
//!    interpolates over, the drive's latency and lag), one predictor per axis, with the
//!    fractional rest of the horizon interpolated ([`Horizon`]);
//! 4. moves the plan by the predicted target's displacement from the planned target, so the
//!    executor servos the beam axis through the predicted point.
//!
//! On each new x-ray acquisition the fiducials' centroid is paired with the surrogate at the
//! acquisition time (interpolated in the surrogate history, spec §3.1); with double
//! correlation (a marker-less imager, book §7.4) the phase and rigid shift the imager
//! matched in the planning 4D CT take the centroid's place: the imager matches in both
//! half-cycles, and the half is the one whose CT amplitude moves as the surrogate does at
//! the exposure (their orientation learnt from the first pairs' correlation). The pair is scored
//! against the current model (the model residual, reported as an event) and, unless updates
//! are off, the model is refitted over its sliding window. The beam decisions belong to the
//! `beam_enable` safety check, which reads the [`TrackingEstimate`] this corrector leaves.
//!
//! Inputs: the tracker's and the imager's readings only. Lengths inside are in mm (the
//! motion module's unit); the correction is in m.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::{SensorId, TaskId};
use crate::motion::double_correlation::{PhaseSvr, PhaseTargets, PhaseUpdater};
use crate::motion::predict::Predictor;
use crate::motion::predictors::{AnyPredictor, Horizon, Method, Params};
use crate::motion::updater::{ModelKind, Updater};
use crate::sensors::Reading;

use super::contract::{Corrector, PlanCorrection, TrackingEstimate};
use super::contract::{Inbox, TaskTime};

/// The surrogate history kept for pairing x-rays with the surrogate (s).
const HISTORY_S: f64 = 10.0;
/// The velocity feature's look-back (s), spec §3.1.
const VELOCITY_BACK_S: f64 = 0.2;

/// Parameters of a motion-compensation corrector.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionCompensation {
    /// The optical tracker that sees the chest markers.
    pub tracker: SensorId,
    /// The surrogate markers, as indices among the tracker's watched markers.
    pub markers: Vec<usize>,
    /// The x-ray imager that locates the fiducials.
    pub imager: SensorId,
    /// The planned target (world, m): where the plan's beam axes meet.
    pub plan_target: Point3<f64>,
    /// The target's offset from the fiducials' centroid in the plan (m): an x-ray's
    /// centroid plus this is the target it shows (translation-only tracking).
    pub target_from_fiducials: Vector3<f64>,
    /// The correlation model.
    pub model: Correlation,
    /// Whether the velocity feature is used (hysteresis).
    pub velocity: bool,
    /// Training pairs kept (the sliding window).
    pub buffer: usize,
    /// Pairs before the first model.
    pub min_pairs: usize,
    /// Whether the model is refitted at every x-ray after the first fit (false freezes it:
    /// the x-rays are still scored).
    pub update: bool,
    /// A residual above this (mm) marks the model outdated: with updates on, it is
    /// retrained from the new pairs (spec §3.1: 3 mm).
    pub alarm_mm: f64,
    /// The predictor, its parameters.
    pub method: Method,
    /// Its parameters.
    pub params: Params,
    /// The control period (s): the predictor's sample period.
    pub period_s: f64,
    /// The latency after the control tick (s): the drive interpolates over one control
    /// period, then its command latency and its lag. The reading's age is added per tick.
    pub device_lag_s: f64,
    /// The nominal age of a surrogate reading at a control tick (s), for the whole part of
    /// the horizon.
    pub nominal_age_s: f64,
    /// The physics step (s).
    pub tick_s: f64,
    /// Measure the device latency in the run (spec §1.3) instead of assuming it.
    pub calibration: Option<LatencyCalibration>,
    /// What the model reads of the surrogate.
    pub surrogate: Surrogate,
}

/// What the correlation model reads of the surrogate markers' mean.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Surrogate {
    /// Its coordinate along its principal direction of motion (spec §3.1): chest markers
    /// whose excursion is mostly one breathing direction.
    #[default]
    Principal,
    /// Its whole position: that coordinate first, then the two across it. For markers on
    /// the moving organ itself (a beating heart's surface, book §10.4), whose breathing
    /// and heartbeat move them in different directions that one coordinate cannot tell apart.
    Position,
}

/// How the target is estimated from the surrogate.
#[derive(Clone, Debug, PartialEq)]
pub enum Correlation {
    /// One model from the surrogate features to the fiducials' target (spec §3.2–3.6).
    Direct(ModelKind),
    /// Double correlation (spec §3.8): features → the 4D-CT phase the imager matches →
    /// the target marked in it (these, world mm, phases 0..K) plus the rigid shift.
    Double(PhaseTargets),
}

/// The fitted correlation of either kind.
#[derive(Clone, Debug, PartialEq)]
enum Correlator {
    Direct(Updater),
    Double(PhaseUpdater),
}

/// The phase a marker-less x-ray matched in one half-cycle of the 4D CT (mm, world).
#[derive(Clone, Copy, Debug, PartialEq)]
struct HalfMatch {
    /// The CT's amplitude rises in this half.
    rising: bool,
    /// The CT's amplitude at the phase (mm).
    amplitude_mm: f64,
    /// The phase (0..1).
    phase: f64,
    /// The rigid shift (mm).
    shift: Vector3<f64>,
}

/// What an x-ray showed, before a marker-less match's half-cycle is chosen.
#[derive(Clone, Debug, PartialEq)]
enum Seen {
    /// The target, or a phase already chosen.
    Shown(Shown),
    /// The phase matched in each half-cycle, best match first: one image cannot tell
    /// breathing in from out, the surrogate's slope at the exposure does.
    Halves(Vec<HalfMatch>),
}

/// The smallest |correlation| of the surrogate with the 4D CT's amplitude over the first
/// pairs that fixes how the two are oriented; below it the best match is taken.
const MIN_DIRECTION_CORRELATION: f64 = 0.5;

/// What an x-ray shows the correlation (mm, world).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Shown {
    /// The target, from the fiducials.
    Target(Vector3<f64>),
    /// The 4D-CT phase matched and the rigid shift.
    Phase { phase: f64, shift: Vector3<f64> },
}

impl Correlator {
    fn new(c: &Correlation, capacity: usize, min_pairs: usize) -> Self {
        match c {
            Correlation::Direct(kind) => Self::Direct(Updater::new(*kind, capacity, min_pairs)),
            Correlation::Double(targets) => Self::Double(PhaseUpdater::new(
                targets.clone(),
                PhaseSvr::default(),
                capacity,
                min_pairs,
            )),
        }
    }

    fn add(&mut self, x: Vec<f64>, shown: Shown) -> crate::motion::updater::Update {
        match (self, shown) {
            (Self::Direct(u), Shown::Target(p)) => u.add(x, p),
            (Self::Double(u), Shown::Phase { phase, shift }) => u.add(x, phase, shift),
            // The compiler pairs the kinds; a mismatch is a pair without a target.
            _ => crate::motion::updater::Update {
                residual: None,
                refit_error: Some(crate::motion::correlation::FitError::Singular),
            },
        }
    }

    fn predict(&self, x: &[f64]) -> Option<Vector3<f64>> {
        match self {
            Self::Direct(u) => u.predict(x),
            Self::Double(u) => u.predict(x),
        }
    }

    fn has_model(&self) -> bool {
        match self {
            Self::Direct(u) => u.has_model(),
            Self::Double(u) => u.has_model(),
        }
    }

    fn len(&self) -> usize {
        match self {
            Self::Direct(u) => u.len(),
            Self::Double(u) => u.len(),
        }
    }

    fn restart(&mut self) {
        match self {
            Self::Direct(u) => u.restart(),
            Self::Double(u) => u.restart(),
        }
    }

    fn feature_range(&self, a: usize) -> Option<(f64, f64)> {
        match self {
            Self::Direct(u) => u.feature_range(a),
            Self::Double(u) => u.feature_range(a),
        }
    }
}

impl Correlation {
    /// The target (mm) an x-ray shows.
    fn target_of(&self, shown: &Shown) -> Vector3<f64> {
        match (self, shown) {
            (_, Shown::Target(p)) => *p,
            (Correlation::Double(t), Shown::Phase { phase, shift }) => {
                t.interpolate(*phase) + shift
            }
            (Correlation::Direct(_), Shown::Phase { shift, .. }) => *shift,
        }
    }
}

/// The in-run latency calibration (motion spec §1.3, book Ex. 7.3): a tracked tool on the
/// beam device. Over a window of corrected motion, the delay of the tool's tracked
/// displacement behind the commanded one (both reduced to their principal direction) is
/// the device latency: it replaces the assumed one.
#[derive(Clone, Debug, PartialEq)]
pub struct LatencyCalibration {
    /// The tool, as an index among the tracker's tools.
    pub tool: usize,
    /// Seconds of corrected motion compared.
    pub window_s: f64,
}

/// The calibration's grid (s) and its largest shift (s).
const CALIBRATION_DT_S: f64 = 0.005;
const CALIBRATION_MAX_SHIFT_S: f64 = 0.4;

/// What a motion-compensation corrector remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotionState {
    /// Surrogate samples (measurement tick, marker mean in the camera frame, mm).
    history: VecDeque<(Tick, Vector3<f64>)>,
    /// Pairs waiting for the first fit: (surrogate at t, at t − 0.2 s, what the x-ray showed).
    pending: Vec<(Vector3<f64>, Vector3<f64>, Seen)>,
    /// Double correlation: whether the 4D CT's amplitude rises as the surrogate coordinate
    /// does (fixed at the first fit from the pairs' correlation; None when they do not
    /// correlate enough to say).
    ct_rises_with_surrogate: Option<bool>,
    /// The surrogate's reference point and principal direction, fixed at the first fit.
    axis: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The two directions across the principal one (for [`Surrogate::Position`]).
    across: [Vector3<f64>; 2],
    /// The model and its window.
    updater: Option<Correlator>,
    /// The x-ray acquisition last used.
    last_xray: Option<Tick>,
    /// When the model last took a pair (the acquisition's tick).
    model_at: Option<Tick>,
    /// The last model residual (mm).
    residual_mm: Option<f64>,
    /// The surrogate reading last used.
    last_surrogate: Option<Tick>,
    /// One predictor per axis, the offset it runs around, and its previous output.
    predictors: Option<Vec<(AnyPredictor, f64, Option<f64>)>>,
    /// The prediction of the last tick (mm).
    predicted_mm: Option<Vector3<f64>>,
    /// The estimate of the last tick (mm).
    estimated_mm: Option<Vector3<f64>>,
    /// Calibration: the commanded displacement per control tick (s, mm) and the tool's
    /// tracked position (measurement tick, camera frame, mm), until the window is full.
    commanded: Vec<(f64, Vector3<f64>)>,
    tool_track: Vec<(Tick, Vector3<f64>)>,
    /// The measured device latency (s), once calibrated.
    measured_lag_s: Option<f64>,
}

impl MotionCompensation {
    /// The device latency in use: the measured one once calibrated.
    fn device_lag(&self, st: &MotionState) -> f64 {
        st.measured_lag_s.unwrap_or(self.device_lag_s)
    }

    fn horizon(&self, st: &MotionState) -> Horizon {
        Horizon::new(self.nominal_age_s + self.device_lag(st), self.period_s)
    }

    /// Collects the calibration's samples and, once the commands span the window, measures
    /// the delay (spec §1.3) and switches the horizon to it.
    fn calibrate(
        &self,
        task: TaskId,
        st: &mut MotionState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        commanded: Option<Vector3<f64>>,
        events: &mut Vec<RunEvent>,
    ) {
        let Some(cal) = &self.calibration else {
            return;
        };
        if st.measured_lag_s.is_some() {
            return;
        }
        if let Some(stamped) = inbox.reading(self.tracker)
            && let Reading::Tracked(frame) = &stamped.value
            && let Some(Some(pose)) = frame.tools.get(cal.tool)
            && st
                .tool_track
                .last()
                .is_none_or(|(t, _)| *t != stamped.measured_at)
        {
            let p = pose.tracker_from_tool.translation.vector * 1e3;
            if p.iter().all(|v| v.is_finite()) {
                st.tool_track.push((stamped.measured_at, p));
            }
        }
        match commanded {
            Some(d) => st.commanded.push((now.t_s, d)),
            // A gap in the corrections breaks the curve: start the window again.
            None => {
                st.commanded.clear();
                st.tool_track.clear();
                return;
            }
        }
        let span = st.commanded.last().map_or(0.0, |l| l.0) - st.commanded[0].0;
        if span < cal.window_s {
            return;
        }
        let tick_s = self.tick_s;
        let track: Vec<(f64, Vector3<f64>)> = st
            .tool_track
            .iter()
            .map(|(t, p)| (*t as f64 * tick_s, *p))
            .collect();
        let result = measure_delay(&st.commanded, &track);
        st.commanded.clear();
        st.tool_track.clear();
        match result {
            Ok(delay_s) => {
                events.push(RunEvent::LatencyCalibrated {
                    task,
                    delay_ms: delay_s * 1e3,
                    assumed_ms: self.device_lag_s * 1e3,
                });
                st.measured_lag_s = Some(delay_s);
                // The horizon changed: the predictors start anew over it.
                st.predictors = None;
            }
            Err(why) => events.push(RunEvent::LatencyCalibrationFailed { task, why }),
        }
    }

    /// The surrogate (mm, camera frame) at `tick`, interpolated in the history.
    fn surrogate_at(st: &MotionState, tick: f64) -> Option<Vector3<f64>> {
        let h = &st.history;
        let i = h.partition_point(|(t, _)| (*t as f64) <= tick);
        if i == 0 || i > h.len() {
            return None;
        }
        if i == h.len() {
            let (t, s) = h[i - 1];
            return ((t as f64 - tick).abs() < 0.5).then_some(s);
        }
        let (t0, s0) = h[i - 1];
        let (t1, s1) = h[i];
        let f = (tick - t0 as f64) / (t1 as f64 - t0 as f64);
        Some(s0 + (s1 - s0) * f)
    }

    fn features(
        &self,
        axis: &(Vector3<f64>, Vector3<f64>),
        across: &[Vector3<f64>; 2],
        now: &Vector3<f64>,
        back: &Vector3<f64>,
    ) -> Vec<f64> {
        let s = axis.1.dot(&(now - axis.0));
        let mut x = vec![s];
        if self.surrogate == Surrogate::Position {
            x.extend(across.iter().map(|d| d.dot(&(now - axis.0))));
        }
        if self.velocity {
            let s_back = axis.1.dot(&(back - axis.0));
            x.push((s - s_back) / VELOCITY_BACK_S);
        }
        x
    }

    /// How many features [`Self::features`] gives.
    fn feature_count(&self) -> usize {
        1 + usize::from(self.velocity)
            + if self.surrogate == Surrogate::Position {
                2
            } else {
                0
            }
    }

    fn back_ticks(&self) -> f64 {
        VELOCITY_BACK_S / self.tick_s
    }

    /// Takes the x-ray acquisition, if a new one was delivered.
    fn take_xray(
        &self,
        task: TaskId,
        st: &mut MotionState,
        inbox: &Inbox<'_>,
        events: &mut Vec<RunEvent>,
    ) {
        let Some(stamped) = inbox.reading(self.imager) else {
            return;
        };
        if st.last_xray == Some(stamped.measured_at) {
            return;
        }
        st.last_xray = Some(stamped.measured_at);
        let Reading::Xray(shot) = &stamped.value else {
            return;
        };
        let seen = match (&self.model, shot.phases.is_empty()) {
            (Correlation::Double(_), false) => Seen::Halves(
                shot.phases
                    .iter()
                    .map(|m| HalfMatch {
                        rising: m.rising,
                        amplitude_mm: m.amplitude_m * 1e3,
                        phase: m.phase(),
                        shift: m.shift_m * 1e3,
                    })
                    .collect(),
            ),
            (Correlation::Double(_), true) => {
                events.push(RunEvent::CorrectionSkipped {
                    task,
                    sensor: self.imager,
                    why: crate::events::CorrectionSkip::NoPhaseMatch,
                });
                return;
            }
            (Correlation::Direct(_), _) => {
                // The centroid is only comparable between acquisitions that see every
                // fiducial.
                let located: Vec<Point3<f64>> = shot.fiducials.iter().flatten().copied().collect();
                if located.is_empty() || located.len() < shot.fiducials.len() {
                    events.push(RunEvent::CorrectionSkipped {
                        task,
                        sensor: self.imager,
                        why: crate::events::CorrectionSkip::TooFewFiducials {
                            located: located.len(),
                        },
                    });
                    return;
                }
                Seen::Shown(Shown::Target(
                    (located.iter().map(|p| p.coords).sum::<Vector3<f64>>() / located.len() as f64
                        + self.target_from_fiducials)
                        * 1e3,
                ))
            }
        };
        let at = stamped.measured_at as f64;
        let (Some(now), Some(back)) = (
            Self::surrogate_at(st, at),
            Self::surrogate_at(st, at - self.back_ticks()),
        ) else {
            events.push(RunEvent::CorrelationSkipped { task });
            return;
        };
        match (&st.axis, &mut st.updater) {
            (Some(axis), Some(updater)) => {
                let shown = pick_half(&seen, axis, &now, &back, st.ct_rises_with_surrogate);
                let centroid = self.model.target_of(&shown);
                let x = self.features(axis, &st.across, &now, &back);
                let before = updater.predict(&x);
                let update = if self.update || updater.predict(&x).is_none() {
                    updater.add(x, shown)
                } else {
                    crate::motion::updater::Update {
                        residual: updater.predict(&x).map(|p| (p - centroid).norm()),
                        refit_error: None,
                    }
                };
                st.residual_mm = update.residual;
                // The model was checked against this acquisition (refitted or not).
                st.model_at = Some(stamped.measured_at);
                events.push(RunEvent::CorrelationUpdated {
                    task,
                    pairs: updater.len(),
                    residual_m: update.residual.map(|r| r * 1e-3),
                    refitted: self.update && update.refit_error.is_none(),
                    target_m: (centroid * 1e-3).into(),
                    model_m: before.map(|p| (p * 1e-3).into()),
                });
                if self.update && update.residual.is_some_and(|r| r > self.alarm_mm) {
                    updater.restart();
                    st.residual_mm = None;
                    // The estimate will jump to the new model's: the predictors start anew
                    // rather than learn the jump.
                    st.predictors = None;
                    st.estimated_mm = None;
                    st.predicted_mm = None;
                    events.push(RunEvent::CorrelationRestarted {
                        task,
                        residual_m: update.residual.unwrap_or(f64::NAN) * 1e-3,
                    });
                }
            }
            _ => {
                // Until the first fit, the target the best match shows.
                let centroid = self.model.target_of(&match &seen {
                    Seen::Shown(s) => *s,
                    Seen::Halves(h) => Shown::Phase {
                        phase: h[0].phase,
                        shift: h[0].shift,
                    },
                });
                st.pending.push((now, back, seen));
                if st.pending.len() >= self.min_pairs {
                    self.first_fit(st);
                }
                events.push(RunEvent::CorrelationUpdated {
                    task,
                    pairs: st
                        .pending
                        .len()
                        .max(st.updater.as_ref().map_or(0, Correlator::len)),
                    residual_m: None,
                    refitted: st.updater.is_some(),
                    target_m: (centroid * 1e-3).into(),
                    model_m: None,
                });
                if st.updater.is_some() {
                    st.model_at = Some(stamped.measured_at);
                }
            }
        }
    }

    /// The surrogate's principal direction over the history, then the model from the
    /// pending pairs.
    fn first_fit(&self, st: &mut MotionState) {
        let n = st.history.len();
        if n < 3 {
            return;
        }
        let mean = st.history.iter().map(|(_, s)| s).sum::<Vector3<f64>>() / n as f64;
        let mut cov = Matrix3::zeros();
        for (_, s) in &st.history {
            let d = s - mean;
            cov += d * d.transpose();
        }
        // Bounded iterations: a non-finite surrogate sample ends the fit, never the run.
        let Some(eig) = SymmetricEigen::try_new(cov, f64::EPSILON, 1000) else {
            return;
        };
        let k = eig.eigenvalues.imax();
        let mut dir: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        // A fixed sign: the direction's largest component positive (deterministic).
        let big = dir.iamax();
        if dir[big] < 0.0 {
            dir = -dir;
        }
        if !dir.iter().all(|v| v.is_finite()) {
            return;
        }
        // The other two eigenvectors, signed the same way, span the plane across it.
        let mut across = [Vector3::zeros(); 2];
        for (slot, j) in across.iter_mut().zip((0..3).filter(|&j| j != k)) {
            let mut d: Vector3<f64> = eig.eigenvectors.column(j).into_owned();
            if d[d.iamax()] < 0.0 {
                d = -d;
            }
            *slot = d;
        }
        let axis = (mean, dir);
        let rises = ct_rises_with_surrogate(&axis, &st.pending);
        let mut updater = Correlator::new(&self.model, self.buffer, self.min_pairs);
        for (now, back, seen) in &st.pending {
            let x = self.features(&axis, &across, now, back);
            updater.add(x, pick_half(seen, &axis, now, back, rises));
        }
        st.pending.clear();
        if updater.predict(&vec![0.0; self.feature_count()]).is_none() {
            // The fit failed (degenerate pairs): keep collecting.
            return;
        }
        st.axis = Some(axis);
        st.across = across;
        st.ct_rises_with_surrogate = rises;
        st.updater = Some(updater);
    }
}

/// Whether the 4D CT's amplitude rises with the surrogate coordinate along `axis`: the sign
/// of their correlation over the marker-less pairs (the best match's amplitude; both halves
/// show nearly the same), when it is strong enough to say.
fn ct_rises_with_surrogate(
    axis: &(Vector3<f64>, Vector3<f64>),
    pairs: &[(Vector3<f64>, Vector3<f64>, Seen)],
) -> Option<bool> {
    let points: Vec<(f64, f64)> = pairs
        .iter()
        .filter_map(|(now, _, seen)| match seen {
            Seen::Halves(h) => Some((axis.1.dot(&(now - axis.0)), h[0].amplitude_mm)),
            Seen::Shown(_) => None,
        })
        .collect();
    let n = points.len() as f64;
    if n < 3.0 {
        return None;
    }
    let (ms, ma) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let (mut sa, mut ss, mut aa) = (0.0, 0.0, 0.0);
    for (s, a) in &points {
        sa += (s - ms) * (a - ma);
        ss += (s - ms) * (s - ms);
        aa += (a - ma) * (a - ma);
    }
    let r = sa / (ss * aa).sqrt();
    (r.abs() >= MIN_DIRECTION_CORRELATION).then_some(r > 0.0)
}

/// The half-cycle a marker-less match is taken in: the one whose amplitude moves as the
/// surrogate does at the exposure (its slope over the velocity look-back), once the two are
/// known to be oriented alike or opposite; otherwise, or at a standstill, the best match.
fn pick_half(
    seen: &Seen,
    axis: &(Vector3<f64>, Vector3<f64>),
    now: &Vector3<f64>,
    back: &Vector3<f64>,
    ct_rises_with_surrogate: Option<bool>,
) -> Shown {
    let halves = match seen {
        Seen::Shown(s) => return *s,
        Seen::Halves(h) => h,
    };
    let slope = axis.1.dot(&(now - back));
    let chosen = match ct_rises_with_surrogate {
        Some(alike) if slope != 0.0 => {
            let rising = (slope > 0.0) == alike;
            halves
                .iter()
                .find(|h| h.rising == rising)
                .unwrap_or(&halves[0])
        }
        _ => &halves[0],
    };
    Shown::Phase {
        phase: chosen.phase,
        shift: chosen.shift,
    }
}

/// The delay (s) of the tracked curve behind the commanded one: both reduced to their
/// principal direction (the commands are in the room, the track in the camera frame; the
/// sign is chosen so the two correlate positively), resampled on a common grid by linear
/// interpolation, and compared by the shift estimate of spec §1.3.
fn measure_delay(
    commanded: &[(f64, Vector3<f64>)],
    track: &[(f64, Vector3<f64>)],
) -> Result<f64, String> {
    let principal = |v: &[(f64, Vector3<f64>)]| -> Option<Vec<(f64, f64)>> {
        let n = v.len();
        if n < 3 {
            return None;
        }
        let mean = v.iter().map(|(_, p)| p).sum::<Vector3<f64>>() / n as f64;
        let mut cov = Matrix3::zeros();
        for (_, p) in v {
            let d = p - mean;
            cov += d * d.transpose();
        }
        let eig = SymmetricEigen::try_new(cov, f64::EPSILON, 1000)?;
        let dir: Vector3<f64> = eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned();
        dir.iter()
            .all(|x| x.is_finite())
            .then(|| v.iter().map(|(t, p)| (*t, dir.dot(&(p - mean)))).collect())
    };
    let (Some(a), Some(b)) = (principal(commanded), principal(track)) else {
        return Err("too few samples".into());
    };
    let from = a[0].0.max(b[0].0);
    let to = a[a.len() - 1].0.min(b[b.len() - 1].0);
    let n = ((to - from) / CALIBRATION_DT_S).floor() as usize;
    let sample = |v: &[(f64, f64)], t: f64| {
        let i = v.partition_point(|(s, _)| *s <= t).clamp(1, v.len() - 1);
        let ((t0, y0), (t1, y1)) = (v[i - 1], v[i]);
        if t1 > t0 {
            y0 + (y1 - y0) * (t - t0) / (t1 - t0)
        } else {
            y0
        }
    };
    let ga: Vec<f64> = (0..n)
        .map(|k| sample(&a, from + k as f64 * CALIBRATION_DT_S))
        .collect();
    let mut gb: Vec<f64> = (0..n)
        .map(|k| sample(&b, from + k as f64 * CALIBRATION_DT_S))
        .collect();
    let (ma, mb) = (
        ga.iter().sum::<f64>() / n.max(1) as f64,
        gb.iter().sum::<f64>() / n.max(1) as f64,
    );
    let cross: f64 = ga.iter().zip(&gb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    if cross < 0.0 {
        gb.iter_mut().for_each(|y| *y = -*y);
    }
    let spread = ga.iter().map(|x| (x - ma).powi(2)).sum::<f64>() / n.max(1) as f64;
    if !(spread.sqrt() > 0.5) {
        return Err(format!(
            "the commanded motion is too small ({:.2} mm RMS, 0.5 mm needed)",
            spread.sqrt()
        ));
    }
    let max_shift = (CALIBRATION_MAX_SHIFT_S / CALIBRATION_DT_S) as usize;
    crate::motion::latency::estimate_delay(&ga, &gb, CALIBRATION_DT_S, max_shift)
        .map_err(|e| e.to_string())
        .and_then(|d| {
            (d >= 0.0)
                .then_some(d)
                .ok_or_else(|| format!("the tool moved {:.1} ms before the command", -d * 1e3))
        })
}

/// How far beyond the training range (a fraction of it) the model is trusted.
const RANGE_MARGIN: f64 = 0.1;

/// The features clamped to the training range widened by [`RANGE_MARGIN`] on each side (a
/// polynomial fitted over the training range must not extrapolate beyond it: a deeper
/// breath than any trained), and whether they were inside.
fn clamped(updater: &Correlator, mut x: Vec<f64>) -> (Vec<f64>, bool) {
    let mut inside = true;
    for (a, v) in x.iter_mut().enumerate() {
        if let Some((lo, hi)) = updater.feature_range(a) {
            let margin = RANGE_MARGIN * (hi - lo);
            let c = v.clamp(lo - margin, hi + margin);
            inside &= c == *v;
            *v = c;
        }
    }
    (x, inside)
}

impl Corrector for MotionCompensation {
    type State = MotionState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut MotionState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        correction.live = true;
        // 1. The surrogate, when a complete new reading arrived.
        let mut surrogate_at = None;
        if let Some(stamped) = inbox.reading(self.tracker)
            && let Reading::Tracked(frame) = &stamped.value
            && let Some(mean) = frame.mean_of(&self.markers)
        {
            let mean = mean.coords * 1e3;
            if st.last_surrogate != Some(stamped.measured_at) && mean.iter().all(|v| v.is_finite())
            {
                st.last_surrogate = Some(stamped.measured_at);
                st.history.push_back((stamped.measured_at, mean));
                let keep = (HISTORY_S / self.tick_s) as Tick;
                while st
                    .history
                    .front()
                    .is_some_and(|(t, _)| stamped.measured_at.saturating_sub(*t) > keep)
                {
                    st.history.pop_front();
                }
            }
            surrogate_at = st.last_surrogate;
        }
        // 2. A new x-ray pair.
        self.take_xray(task, st, inbox, events);
        // 3. Estimate and predict.
        let mut estimate = TrackingEstimate {
            predicting: false,
            in_range: false,
            model_ready: st.updater.as_ref().is_some_and(Correlator::has_model),
            residual_m: st.residual_mm.map(|r| r * 1e-3),
            model_at: st.model_at,
            surrogate_at,
            estimated_m: None,
            predicted_m: None,
            horizon_s: f64::NAN,
        };
        // A surrogate gap longer than a few control periods (a hidden marker): the
        // predictors would learn a flat line; they start anew when it is back.
        if st.last_surrogate.is_some_and(|at| {
            (now.tick.saturating_sub(at) as f64) * self.tick_s > 3.0 * self.period_s
        }) {
            st.predictors = None;
            st.estimated_mm = None;
            st.predicted_mm = None;
        }
        if let (Some(at), Some(axis), Some(updater)) = (st.last_surrogate, &st.axis, &st.updater)
            && (now.tick.saturating_sub(at) as f64) * self.tick_s <= 3.0 * self.period_s
        {
            let s_now = st.history.back().map(|(_, s)| *s);
            let s_back = Self::surrogate_at(st, at as f64 - self.back_ticks());
            let (x, inside) = match (s_now, s_back) {
                (Some(a), Some(b)) => {
                    let (x, inside) = clamped(updater, self.features(axis, &st.across, &a, &b));
                    (Some(x), inside)
                }
                _ => (None, false),
            };
            estimate.in_range = inside;
            if let Some(x) = x
                && let Some(p) = updater.predict(&x)
                && p.iter().all(|v| v.is_finite())
            {
                let age_s = now.tick.saturating_sub(at) as f64 * self.tick_s;
                let lag_s = self.device_lag(st);
                let h = self.horizon(st);
                let rest = (age_s + lag_s) / self.period_s - h.samples as f64;
                let blend = Horizon { rest, ..h };
                let predictors = st.predictors.get_or_insert_with(|| {
                    (0..3)
                        .map(|a| {
                            let c0 = if self.method.needs_centring() {
                                p[a]
                            } else {
                                0.0
                            };
                            (
                                AnyPredictor::new(self.method, &self.params, h.samples),
                                c0,
                                None,
                            )
                        })
                        .collect()
                });
                let mut predicted = p;
                let mut all = true;
                for (a, (pred, c0, previous)) in predictors.iter_mut().enumerate() {
                    let out = pred.observe(now.t_s, p[a] - *c0);
                    predicted[a] = match out {
                        Some(v) if v.is_finite() => {
                            let y = if pred.predicts() {
                                blend.blend(v, *previous)
                            } else {
                                v
                            } + *c0;
                            *previous = Some(v);
                            y
                        }
                        // Warming up (or diverged): no prediction, spec §4.1.
                        _ => {
                            all = false;
                            p[a]
                        }
                    };
                }
                estimate.predicting = all;
                st.estimated_mm = Some(p);
                st.predicted_mm = Some(predicted);
                estimate.horizon_s = age_s + lag_s;
            }
        }
        estimate.estimated_m = st.estimated_mm.map(|p| Point3::from(p * 1e-3));
        estimate.predicted_m = st.predicted_mm.map(|p| Point3::from(p * 1e-3));
        let commanded = estimate.predicted_m.map(|q| q - self.plan_target);
        if let Some(d) = commanded {
            correction.world_from_plan = Isometry3::translation(d.x, d.y, d.z);
        }
        self.calibrate(task, st, inbox, now, commanded.map(|d| d * 1e3), events);
        correction.tracking = Some(estimate);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn halves(amplitude_mm: f64) -> Seen {
        Seen::Halves(vec![
            HalfMatch {
                rising: false,
                amplitude_mm,
                phase: 0.7,
                shift: Vector3::zeros(),
            },
            HalfMatch {
                rising: true,
                amplitude_mm,
                phase: 0.3,
                shift: Vector3::zeros(),
            },
        ])
    }

    #[test]
    fn the_half_cycle_follows_the_surrogates_slope_once_the_orientation_is_known() {
        let axis = (Vector3::zeros(), Vector3::x());
        // The CT amplitude falls as the surrogate coordinate rises (a camera looking the
        // other way): the first pairs' correlation says so.
        let pairs: Vec<(Vector3<f64>, Vector3<f64>, Seen)> = (0..8)
            .map(|k| {
                let s = (k as f64 * 0.9).sin() * 5.0;
                (
                    Vector3::new(s, 0.0, 0.0),
                    Vector3::zeros(),
                    halves(-2.0 * s),
                )
            })
            .collect();
        let rises = ct_rises_with_surrogate(&axis, &pairs);
        assert_eq!(rises, Some(false));
        let phase = |seen: &Seen, now: f64, back: f64, r: Option<bool>| match pick_half(
            seen,
            &axis,
            &Vector3::new(now, 0.0, 0.0),
            &Vector3::new(back, 0.0, 0.0),
            r,
        ) {
            Shown::Phase { phase, .. } => phase,
            Shown::Target(_) => f64::NAN,
        };
        let seen = halves(1.0);
        // The surrogate rises, so the amplitude falls: the falling half (0.7)…
        assert_eq!(phase(&seen, 2.0, 1.0, rises), 0.7);
        // …and as it falls, the rising half (0.3), even though it is not the best match.
        assert_eq!(phase(&seen, 1.0, 2.0, rises), 0.3);
        // Unknown orientation or a standstill: the best match.
        assert_eq!(phase(&seen, 1.0, 2.0, None), 0.7);
        assert_eq!(phase(&seen, 1.0, 1.0, rises), 0.7);
        // Pairs that do not correlate leave the orientation open.
        let flat: Vec<(Vector3<f64>, Vector3<f64>, Seen)> = (0..8)
            .map(|k| {
                (
                    Vector3::new(k as f64, 0.0, 0.0),
                    Vector3::zeros(),
                    halves(((k * 7) % 3) as f64 - 1.0),
                )
            })
            .collect();
        assert_eq!(ct_rises_with_surrogate(&axis, &flat), None);
    }
}
