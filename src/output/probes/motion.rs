//! A motion-compensated beam (control mode 3; control spec §4.5 "correct behaviour"; motion
//! spec §4.9): the tracking error, the distance from the true target to the beam axis (the
//! tool's z axis) while the beam is on (RMS, max, 95th percentile); the beam-on fraction and
//! the beam-on ticks while the surrogate was stale (no complete delivered reading within the
//! beam enable's age limit; must be 0); the model residual at the x-rays; the prediction's
//! relative RMS on the controller's own estimate signal (spec eq. 8.61: against following
//! with the latency); the x-ray exposures; and a dose proxy, the beam-on time within 1, 2 and
//! 3 mm of the true target.
//!
//! The true target is the fiducials' true centroid carried to the planned target by the
//! plan's offset (for the chest phantom: the tumour centre); with a marker-less imager, the
//! target structure carried likewise.

use std::collections::VecDeque;

use nalgebra::{Point3, Vector3};

use crate::clock::Tick;
use crate::control::stack::{CorrectorKind, SafetyKind};
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, SensorId, TaskId};
use crate::model::Model;
use crate::sensors::{Reading, SensorKind};

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Prediction samples after the first estimate that are not scored (the predictors' warm-up).
const WARM_UP_S: f64 = 10.0;

/// Measures one motion-compensated task.
#[derive(Clone, Debug)]
pub struct MotionProbe {
    task: TaskId,
    robot: RobotId,
    tracker: SensorId,
    imager: SensorId,
    markers: Vec<usize>,
    max_age_ticks: Tick,
    fiducials: Vec<usize>,
    target_offset: Vector3<f64>,
    si_axis: Vector3<f64>,
    ap_axis: Vector3<f64>,
    /// The planned target (for the SI plot's zero).
    plan_target: Point3<f64>,
    /// Newest delivered tracker reading with every surrogate marker.
    last_complete: Option<Tick>,
    errors_on_mm: Vec<f64>,
    error_now_mm: f64,
    truth_now: Option<Point3<f64>>,
    beam_on_ticks: u64,
    stale_on_ticks: u64,
    ticks: u64,
    within_ticks: [u64; 3],
    beam_offs: u64,
    residuals_mm: Vec<f64>,
    residual_now_mm: f64,
    exposures: u64,
    /// (time, estimate) of the last prediction sample.
    last_sample: Option<(f64, Point3<f64>)>,
    /// Predictions waiting for their time: (due time, predicted, estimate when made).
    pending: VecDeque<(f64, Point3<f64>, Point3<f64>)>,
    first_estimate_s: Option<f64>,
    pred_sq: f64,
    none_sq: f64,
    pred_n: u64,
    surrogate_ap_mm: f64,
    surrogate_ref: Option<Point3<f64>>,
    /// The device latency the controller measured (ms), if it calibrated.
    latency_measured_ms: f64,
    /// The last x-ray pair: its time, the target it shows and the model's estimate for it
    /// (SI, mm), drawn as points for a moment after it (the fit at each x-ray).
    last_pair: Option<(f64, f64, f64)>,
}

/// How long (s) an x-ray pair's points stay in the series: at least one record period.
const PAIR_SHOWN_S: f64 = 0.1;

impl MotionProbe {
    /// For task `task`; None unless it has a motion-compensation corrector and a beam enable.
    pub fn new(model: &Model, task: TaskId) -> Option<Self> {
        let t = &model.tasks[task.index()];
        let m = t.correctors.iter().find_map(|c| match c {
            CorrectorKind::MotionCompensation(m) => Some(m),
            _ => None,
        })?;
        let b = t.safety.iter().find_map(|s| match s {
            SafetyKind::BeamEnable(b) => b.tracking.as_ref(),
            _ => None,
        })?;
        let mut fiducials = match &model.sensors[m.imager.index()].kind {
            SensorKind::Xray(x) => x.fiducials.clone(),
            _ => Vec::new(),
        };
        let mut target_offset = m.target_from_fiducials;
        // A marker-less imager locates no fiducial: the truth is the target structure,
        // carried to the planned target by its offset at rest.
        if fiducials.is_empty()
            && let Some(p) = &model.patient
            && let Some(i) = p.of_role(crate::sources::patient::Role::Target).next()
        {
            let rest = (p.world_from_patient * p.structures[i].patient_from_rest)
                .translation
                .vector;
            fiducials = vec![i];
            target_offset = m.plan_target.coords - rest;
        }
        let (si_axis, ap_axis) = model
            .patient
            .as_ref()
            .map_or((Vector3::y(), Vector3::z()), |p| {
                (
                    p.world_from_patient.rotation * Vector3::y(),
                    p.world_from_patient.rotation * Vector3::z(),
                )
            });
        Some(Self {
            task,
            robot: t.device,
            tracker: m.tracker,
            imager: m.imager,
            markers: m.markers.clone(),
            max_age_ticks: b.max_age_ticks,
            fiducials,
            target_offset,
            si_axis,
            ap_axis,
            plan_target: m.plan_target,
            last_complete: None,
            errors_on_mm: Vec::new(),
            error_now_mm: f64::NAN,
            truth_now: None,
            beam_on_ticks: 0,
            stale_on_ticks: 0,
            ticks: 0,
            within_ticks: [0; 3],
            beam_offs: 0,
            residuals_mm: Vec::new(),
            residual_now_mm: f64::NAN,
            exposures: 0,
            last_sample: None,
            pending: VecDeque::new(),
            first_estimate_s: None,
            pred_sq: 0.0,
            none_sq: 0.0,
            pred_n: 0,
            surrogate_ap_mm: f64::NAN,
            surrogate_ref: None,
            latency_measured_ms: f64::NAN,
            last_pair: None,
        })
    }

    fn prefix(&self, model: &Model) -> String {
        model.tasks[self.task.index()].id.clone()
    }

    /// The true target at the view's time.
    fn truth(&self, view: &Observation<'_>) -> Option<Point3<f64>> {
        let p = view.model().patient.as_ref()?;
        if self.fiducials.is_empty() {
            return None;
        }
        let t = view.t_s();
        let sum: Vector3<f64> = self
            .fiducials
            .iter()
            .map(|&i| p.world_point(i, t).coords)
            .sum();
        Some(Point3::from(
            sum / self.fiducials.len() as f64 + self.target_offset,
        ))
    }

    /// Scores the predictions due by `t` against the estimate signal, interpolated between
    /// its last two samples.
    fn score(&mut self, t: f64, est: Point3<f64>) {
        let Some((t0, e0)) = self.last_sample else {
            return;
        };
        while let Some(&(due, pred, made)) = self.pending.front() {
            if due > t {
                break;
            }
            self.pending.pop_front();
            if due < t0 {
                continue;
            }
            let f = if t > t0 { (due - t0) / (t - t0) } else { 1.0 };
            let at_due = e0 + (est - e0) * f;
            self.pred_sq += (at_due - pred).norm_squared();
            self.none_sq += (at_due - made).norm_squared();
            self.pred_n += 1;
        }
    }
}

const NAMES: [&str; 16] = [
    "tracking_error_rms_mm",
    "tracking_error_max_mm",
    "tracking_error_p95_mm",
    "beam_on_fraction",
    "beam_on_s",
    "beam_on_stale_ticks",
    "beam_interruptions",
    "correlation_residual_rms_mm",
    "correlation_residual_max_mm",
    "correlation_pairs_scored",
    "prediction_relative_rms",
    "xray_exposures",
    "dose_within_1mm_s",
    "dose_within_2mm_s",
    "dose_within_3mm_s",
    "device_latency_measured_ms",
];

impl Probe for MotionProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = self.prefix(model);
        out.extend(NAMES.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        for e in view.events() {
            match e {
                RunEvent::CorrelationUpdated {
                    task,
                    residual_m,
                    target_m,
                    model_m,
                    ..
                } if *task == self.task => {
                    if let Some(r) = residual_m {
                        self.residuals_mm.push(r * 1e3);
                        self.residual_now_mm = r * 1e3;
                    }
                    let si = |p: &[f64; 3]| {
                        (Point3::from(*p) - self.plan_target).dot(&self.si_axis) * 1e3
                    };
                    self.last_pair = Some((
                        view.t_s(),
                        si(target_m),
                        model_m.as_ref().map_or(f64::NAN, si),
                    ));
                }
                RunEvent::BeamOff { task, .. } if *task == self.task && self.beam_on_ticks > 0 => {
                    self.beam_offs += 1
                }
                RunEvent::XrayTaken { sensor, .. } if *sensor == self.imager => self.exposures += 1,
                RunEvent::LatencyCalibrated { task, delay_ms, .. } if *task == self.task => {
                    self.latency_measured_ms = *delay_ms
                }
                _ => {}
            }
        }
        // The surrogate as delivered: complete readings only.
        if let Some(r) = view.delivered(self.tracker)
            && let Reading::Tracked(f) = &r.value
            && let Some(mean) = f.mean_of(&self.markers)
        {
            self.last_complete = Some(
                self.last_complete
                    .map_or(r.measured_at, |t| t.max(r.measured_at)),
            );
            if let SensorKind::Optical(o) = &view.model().sensors[self.tracker.index()].kind {
                let w = o.world_from_camera * mean;
                let r0 = *self.surrogate_ref.get_or_insert(w);
                self.surrogate_ap_mm = (w - r0).dot(&self.ap_axis) * 1e3;
            }
        }
        let now = view.tick();
        self.ticks += 1;
        let truth = self.truth(view);
        self.truth_now = truth;
        let tool = view.world_from_tool(self.robot);
        if let Some(p) = truth {
            let origin = Point3::from(tool.translation.vector);
            let axis = tool.rotation * Vector3::z();
            let d = p - origin;
            self.error_now_mm = (d - axis * d.dot(&axis)).norm() * 1e3;
        }
        if view.beam_on(self.task) == Some(true) {
            self.beam_on_ticks += 1;
            let stale = self
                .last_complete
                .is_none_or(|t| now.saturating_sub(t) > self.max_age_ticks);
            if stale {
                self.stale_on_ticks += 1;
            }
            if self.error_now_mm.is_finite() {
                self.errors_on_mm.push(self.error_now_mm);
                for (k, limit) in [1.0, 2.0, 3.0].iter().enumerate() {
                    if self.error_now_mm <= *limit {
                        self.within_ticks[k] += 1;
                    }
                }
            }
        }
        // The prediction, scored on the controller's estimate at each new sample; a new
        // model starts the predictors and this score's warm-up anew.
        if view
            .correction(self.task)
            .tracking
            .as_ref()
            .is_some_and(|e| e.estimated_m.is_none())
        {
            self.pending.clear();
            self.last_sample = None;
            self.first_estimate_s = None;
        }
        if let Some(est) = &view.correction(self.task).tracking
            && let (Some(e), Some(p), Some(at)) =
                (est.estimated_m, est.predicted_m, est.surrogate_at)
            && est.horizon_s.is_finite()
        {
            let t = at as f64 * view.dt_s();
            if self.last_sample.is_none_or(|(t0, _)| t > t0) {
                let first = *self.first_estimate_s.get_or_insert(t);
                self.score(t, e);
                self.last_sample = Some((t, e));
                if t >= first + WARM_UP_S {
                    self.pending.push_back((t + est.horizon_s, p, e));
                }
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = self.prefix(view.model());
        let dt = view.dt_s();
        let on = &self.errors_on_mm;
        let (rms_on, max_on, p95) = if on.is_empty() {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            let mut sorted = on.clone();
            sorted.sort_by(f64::total_cmp);
            let k = ((0.95 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
            (
                rms(on.iter().map(|e| e * e).sum(), on.len() as u64),
                sorted[sorted.len() - 1],
                sorted[k],
            )
        };
        let residual_rms = if self.residuals_mm.is_empty() {
            f64::NAN
        } else {
            rms(
                self.residuals_mm.iter().map(|r| r * r).sum(),
                self.residuals_mm.len() as u64,
            )
        };
        let values = [
            rms_on,
            max_on,
            p95,
            if self.ticks > 0 {
                self.beam_on_ticks as f64 / self.ticks as f64
            } else {
                0.0
            },
            self.beam_on_ticks as f64 * dt,
            self.stale_on_ticks as f64,
            self.beam_offs as f64,
            residual_rms,
            self.residuals_mm.iter().copied().fold(f64::NAN, f64::max),
            self.residuals_mm.len() as f64,
            if self.pred_n > 0 && self.none_sq > 0.0 {
                (self.pred_sq / self.none_sq).sqrt()
            } else {
                f64::NAN
            },
            self.exposures as f64,
            self.within_ticks[0] as f64 * dt,
            self.within_ticks[1] as f64 * dt,
            self.within_ticks[2] as f64 * dt,
            self.latency_measured_ms,
        ];
        for (name, v) in NAMES.iter().zip(values) {
            out.insert(format!("{id}.{name}"), v);
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = self.prefix(model);
        out.push(SeriesSpec {
            entity: format!("metrics/motion_target/{id}/target_si_mm"),
            names: ["true", "estimated", "predicted"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            points: false,
        });
        out.push(SeriesSpec {
            entity: format!("metrics/motion_target/{id}/xray_si_mm"),
            names: ["x-ray target", "model at the x-ray"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            points: true,
        });
        out.push(format!("metrics/motion_target/{id}/surrogate_ap_mm").into());
        out.push(format!("metrics/motion_error/{id}/tracking_error_mm").into());
        out.push(format!("metrics/motion_error/{id}/beam_on").into());
        out.push(format!("metrics/motion_error/{id}/residual_mm").into());
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        let si = |p: Option<Point3<f64>>| {
            p.map_or(f64::NAN, |p| {
                (p - self.plan_target).dot(&self.si_axis) * 1e3
            })
        };
        let est = view.correction(self.task).tracking.as_ref();
        out.push(si(self.truth_now));
        out.push(si(est.and_then(|e| e.estimated_m)));
        out.push(si(est.and_then(|e| e.predicted_m)));
        match self.last_pair {
            Some((t, target, model)) if view.t_s() - t < PAIR_SHOWN_S => {
                out.push(target);
                out.push(model);
            }
            _ => out.extend([f64::NAN, f64::NAN]),
        }
        out.push(self.surrogate_ap_mm);
        let on = view.beam_on(self.task) == Some(true);
        // The error that counts, while the beam is on (the arm's approach would swamp it).
        out.push(if on { self.error_now_mm } else { f64::NAN });
        out.push(f64::from(u8::from(on)));
        out.push(self.residual_now_mm);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "Target along SI: true, estimated, predicted, x-ray pairs with the model's fit; surrogate AP (mm)",
                "metrics/motion_target",
            ),
            (
                "Tracking error, beam on, model residual (mm)",
                "metrics/motion_error",
            ),
        ]
    }
}
