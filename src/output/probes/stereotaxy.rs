//! A mode-1 task registered to a stereotaxic frame (control spec §4.3 "correct behaviour",
//! TV-39; spec registration.md §9.3): how far the registration put the plan's points from
//! where they truly were at the scan (the frame-coordinate error of the N-localizer), the
//! needle's tip and axis against the plan's target where the anatomy truly is now (so a
//! head that moved after the scan shows as the error mode 1 does not correct), the time the
//! tool was on and its error then, and the fixation watchdog against the truth: when the
//! frame truly moved past ε_fix and when the watchdog held.
//!
//! The accuracy chain (spec registration.md §12): the fiducials are the diagonal rods'
//! dots; FLE is estimated from their FRE (`E[FRE²] = (1 − 2/N) FLE²`, nothing configures
//! the dots' localisation); TRE at the plan's target against the truth, beside
//! Fitzpatrick's prediction from that FLE; and the shares at the end: the registration's
//! (its TRE at the target), the robot's (the tip from the registered target) and the
//! anatomy's (how far the target moved after the scan, which mode 1 never corrects).

use nalgebra::{Isometry3, Point3, Vector3};

use crate::control::TaskKind;
use crate::control::stack::{CorrectorKind, CorrectorState, SafetyKind};
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, TaskId};
use crate::model::Model;
use crate::sensors::SensorKind;

use super::{MetricMap, Probe, SeriesSpec};

const METRICS: [&str; 19] = [
    "frame_slices_used",
    "frame_slices_refused",
    "frame_fre_mm",
    "frame_fle_est_mm",
    "frame_tre_target_mm",
    "frame_tre_predicted_mm",
    "frame_registration_error_max_mm",
    "registration_share_mm",
    "robot_share_final_mm",
    "anatomy_share_final_mm",
    "tool_to_target_max_mm",
    "tool_to_target_final_mm",
    "axis_angle_final_deg",
    "tool_on_s",
    "tool_on_error_max_mm",
    "frame_displacement_max_mm",
    "fixation_crossing_s",
    "fixation_lost_s",
    "fixation_delay_ms",
];

/// Measures one task with a `frame_registration` corrector.
#[derive(Clone, Debug)]
pub struct StereotaxyProbe {
    task: TaskId,
    robot: RobotId,
    corrector: usize,
    /// `world_from_image` as the scanner truly imaged (m).
    world_from_scanner: Isometry3<f64>,
    /// The watchdog's ε_fix (m), if the task has one.
    limit_m: Option<f64>,
    /// The clamp points (frame m), and where the frame was clamped.
    clamps: Vec<Vector3<f64>>,
    world_from_clamped: Isometry3<f64>,
    /// The body's pose at the scan, once scanned.
    body_at_scan: Option<Isometry3<f64>>,
    registration_error_mm: f64,
    /// TRE at the plan's target (mm), and Fitzpatrick's prediction.
    tre_target_mm: f64,
    tre_predicted_mm: f64,
    /// At the last dwelling tick: the tip from the registered target, the true target
    /// from where it was at the scan (mm).
    robot_last: f64,
    anatomy_last: f64,
    dwell_max: f64,
    tool_last: f64,
    angle_last: f64,
    on_ticks: u64,
    on_max: f64,
    displacement_max: f64,
    crossing_s: f64,
    lost_s: f64,
    now_mm: f64,
}

