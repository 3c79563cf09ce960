//! A mode-2 task registered on DRRs (control spec §4.4 "correct behaviour"; spec
//! registration.md §12): how far each registration was from where the CT truly was at its
//! exposure (at the target and the scene's other points, and in rotation), the pauses the
//! plan waited for them, and the tool against the target where the anatomy truly is while
//! the plan dwells: the tool's position against the plan's pose on the true anatomy, and the
//! true target's distance from the tool's beam axis (its z), overall and while the beam is
//! on (criterion (c): at most `ε_t + v·T_img + 3σ`). A registration's rotation error moves a
//! beam node 0.16 m away by millimetres about the target, which leaves the axis on it.

use nalgebra::Point3;

use crate::control::TaskKind;
use crate::control::stack::{CorrectorKind, CorrectorState};
use crate::engine::Observation;
use crate::ids::{RobotId, TaskId};
use crate::model::Model;

use super::{MetricMap, Probe, SeriesSpec};

const METRICS: [&str; 21] = [
    "registrations",
    "registrations_refused",
    "registration_similarity_min",
    "registration_error_rms_mm",
    "registration_error_max_mm",
    "registration_rotation_error_max_deg",
    "registration_pause_s",
    "tool_to_target_rms_mm",
    "tool_to_target_max_mm",
    "tool_to_target_final_mm",
    "axis_angle_max_deg",
    "axis_angle_final_deg",
    "target_to_axis_rms_mm",
    "target_to_axis_max_mm",
    "target_to_axis_final_mm",
    "beam_on_s",
    "beam_on_fraction",
    "beam_on_error_rms_mm",
    "beam_on_error_max_mm",
    "robot_share_final_mm",
    "navigation_share_final_mm",
];

/// Measures one task with a `drr_registration` corrector.
#[derive(Clone, Debug)]
pub struct DrrProbe {
    task: TaskId,
    robot: RobotId,
    corrector: usize,
    /// Registrations scored so far.
    scored: usize,
    /// Per registration: the RMS over the points (mm) and the rotation error (deg).
    errors: Vec<(f64, f64)>,
    dwell_sq: f64,
    dwell_n: u64,
    dwell_max: f64,
    axis_sq: f64,
    axis_max: f64,
    /// At the last tick the plan dwelt.
    axis_last: f64,
    /// The tool's position error at the last tick the plan dwelt (mm).
    tool_last: f64,
    /// Its two links then: the tool from the plan as corrected (the robot), that plan
    /// from the plan on the true anatomy (registration, tracking of the base) (mm).
    robot_last: f64,
    navigation_last: f64,
    /// The angle of the tool's axis from the plan's on the true anatomy (deg): largest, last.
    angle_max: f64,
    angle_last: f64,
    on_sq: f64,
    on_n: u64,
    on_max: f64,
    now_mm: f64,
}

impl DrrProbe {
    /// The probes of `model`'s tasks that register on DRRs.
    pub fn for_model(model: &Model) -> Vec<Self> {
        let mut out = Vec::new();
        for (t, task) in model.tasks.iter().enumerate() {
            for (k, c) in task.correctors.iter().enumerate() {
                if matches!(c, CorrectorKind::DrrRegistration(_)) {
                    out.push(Self {
                        task: TaskId::from_index(t),
                        robot: task.device,
                        corrector: k,
                        scored: 0,
                        errors: Vec::new(),
                        dwell_sq: 0.0,
                        dwell_n: 0,
                        dwell_max: f64::NAN,
                        axis_sq: 0.0,
                        axis_max: f64::NAN,
                        axis_last: f64::NAN,
                        tool_last: f64::NAN,
                        robot_last: f64::NAN,
                        navigation_last: f64::NAN,
                        angle_max: f64::NAN,
                        angle_last: f64::NAN,
                        on_sq: 0.0,
                        on_n: 0,
                        on_max: f64::NAN,
                        now_mm: f64::NAN,
                    });
                }
            }
        }
        out
    }
}

fn rms_of(sq: f64, n: u64) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        (sq / n as f64).sqrt()
    }
}

