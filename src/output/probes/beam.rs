//! A C-arm task: the distance of each target from the beam axis and the angle between the
//! beam and the asked direction, at the end of each target's hold; and the task's failures.

use crate::clock::Tick;
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, TaskId};
use crate::model::{AimPlan, Model, TaskKind};

use super::{MetricMap, Probe, SeriesSpec, nan_max};

/// Measures one C-arm task.
#[derive(Clone, Debug)]
pub struct BeamProbe {
    task: TaskId,
    robot: RobotId,
    aim_ticks: Vec<Tick>,
    distance_mm: Vec<f64>,
    direction_deg: Vec<f64>,
    distance_now_mm: f64,
    failures: u64,
}

impl BeamProbe {
    /// For task `task` with plan `plan`.
    pub fn new(model: &Model, task: TaskId, plan: &AimPlan) -> Self {
        let hz = model.sim.physics_hz;
        let aim_ticks: Vec<Tick> = plan
            .targets
            .iter()
            .map(|a| crate::clock::ticks_at(a.t_s + a.hold_s, hz))
            .collect();
        Self {
            task,
            robot: model.tasks[task.index()].device,
            distance_mm: vec![f64::NAN; aim_ticks.len()],
            direction_deg: vec![f64::NAN; aim_ticks.len()],
            aim_ticks,
            distance_now_mm: 0.0,
            failures: 0,
        }
    }
}

impl Probe for BeamProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.robots[self.robot.index()].id;
        for m in [
            "beam_axis_distance_max_mm",
            "beam_direction_error_max_deg",
            "ik_failures",
        ] {
            out.push(format!("{id}.{m}"));
        }
        for k in 0..self.aim_ticks.len() {
            out.push(format!("{id}.beam_axis_distance_aim{k}_mm"));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let TaskKind::Aim(plan) = &view.model().tasks[self.task.index()].kind else {
            return;
        };
        let flange = view.world_from_flange(self.robot);
        let o5 = flange.translation.vector;
        let u = flange.rotation * nalgebra::Vector3::z();
        let plan_now = view.plan_time(self.task);
        let t_s = plan_now.t_s;
        // The targets as the task's correctors moved them.
        let world_from_plan = view.correction(self.task).world_from_plan;
        let current = plan.targets.iter().rposition(|a| a.t_s <= t_s).unwrap_or(0);
        if let Some(a) = plan.targets.get(current) {
            let p = world_from_plan * a.point;
            self.distance_now_mm = (p.coords - o5).cross(&u).norm() * 1e3;
        }
        for (k, a) in plan.targets.iter().enumerate() {
            if self.aim_ticks[k] == plan_now.tick {
                let p = world_from_plan * a.point;
                let d = world_from_plan.rotation * a.direction.into_inner();
                self.distance_mm[k] = (p.coords - o5).cross(&u).norm() * 1e3;
                self.direction_deg[k] = crate::math::angle_between(&u, &d).to_degrees();
            }
        }
        for e in view.events() {
            match e {
                RunEvent::IkFailed { task, .. } | RunEvent::PlanFailed { task, .. }
                    if *task == self.task =>
                {
                    self.failures += 1
                }
                _ => {}
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().robots[self.robot.index()].id;
        out.insert(
            format!("{id}.beam_axis_distance_max_mm"),
            nan_max(&self.distance_mm),
        );
        out.insert(
            format!("{id}.beam_direction_error_max_deg"),
            nan_max(&self.direction_deg),
        );
        out.insert(format!("{id}.ik_failures"), self.failures as f64);
        for (k, v) in self.distance_mm.iter().enumerate() {
            out.insert(format!("{id}.beam_axis_distance_aim{k}_mm"), *v);
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let r = &model.robots[self.robot.index()];
        out.push(format!("metrics/beam_axis_distance_mm/{}", r.id).into());
        // One entity per quantity, a value per joint.
        SeriesSpec::commanded_joints(r, out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.distance_now_mm);
        super::sample_commanded_joints(view, self.robot, out);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Beam axis to target (mm)", "metrics/beam_axis_distance_mm")]
    }
}
