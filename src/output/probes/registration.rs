//! The accuracy chain of a navigated task (spec registration.md §12): what its point
//! registration found against the truth, and how far its tool is from the target.
//!
//! - FLE: the RMS distance of the digitised landmarks from where the CT's landmarks truly
//!   are (the reference base's frame): the hand's touch error and the tracker's noise.
//! - FRE: the landmarks' residual, as the corrector reports it.
//! - TRE at the scene's targets (not used to register): after the landmarks alone, with
//!   Fitzpatrick's prediction from the measured FLE beside it, and after the ICP (RMS, max).
//! - The tool against the target where the anatomy truly is, while the plan dwells after
//!   the registration (RMS, p95, max, and the longest time it stays more than 1 mm off:
//!   how long re-placing it takes after the anatomy jumps), and its two shares: the robot's (the tool against the plan as the
//!   correctors put it) and navigation's (that plan against the truth), itself split into
//!   the registration's (the registered image on the true base) and the tracking's (the
//!   base where the correctors have it: tracker calibration, latency and noise).

use nalgebra::Point3;

use crate::control::TaskKind;
use crate::control::stack::{CorrectorKind, CorrectorState};
use crate::engine::Observation;
use crate::ids::{RobotId, TaskId};
use crate::model::Model;
use crate::registration::accuracy::predicted_tre_rms;

use super::{MetricMap, Probe, SeriesSpec};

const METRICS: [&str; 21] = [
    "registered",
    "registered_at_s",
    "landmarks",
    "fle_mm",
    "fre_mm",
    "tre_landmarks_mm",
    "tre_predicted_mm",
    "tre_mm",
    "tre_max_mm",
    "icp_rms_mm",
    "surface_points",
    "registration_pause_s",
    "landmarks_swapped",
    "tool_to_target_rms_mm",
    "tool_to_target_p95_mm",
    "tool_to_target_max_mm",
    "tool_to_target_excursion_s",
    "robot_share_rms_mm",
    "navigation_share_rms_mm",
    "registration_share_rms_mm",
    "tracking_share_rms_mm",
];

/// Measures one task with a `point_registration` corrector.
#[derive(Clone, Debug)]
pub struct RegistrationProbe {
    task: TaskId,
    robot: RobotId,
    /// The corrector's place in the stack.
    corrector: usize,
    /// Tool-to-target errors while the plan dwells after the registration (mm).
    total_mm: Vec<f64>,
    robot_sq: f64,
    navigation_sq: f64,
    registration_sq: f64,
    tracking_sq: f64,
    now_mm: f64,
    /// Ticks in the current run above [`EXCURSION_MM`], and the longest run.
    over_ticks: u64,
    longest_over_ticks: u64,
}

/// The tool-to-target error above which the tool counts as off the target (mm): the
/// longest time it stays off is how long re-placing it takes after the anatomy jumps.
const EXCURSION_MM: f64 = 1.0;

impl RegistrationProbe {
    /// For task `task` (on robot `robot`), whose corrector `corrector` registers points.
    pub fn new(task: TaskId, robot: RobotId, corrector: usize) -> Self {
        Self {
            task,
            robot,
            corrector,
            total_mm: Vec::new(),
            robot_sq: 0.0,
            navigation_sq: 0.0,
            registration_sq: 0.0,
            tracking_sq: 0.0,
            now_mm: f64::NAN,
            over_ticks: 0,
            longest_over_ticks: 0,
        }
    }

    /// The probes of `model`'s registering tasks.
    pub fn for_model(model: &Model) -> Vec<Self> {
        let mut out = Vec::new();
        for (t, task) in model.tasks.iter().enumerate() {
            for (k, c) in task.correctors.iter().enumerate() {
                if matches!(c, CorrectorKind::PointRegistration(_)) {
                    out.push(Self::new(TaskId::from_index(t), task.device, k));
                }
            }
        }
        out
    }
}

