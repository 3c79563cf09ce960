//! A joint task: how closely its device follows the plan (the joint error against the
//! reference, its RMS and maximum, against the servo's bound) and how well it has settled
//! at each waypoint's check.

use crate::clock::Tick;
use crate::engine::Observation;
use crate::ids::{RobotId, TaskId};
use crate::model::{JointPlan, Model, TaskKind};

use super::{MetricMap, Probe, SeriesSpec, nan_max, rms};

/// Measures one joint task.
#[derive(Clone, Debug)]
pub struct JointTrackingProbe {
    task: TaskId,
    robot: RobotId,
    sum_sq: f64,
    samples: u64,
    max_abs: Vec<f64>,
    ref_now: Vec<f64>,
    ref_prev: Vec<f64>,
    ref_speed_max: Vec<f64>,
    error_now: f64,
    settle_ticks: Vec<Tick>,
    settled: Vec<f64>,
}

impl JointTrackingProbe {
    /// For task `task` with plan `plan`.
    pub fn new(model: &Model, task: TaskId, plan: &JointPlan) -> Self {
        let robot = model.tasks[task.index()].device;
        let n = model.robots[robot.index()].description.dof();
        let hz = model.sim.physics_hz;
        let settle_ticks: Vec<Tick> = plan
            .settle_checks
            .iter()
            .map(|c| crate::clock::ticks_at(c.t_s, hz))
            .collect();
        Self {
            task,
            robot,
            sum_sq: 0.0,
            samples: 0,
            max_abs: vec![0.0; n],
            ref_now: vec![0.0; n],
            ref_prev: vec![0.0; n],
            ref_speed_max: vec![0.0; n],
            error_now: 0.0,
            settled: vec![f64::NAN; settle_ticks.len()],
            settle_ticks,
        }
    }

    fn plan<'a>(&self, model: &'a Model) -> Option<&'a JointPlan> {
        model.tasks[self.task.index()].kind.joint_plan()
    }
}

impl Probe for JointTrackingProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.robots[self.robot.index()].id;
        for m in [
            "tracking_error_rms_rad",
            "tracking_error_max_rad",
            "tracking_error_bound_rad",
            "tracking_error_bound_ratio",
            "settled_joint_error_max_rad",
        ] {
            out.push(format!("{id}.{m}"));
        }
        if let Some(plan) = self.plan(model) {
            for c in &plan.settle_checks {
                out.push(format!("{id}.settled_joint_error_{}_rad", c.label));
            }
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let Some(plan) = self.plan(view.model()) else {
            return;
        };
        let tick = view.tick();
        // The reference on the plan's clock (which stands still while the device is held).
        let plan_now = view.plan_time(self.task);
        let q = view.joints(self.robot);
        std::mem::swap(&mut self.ref_prev, &mut self.ref_now);
        plan.trajectory
            .eval_into(plan_now.t_s, &mut self.ref_now, None);
        let mut worst: f64 = 0.0;
        for j in 0..q.len() {
            let e = (self.ref_now[j] - q[j]).abs();
            worst = worst.max(e);
            self.max_abs[j] = self.max_abs[j].max(e);
            self.sum_sq += e * e;
            if tick > 0 {
                self.ref_speed_max[j] = self.ref_speed_max[j]
                    .max((self.ref_now[j] - self.ref_prev[j]).abs() / view.dt_s());
            }
        }
        self.samples += q.len() as u64;
        self.error_now = worst;
        for (k, check) in plan.settle_checks.iter().enumerate() {
            if self.settle_ticks[k] == plan_now.tick {
                self.settled[k] = q
                    .iter()
                    .zip(&check.q)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let r = &model.robots[self.robot.index()];
        let id = &r.id;
        let task = &model.tasks[self.task.index()];
        let bound = r.servo.tracking_bound(
            &self.ref_speed_max,
            task.schedule.period_ticks() * model.sim.dt_s(),
        );
        let ratio = self
            .max_abs
            .iter()
            .zip(&bound)
            .map(|(e, b)| {
                if *b > 0.0 {
                    e / b
                } else if *e > 1e-12 {
                    f64::INFINITY
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        out.insert(
            format!("{id}.tracking_error_rms_rad"),
            rms(self.sum_sq, self.samples),
        );
        out.insert(
            format!("{id}.tracking_error_max_rad"),
            self.max_abs.iter().copied().fold(0.0, f64::max),
        );
        out.insert(
            format!("{id}.tracking_error_bound_rad"),
            bound.iter().copied().fold(0.0, f64::max),
        );
        out.insert(format!("{id}.tracking_error_bound_ratio"), ratio);
        out.insert(
            format!("{id}.settled_joint_error_max_rad"),
            nan_max(&self.settled),
        );
        if let TaskKind::Joint(plan) = &task.kind {
            for (c, v) in plan.settle_checks.iter().zip(&self.settled) {
                out.insert(format!("{id}.settled_joint_error_{}_rad", c.label), *v);
            }
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let r = &model.robots[self.robot.index()];
        out.push(format!("metrics/tracking_error_rad/{}", r.id).into());
        // One entity per quantity, a value per joint.
        SeriesSpec::joints(r, "q_ref_rad", "reference", out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.error_now);
        out.extend_from_slice(view.joints(self.robot));
        out.extend_from_slice(&self.ref_now);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Joint tracking error (rad)", "metrics/tracking_error_rad")]
    }
}
