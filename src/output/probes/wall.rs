//! A virtual wall (mode 4; spec planning-replication-control.md §4.6 (a)–(d)) against the
//! truth: the bur's centre in the bone's true frame each tick and its distance to Ω
//! (penetration), the bur on outside tolerance (checked every tick), the removed bone against
//! the planned cut (Dice, voxels removed beyond ε_pen outside it), how freely the bur slides
//! along the wall (the tangential speed sent against the one asked), and the bur's on/off
//! switching.

use crate::control::TaskState;
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{BodyId, RobotId, TaskId};
use crate::model::{Model, TaskKind};
use crate::planning::region::Region;

use super::{MetricMap, Probe, SeriesSpec};

/// Measures one virtual-wall task.
#[derive(Clone, Debug)]
pub struct WallProbe {
    task: TaskId,
    robot: RobotId,
    bone: Option<BodyId>,
    /// Ω (eroded) and the planned cut (not eroded), bone frame (m).
    eroded: Region,
    planned: Region,
    pen_tolerance_m: f64,
    margin_m: f64,
    max_pen_m: f64,
    max_pen_on_m: f64,
    on_outside_ticks: u64,
    on_ticks: u64,
    distance_now_m: f64,
    tangential_sent: f64,
    tangential_asked: f64,
    bur_off_events: u64,
}

impl WallProbe {
    /// For task `task`, if it is a virtual wall.
    pub fn new(model: &Model, task: TaskId) -> Option<Self> {
        let t = &model.tasks[task.index()];
        let TaskKind::VirtualWall(plan) = &t.kind else {
            return None;
        };
        let bone = model
            .bodies
            .get(plan.bone.index())
            .is_some_and(|b| b.removable.is_some())
            .then_some(plan.bone);
        let mut planned = plan.region.clone();
        planned.erosion = 0.0;
        Some(Self {
            task,
            robot: t.device,
            bone,
            eroded: plan.region.clone(),
            planned,
            pen_tolerance_m: plan.law.pen_tolerance,
            margin_m: plan.law.margin,
            max_pen_m: f64::NEG_INFINITY,
            max_pen_on_m: f64::NEG_INFINITY,
            on_outside_ticks: 0,
            on_ticks: 0,
            distance_now_m: f64::NAN,
            tangential_sent: 0.0,
            tangential_asked: 0.0,
            bur_off_events: 0,
        })
    }
}

const METRICS: [&str; 11] = [
    "max_penetration_mm",
    "max_penetration_bur_on_mm",
    "bur_on_outside_ticks",
    "bur_on_s",
    "bur_off_events",
    "dice",
    "removed_voxels",
    "planned_voxels",
    "voxels_outside",
    "max_outside_mm",
    "tangential_speed_ratio",
];

impl Probe for WallProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        for m in METRICS {
            out.push(format!("{id}.{m}"));
        }
        out.push(format!("{id}.qp_updates"));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        for e in view.events() {
            if let RunEvent::ToolSwitched { robot, on: false } = e
                && *robot == self.robot
            {
                self.bur_off_events += 1;
            }
        }
        let Some(bone) = self.bone else { return };
        let tip = nalgebra::Point3::from(view.world_from_tool(self.robot).translation.vector);
        let world_from_bone = view.body_pose(bone);
        let p_b = world_from_bone.inverse_transform_point(&tip);
        let d = self.eroded.distance(&p_b);
        self.distance_now_m = d;
        self.max_pen_m = self.max_pen_m.max(d);
        let on = view.device(self.robot).tool_on;
        if on {
            self.on_ticks += 1;
            self.max_pen_on_m = self.max_pen_on_m.max(d);
            if d > self.pen_tolerance_m {
                self.on_outside_ticks += 1;
            }
        }
        // Near the wall: the tangential part of the velocity sent against the one asked, with
        // respect to the nearest face's true normal.
        if d >= -self.margin_m
            && let TaskState::VirtualWall(s) = view.task_state(self.task)
        {
            let mut cs = Vec::new();
            self.eroded.constraints_into(&p_b, self.margin_m, &mut cs);
            // Along one face only (spec §4.6 (b)): at an edge or a corner a face's tangent is
            // another face's normal.
            if let [c] = cs.as_slice() {
                let n = world_from_bone.rotation * c.normal;
                let tang = |v: &nalgebra::Vector3<f64>| (v - n * v.dot(&n)).norm();
                self.tangential_sent += tang(&s.last_sent).min(tang(&s.last_commanded));
                self.tangential_asked += tang(&s.last_commanded);
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().tasks[self.task.index()].id;
        let mut put = |k: &str, v: f64| {
            out.insert(format!("{id}.{k}"), v);
        };
        let mm = |m: f64| if m.is_finite() { m * 1e3 } else { f64::NAN };
        put("max_penetration_mm", mm(self.max_pen_m));
        put("max_penetration_bur_on_mm", mm(self.max_pen_on_m));
        put("bur_on_outside_ticks", self.on_outside_ticks as f64);
        put("bur_on_s", self.on_ticks as f64 * view.dt_s());
        put("bur_off_events", self.bur_off_events as f64);
        let score = self.bone.and_then(|b| view.bone(b)).map(|voxels| {
            // Voxels are in mm, the plan in m.
            voxels.score(
                |p| self.planned.distance(&(p * 1e-3)) * 1e3,
                self.pen_tolerance_m * 1e3,
            )
        });
        let s = score.unwrap_or_default();
        put("dice", if score.is_some() { s.dice } else { f64::NAN });
        put("removed_voxels", s.removed as f64);
        put("planned_voxels", s.planned as f64);
        put("voxels_outside", s.outside as f64);
        put("max_outside_mm", s.max_outside);
        put(
            "tangential_speed_ratio",
            if self.tangential_asked > 0.0 {
                self.tangential_sent / self.tangential_asked
            } else {
                f64::NAN
            },
        );
        let qp = match view.task_state(self.task) {
            TaskState::VirtualWall(s) => s.qp_updates as f64,
            _ => f64::NAN,
        };
        put("qp_updates", qp);
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = &model.tasks[self.task.index()].id;
        out.push(SeriesSpec {
            entity: format!("metrics/virtual_wall/{id}/distance_mm"),
            names: Vec::new(),
            points: false,
        });
        out.push(SeriesSpec {
            entity: format!("metrics/virtual_wall/{id}/bur_on"),
            names: Vec::new(),
            points: false,
        });
        SeriesSpec::commanded_joints(&model.robots[self.robot.index()], out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.distance_now_m * 1e3);
        out.push(f64::from(u8::from(view.device(self.robot).tool_on)));
        super::sample_commanded_joints(view, self.robot, out);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("bur to the wall (mm), bur on", "metrics/virtual_wall")]
    }
}