/// `reference_from_image` as it truly is now.
fn true_reference_from_image(
    view: &Observation<'_>,
    p: &crate::control::point_registration::PointRegistration,
) -> Option<nalgebra::Isometry3<f64>> {
    let model = view.model();
    let reference = model.sensors[p.tracker.index()]
        .kind
        .watched_tools()
        .get(p.reference?)
        .copied()?;
    let world_from_reference = view.tool_pose(reference).0;
    Some(world_from_reference.inverse() * view.body_pose(p.on))
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

impl Probe for RegistrationProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        out.extend(METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let task = &model.tasks[self.task.index()];
        let (Some(CorrectorKind::PointRegistration(p)), TaskKind::Cartesian(_)) =
            (task.correctors.get(self.corrector), &task.kind)
        else {
            return;
        };
        let Some(CorrectorState::PointRegistration(st)) =
            view.correctors(self.task).get(self.corrector)
        else {
            return;
        };
        self.now_mm = f64::NAN;
        if st.registered.is_none() {
            return;
        }
        // While the task dwells on its plan (or on a commanded target).
        let Some((asked, true)) = view.asked_pose(self.task) else {
            return;
        };
        let planned = asked.translation.vector;
        // Where the plan's pose is on the anatomy as it truly is now.
        let truly = view.body_pose(p.on) * p.world_from_image_planned.inverse();
        let want_true = truly * Point3::from(planned);
        let want_corrected = view.correction(self.task).world_from_plan * Point3::from(planned);
        let actual = Point3::from(view.world_from_tool(self.robot).translation.vector);
        let total = (actual - want_true).norm() * 1e3;
        self.total_mm.push(total);
        self.robot_sq += ((actual - want_corrected).norm() * 1e3).powi(2);
        self.navigation_sq += ((want_corrected - want_true).norm() * 1e3).powi(2);
        // Navigation's two parts: the registration (its image pose on the true base) and the
        // tracking (where the correctors have the base now: its noise, latency and the
        // tracker's calibration).
        if let (Some(reg), Some(reference)) = (
            &st.registered,
            p.reference
                .and_then(|r| model.sensors[p.tracker.index()].kind.watched_tools().get(r)),
        ) {
            let on_true_base = view.tool_pose(*reference).0
                * reg.reference_from_image
                * p.world_from_image_planned.inverse()
                * Point3::from(planned);
            self.registration_sq += ((on_true_base - want_true).norm() * 1e3).powi(2);
            self.tracking_sq += ((want_corrected - on_true_base).norm() * 1e3).powi(2);
        }
        self.now_mm = total;
        if total > EXCURSION_MM {
            self.over_ticks += 1;
            self.longest_over_ticks = self.longest_over_ticks.max(self.over_ticks);
        } else {
            self.over_ticks = 0;
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let task = &model.tasks[self.task.index()];
        let id = &task.id;
        let mut put = |m: &str, v: f64| {
            out.insert(format!("{id}.{m}"), v);
        };
        let (
            Some(CorrectorKind::PointRegistration(p)),
            Some(CorrectorState::PointRegistration(st)),
        ) = (
            task.correctors.get(self.corrector),
            view.correctors(self.task).get(self.corrector),
        )
        else {
            return;
        };
        let reg = st.registered.as_ref();
        put("registered", f64::from(u8::from(reg.is_some())));
        put(
            "registered_at_s",
            reg.map_or(f64::NAN, |r| r.first_at as f64 / model.sim.physics_hz),
        );
        put("landmarks", reg.map_or(0.0, |r| r.landmarks_used as f64));
        put("fre_mm", reg.map_or(f64::NAN, |r| r.fre_m * 1e3));
        put(
            "icp_rms_mm",
            reg.and_then(|r| r.icp_rms_m).map_or(f64::NAN, |v| v * 1e3),
        );
        put("surface_points", reg.map_or(0.0, |r| r.surface_used as f64));
        put(
            "registration_pause_s",
            st.paused_ticks as f64 / model.sim.physics_hz,
        );
        put("landmarks_swapped", f64::from(u8::from(st.swapped)));
        let truth = true_reference_from_image(view, p);
        let digitised = view
            .stage(p.digitiser)
            .digitised()
            .map(|d| d.landmarks.clone())
            .unwrap_or_default();
        let fle = truth.map_or(f64::NAN, |t| {
            rms(digitised
                .iter()
                .zip(&p.landmarks)
                .filter_map(|(d, l)| d.map(|d| (d.at - t * l).norm() * 1e3)))
        });
        put("fle_mm", fle);
        let targets: Vec<Point3<f64>> = if p.targets.is_empty() {
            vec![Point3::origin()]
        } else {
            p.targets.clone()
        };
        let tre = |est: &nalgebra::Isometry3<f64>| -> Vec<f64> {
            truth.map_or(Vec::new(), |t| {
                targets
                    .iter()
                    .map(|x| (est * x - t * x).norm() * 1e3)
                    .collect()
            })
        };
        let (landmark_tre, final_tre) = match reg {
            Some(r) => (tre(&r.landmarks), tre(&r.reference_from_image)),
            None => (Vec::new(), Vec::new()),
        };
        put("tre_landmarks_mm", rms(landmark_tre.iter().copied()));
        put("tre_mm", rms(final_tre.iter().copied()));
        put(
            "tre_max_mm",
            final_tre.iter().copied().fold(f64::NAN, f64::max),
        );
        let used: Vec<Point3<f64>> = digitised
            .iter()
            .zip(&p.landmarks)
            .filter_map(|(d, l)| d.map(|_| *l))
            .collect();
        let predicted: Vec<f64> = targets
            .iter()
            .filter_map(|x| predicted_tre_rms(&used, x, fle * 1e-3).ok())
            .map(|v| v * 1e3)
            .collect();
        put(
            "tre_predicted_mm",
            if predicted.len() == targets.len() {
                rms(predicted.into_iter())
            } else {
                f64::NAN
            },
        );
        let mut sorted = self.total_mm.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        put("tool_to_target_rms_mm", rms(sorted.iter().copied()));
        put(
            "tool_to_target_p95_mm",
            if n == 0 {
                f64::NAN
            } else {
                sorted[((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1]
            },
        );
        put(
            "tool_to_target_max_mm",
            sorted.last().copied().unwrap_or(f64::NAN),
        );
        put(
            "tool_to_target_excursion_s",
            if n == 0 {
                f64::NAN
            } else {
                self.longest_over_ticks as f64 / model.sim.physics_hz
            },
        );
        let share = |sq: f64| {
            if n == 0 {
                f64::NAN
            } else {
                (sq / n as f64).sqrt()
            }
        };
        put("robot_share_rms_mm", share(self.robot_sq));
        put("registration_share_rms_mm", share(self.registration_sq));
        put("tracking_share_rms_mm", share(self.tracking_sq));
        put("navigation_share_rms_mm", share(self.navigation_sq));
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        out.push(
            format!(
                "metrics/tool_to_target_mm/{}",
                model.tasks[self.task.index()].id
            )
            .into(),
        );
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.now_mm);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Tool to target (mm)", "metrics/tool_to_target_mm")]
    }
}
