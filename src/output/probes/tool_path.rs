//! A Cartesian task: the tool's position and orientation error against the planned path,
//! the dexterity of the arm along it (book §3.4), and the task's IK failures.

use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, TaskId};
use crate::kinematics::closed_form::AnalyticKind;
use crate::kinematics::dh::DhChain;
use crate::model::{Model, TaskKind};

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Ticks between dexterity evaluations along a Cartesian path.
const DEXTERITY_EVERY: u64 = 10;

/// Measures one Cartesian task.
#[derive(Clone, Debug)]
pub struct ToolPathProbe {
    task: TaskId,
    robot: RobotId,
    sum_sq_mm2: f64,
    samples: u64,
    max_mm: f64,
    max_deg: f64,
    error_now_mm: f64,
    dexterity_min: f64,
    dexterity_sum: f64,
    dexterity_samples: u64,
    /// The DH chain of the robot's closed-form model, for the dexterity along the path.
    dh_chain: Option<DhChain>,
    ik_failures: u64,
}

impl ToolPathProbe {
    /// For task `task`.
    pub fn new(model: &Model, task: TaskId) -> Self {
        let robot = model.tasks[task.index()].device;
        let dh_chain = match model.robots[robot.index()]
            .description
            .analytic
            .map(|a| a.kind)
        {
            Some(AnalyticKind::Elbow6(e)) => Some(e.chain()),
            Some(AnalyticKind::Lbr7(l)) => Some(l.chain()),
            _ => None,
        };
        Self {
            task,
            robot,
            sum_sq_mm2: 0.0,
            samples: 0,
            max_mm: 0.0,
            max_deg: 0.0,
            error_now_mm: 0.0,
            dexterity_min: f64::INFINITY,
            dexterity_sum: 0.0,
            dexterity_samples: 0,
            dh_chain,
            ik_failures: 0,
        }
    }
}

impl Probe for ToolPathProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.robots[self.robot.index()].id;
        for m in [
            "tool_position_error_max_mm",
            "tool_position_error_rms_mm",
            "tool_orientation_error_max_deg",
            "dexterity_min",
            "dexterity_mean",
            "ik_failures",
        ] {
            out.push(format!("{id}.{m}"));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        if !matches!(model.tasks[self.task.index()].kind, TaskKind::Cartesian(_)) {
            return;
        }
        let actual = view.world_from_tool(self.robot);
        // Against the plan as corrected, on its clock: this measures the executor, the stack
        // probe the correction.
        // While the plan waits for its registration there is nothing to follow.
        // Nor has a plan on CT slices any place in the room before its registration (one
        // that failed leaves it nowhere).
        let unplaced = view.correction(self.task).revision == 0
            && model.tasks[self.task.index()].correctors.iter().any(|c| {
                matches!(
                    c,
                    crate::control::stack::CorrectorKind::FrameRegistration(_)
                )
            });
        if view.correction(self.task).awaiting || unplaced {
            self.error_now_mm = f64::NAN;
            return;
        }
        let Some(want) = view.asked_world_pose(self.task) else {
            return;
        };
        let e_mm = (actual.translation.vector - want.translation.vector).norm() * 1e3;
        // A needle has no roll: its orientation is its axis.
        let axis_only = model.robots[self.robot.index()]
            .description
            .analytic
            .is_some_and(|a| a.kind.axis_only());
        let e_deg = if axis_only {
            let z = nalgebra::Vector3::z();
            (actual.rotation * z).angle(&(want.rotation * z))
        } else {
            actual.rotation.angle_to(&want.rotation)
        }
        .to_degrees();
        self.error_now_mm = e_mm;
        self.max_mm = self.max_mm.max(e_mm);
        self.max_deg = self.max_deg.max(e_deg);
        self.sum_sq_mm2 += e_mm * e_mm;
        self.samples += 1;
        if view.tick().is_multiple_of(DEXTERITY_EVERY)
            && let Some(j) = self
                .dh_chain
                .as_ref()
                .and_then(|c| c.jacobian(view.joints(self.robot)).ok())
        {
            let d = crate::kinematics::dexterity::dexterity(&j);
            self.dexterity_min = self.dexterity_min.min(d);
            self.dexterity_sum += d;
            self.dexterity_samples += 1;
        }
        for e in view.events() {
            if let RunEvent::IkFailed { task, .. } = e
                && *task == self.task
            {
                self.ik_failures += 1;
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().robots[self.robot.index()].id;
        out.insert(format!("{id}.tool_position_error_max_mm"), self.max_mm);
        out.insert(
            format!("{id}.tool_position_error_rms_mm"),
            rms(self.sum_sq_mm2, self.samples),
        );
        out.insert(format!("{id}.tool_orientation_error_max_deg"), self.max_deg);
        let (dmin, dmean) = if self.dexterity_samples > 0 {
            (
                self.dexterity_min,
                self.dexterity_sum / self.dexterity_samples as f64,
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        out.insert(format!("{id}.dexterity_min"), dmin);
        out.insert(format!("{id}.dexterity_mean"), dmean);
        out.insert(format!("{id}.ik_failures"), self.ik_failures as f64);
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let r = &model.robots[self.robot.index()];
        out.push(format!("metrics/tool_position_error_mm/{}", r.id).into());
        // One entity per quantity, a value per joint.
        SeriesSpec::commanded_joints(r, out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.error_now_mm);
        super::sample_commanded_joints(view, self.robot, out);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Tool position error (mm)", "metrics/tool_position_error_mm")]
    }
}