impl StereotaxyProbe {
    /// The probes of `model`'s tasks that register to a stereotaxic frame.
    pub fn for_model(model: &Model) -> Vec<Self> {
        let mut out = Vec::new();
        for (t, task) in model.tasks.iter().enumerate() {
            for (k, c) in task.correctors.iter().enumerate() {
                let CorrectorKind::FrameRegistration(f) = c else {
                    continue;
                };
                let SensorKind::CtSlice(scanner) = &model.sensors[f.imager.index()].kind else {
                    continue;
                };
                let body = &model.bodies[f.body.index()];
                let Some(frame) = &body.stereotaxic_frame else {
                    continue;
                };
                let clamped = body.world_from_body * frame.body_from_frame;
                let limit_m = task.safety.iter().find_map(|s| match s {
                    SafetyKind::FixationWatchdog(w) => Some(w.limit_m),
                    _ => None,
                });
                out.push(Self {
                    task: TaskId::from_index(t),
                    robot: task.device,
                    corrector: k,
                    world_from_scanner: scanner.world_from_scanner,
                    limit_m,
                    clamps: frame.clamp_points_m(),
                    world_from_clamped: clamped,
                    body_at_scan: None,
                    registration_error_mm: f64::NAN,
                    tre_target_mm: f64::NAN,
                    tre_predicted_mm: f64::NAN,
                    robot_last: f64::NAN,
                    anatomy_last: f64::NAN,
                    dwell_max: f64::NAN,
                    tool_last: f64::NAN,
                    angle_last: f64::NAN,
                    on_ticks: 0,
                    on_max: f64::NAN,
                    displacement_max: 0.0,
                    crossing_s: f64::NAN,
                    lost_s: f64::NAN,
                    now_mm: f64::NAN,
                });
            }
        }
        out
    }
}

/// FLE (RMS, mm) from the FRE of `n` fiducials (Fitzpatrick: `E[FRE²] = (1 − 2/n) FLE²`);
/// NaN for fewer than three.
fn fle_estimate_mm(fre_mm: f64, n: usize) -> f64 {
    if n < 3 {
        f64::NAN
    } else {
        fre_mm / (1.0 - 2.0 / n as f64).sqrt()
    }
}