impl Probe for DrrProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        out.extend(METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let task = &model.tasks[self.task.index()];
        let (Some(CorrectorKind::DrrRegistration(d)), TaskKind::Cartesian(_)) =
            (task.correctors.get(self.corrector), &task.kind)
        else {
            return;
        };
        let Some(CorrectorState::DrrRegistration(st)) =
            view.correctors(self.task).get(self.corrector)
        else {
            return;
        };
        let body = &model.bodies[d.on.index()];
        // A body moved by physics has no pose but the present one: it stands in for the
        // exposure's, a latency earlier.
        let scripted = !matches!(body.kind, crate::room::body::BodyKind::Dynamic { .. });
        // Each new registration against the CT where it truly was at its exposure.
        for r in &st.results[self.scored..] {
            let t = r.measured_at as f64 / model.sim.physics_hz;
            let truth = if scripted {
                body.pose_at(&model.bodies, t)
            } else {
                view.body_pose(d.on)
            };
            let (mut sq, mut n) = (0.0, 0usize);
            for x in &d.targets {
                sq += ((r.world_from_image * x - truth * x).norm() * 1e3).powi(2);
                n += 1;
            }
            let rot = r
                .world_from_image
                .rotation
                .angle_to(&truth.rotation)
                .to_degrees();
            self.errors.push(((sq / n.max(1) as f64).sqrt(), rot));
        }
        self.scored = st.results.len();
        self.now_mm = f64::NAN;
        let correction = view.correction(self.task);
        if !st.registered || correction.halted {
            return;
        }
        let Some((plan_pose, true)) = view.asked_pose(self.task) else {
            return;
        };
        let planned = Point3::from(plan_pose.translation.vector);
        let truly = view.body_pose(d.on) * d.world_from_image_planned.inverse();
        let tool = view.world_from_tool(self.robot);
        let actual = Point3::from(tool.translation.vector);
        let e = (actual - truly * planned).norm() * 1e3;
        self.tool_last = e;
        let corrected = correction.world_from_plan * planned;
        self.robot_last = (actual - corrected).norm() * 1e3;
        self.navigation_last = (corrected - truly * planned).norm() * 1e3;
        let want_axis = truly.rotation * (plan_pose.rotation * nalgebra::Vector3::z());
        let angle = (tool.rotation * nalgebra::Vector3::z())
            .angle(&want_axis)
            .to_degrees();
        self.angle_max = self.angle_max.max(angle);
        self.angle_last = angle;
        self.dwell_sq += e * e;
        self.dwell_n += 1;
        self.dwell_max = self.dwell_max.max(e);
        let target = view.body_pose(d.on) * d.centre;
        let axis = tool.rotation * nalgebra::Vector3::z();
        let a = (target - actual).cross(&axis).norm() * 1e3;
        self.now_mm = a;
        self.axis_sq += a * a;
        self.axis_max = self.axis_max.max(a);
        self.axis_last = a;
        if view.beam_on(self.task) == Some(true) {
            self.on_sq += a * a;
            self.on_n += 1;
            self.on_max = self.on_max.max(a);
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let task = &model.tasks[self.task.index()];
        let id = &task.id;
        let mut put = |m: &str, v: f64| {
            out.insert(format!("{id}.{m}"), v);
        };
        let Some(CorrectorState::DrrRegistration(st)) =
            view.correctors(self.task).get(self.corrector)
        else {
            return;
        };
        let hz = model.sim.physics_hz;
        put("registrations", st.results.len() as f64);
        put("registrations_refused", f64::from(st.refused));
        put(
            "registration_similarity_min",
            st.results
                .iter()
                .map(|r| r.similarity)
                .fold(f64::NAN, f64::min),
        );
        let n = self.errors.len() as u64;
        put(
            "registration_error_rms_mm",
            rms_of(self.errors.iter().map(|e| e.0 * e.0).sum(), n),
        );
        put(
            "registration_error_max_mm",
            self.errors.iter().map(|e| e.0).fold(f64::NAN, f64::max),
        );
        put(
            "registration_rotation_error_max_deg",
            self.errors.iter().map(|e| e.1).fold(f64::NAN, f64::max),
        );
        put("registration_pause_s", st.paused_ticks as f64 / hz);
        put("tool_to_target_rms_mm", rms_of(self.dwell_sq, self.dwell_n));
        put("tool_to_target_max_mm", self.dwell_max);
        put("tool_to_target_final_mm", self.tool_last);
        put("axis_angle_max_deg", self.angle_max);
        put("axis_angle_final_deg", self.angle_last);
        put("target_to_axis_rms_mm", rms_of(self.axis_sq, self.dwell_n));
        put("target_to_axis_max_mm", self.axis_max);
        put("target_to_axis_final_mm", self.axis_last);
        // The physics ticks observed while dwelling: the beam's share of them.
        put("beam_on_s", self.on_n as f64 / hz);
        put(
            "beam_on_fraction",
            if self.dwell_n == 0 {
                f64::NAN
            } else {
                self.on_n as f64 / self.dwell_n as f64
            },
        );
        put("beam_on_error_rms_mm", rms_of(self.on_sq, self.on_n));
        put("beam_on_error_max_mm", self.on_max);
        put("robot_share_final_mm", self.robot_last);
        put("navigation_share_final_mm", self.navigation_last);
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        out.push(
            format!(
                "metrics/target_to_axis_mm/{}",
                model.tasks[self.task.index()].id
            )
            .into(),
        );
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.now_mm);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Target to beam axis (mm)", "metrics/target_to_axis_mm")]
    }
}