impl Probe for StereotaxyProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        out.extend(METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let task = &model.tasks[self.task.index()];
        let (Some(CorrectorKind::FrameRegistration(f)), TaskKind::Cartesian(plan)) =
            (task.correctors.get(self.corrector), &task.kind)
        else {
            return;
        };
        let t_now = view.room().t_s();
        // The frame's true displacement, and the first tick past ε_fix.
        let body_now = view.body_pose(f.body);
        if let Some(frame) = &model.bodies[f.body.index()].stereotaxic_frame {
            let now = body_now * frame.body_from_frame;
            let d = crate::room::frame::clamp_displacements(
                &self.clamps,
                &self.world_from_clamped,
                &now,
            )
            .map(|d| d.norm())
            .fold(0.0, f64::max);
            self.displacement_max = self.displacement_max.max(d);
            if let Some(limit) = self.limit_m
                && d > limit
                && self.crossing_s.is_nan()
            {
                self.crossing_s = t_now;
            }
        }
        for e in view.events() {
            if let RunEvent::FixationLost { task, .. } = e
                && *task == self.task
                && self.lost_s.is_nan()
            {
                self.lost_s = t_now;
            }
        }
        let Some(CorrectorState::FrameRegistration(st)) =
            view.correctors(self.task).get(self.corrector)
        else {
            return;
        };
        let Some(at) = st.measured_at else {
            return;
        };
        let body_at_scan = *self.body_at_scan.get_or_insert_with(|| {
            let body = &model.bodies[f.body.index()];
            match body.kind {
                crate::room::body::BodyKind::Dynamic { .. } => body_now,
                _ => body.pose_at(&model.bodies, at as f64 / model.sim.physics_hz),
            }
        });
        let Some(frame_from_image) = st.frame_from_image else {
            return;
        };
        let registered = f.world_from_frame * frame_from_image;
        if self.registration_error_mm.is_nan() {
            // At the scan the registered plan should sit where the scanner imaged it.
            self.registration_error_mm = plan.poses[1..]
                .iter()
                .map(|(_, p)| {
                    let x = Point3::from(p.translation.vector);
                    (registered * x - self.world_from_scanner * x).norm() * 1e3
                })
                .fold(f64::NAN, f64::max);
            if let Some((_, last)) = plan.poses.last() {
                let x = Point3::from(last.translation.vector);
                self.tre_target_mm = (registered * x - self.world_from_scanner * x).norm() * 1e3;
                let target_frame_mm = Point3::from((frame_from_image * x).coords * 1e3);
                self.tre_predicted_mm = crate::registration::accuracy::predicted_tre_rms(
                    &st.fiducials_mm,
                    &target_frame_mm,
                    fle_estimate_mm(st.fre_mm, st.fiducials_mm.len()),
                )
                .unwrap_or(f64::NAN);
            }
        }
        self.now_mm = f64::NAN;
        let Some((asked, true)) = view.asked_pose(self.task) else {
            return;
        };
        if view.correction(self.task).halted {
            return;
        }
        // The plan's pose on the anatomy where it truly is now.
        let truly = body_now * body_at_scan.inverse() * self.world_from_scanner;
        let want = truly * asked;
        let tool = view.world_from_tool(self.robot);
        let e = (tool.translation.vector - want.translation.vector).norm() * 1e3;
        let planned = view.correction(self.task).world_from_plan * asked;
        self.robot_last = (tool.translation.vector - planned.translation.vector).norm() * 1e3;
        let at_scan = self.world_from_scanner * asked;
        self.anatomy_last = (want.translation.vector - at_scan.translation.vector).norm() * 1e3;
        self.now_mm = e;
        self.tool_last = e;
        self.dwell_max = self.dwell_max.max(e);
        self.angle_last = (tool.rotation * Vector3::z())
            .angle(&(want.rotation * Vector3::z()))
            .to_degrees();
        if view.beam_on(self.task) == Some(true) {
            self.on_ticks += 1;
            self.on_max = self.on_max.max(e);
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let id = &model.tasks[self.task.index()].id;
        let mut put = |m: &str, v: f64| {
            out.insert(format!("{id}.{m}"), v);
        };
        let st = match view.correctors(self.task).get(self.corrector) {
            Some(CorrectorState::FrameRegistration(st)) => Some(st),
            _ => None,
        };
        put(
            "frame_slices_used",
            st.map_or(f64::NAN, |s| s.slices_used as f64),
        );
        put(
            "frame_slices_refused",
            st.map_or(f64::NAN, |s| s.slices_refused as f64),
        );
        let registered = st.filter(|s| s.frame_from_image.is_some());
        put("frame_fre_mm", registered.map_or(f64::NAN, |s| s.fre_mm));
        put(
            "frame_fle_est_mm",
            registered.map_or(f64::NAN, |s| {
                fle_estimate_mm(s.fre_mm, s.fiducials_mm.len())
            }),
        );
        put("frame_tre_target_mm", self.tre_target_mm);
        put("frame_tre_predicted_mm", self.tre_predicted_mm);
        put("registration_share_mm", self.tre_target_mm);
        put("robot_share_final_mm", self.robot_last);
        put("anatomy_share_final_mm", self.anatomy_last);
        put(
            "frame_registration_error_max_mm",
            self.registration_error_mm,
        );
        put("tool_to_target_max_mm", self.dwell_max);
        put("tool_to_target_final_mm", self.tool_last);
        put("axis_angle_final_deg", self.angle_last);
        put("tool_on_s", self.on_ticks as f64 / model.sim.physics_hz);
        put("tool_on_error_max_mm", self.on_max);
        put("frame_displacement_max_mm", self.displacement_max * 1e3);
        put("fixation_crossing_s", self.crossing_s);
        put("fixation_lost_s", self.lost_s);
        put("fixation_delay_ms", (self.lost_s - self.crossing_s) * 1e3);
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        out.push(
            format!(
                "metrics/needle_to_target_mm/{}",
                model.tasks[self.task.index()].id
            )
            .into(),
        );
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.now_mm);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Needle tip to target (mm)", "metrics/needle_to_target_mm")]
    }
}
