//! A task's stack (style.md §6): how often its correctors moved or halted the plan, how long
//! its safety checks held the device, and, for a tool path corrected from x-ray images of
//! the fiducials, the true error to plan (control spec §4.2: the controller's belief is its
//! own, the metric uses the truth). The truth is the rigid motion of the true fiducials since
//! t = 0 (their common displacement, or Kabsch when they moved apart), applied to the
//! planned pose.

use nalgebra::{Isometry3, Point3};

use crate::control::stack::CorrectorKind;
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, TaskId};
use crate::model::{Model, TaskKind};
use crate::registration::rigid::kabsch;
use crate::sensors::SensorKind;

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Measures one task with correctors or safety checks.
#[derive(Clone, Debug)]
pub struct StackProbe {
    task: TaskId,
    robot: RobotId,
    corrections: u64,
    halted: bool,
    holds: u64,
    held_ticks: u64,
    /// Patient structures of the fiducials the task's imager sees, for the true error.
    fiducials: Vec<usize>,
    fiducials_at_start: Vec<Point3<f64>>,
    fiducials_now: Vec<Point3<f64>>,
    error_now_mm: f64,
    error_max_mm: f64,
    error_sum_sq: f64,
    error_n: u64,
    correction_now_mm: f64,
}

impl StackProbe {
    /// For task `task`; None if it has neither correctors nor safety checks.
    pub fn new(model: &Model, task: TaskId) -> Option<Self> {
        let t = &model.tasks[task.index()];
        if t.correctors.is_empty() && t.safety.is_empty() {
            return None;
        }
        let mut fiducials = Vec::new();
        if matches!(t.kind, TaskKind::Cartesian(_)) && model.patient.is_some() {
            for c in &t.correctors {
                let CorrectorKind::ImageGuided(g) = c else {
                    continue;
                };
                if let SensorKind::Xray(x) = &model.sensors[g.imager.index()].kind {
                    fiducials = x.fiducials.clone();
                }
            }
            if fiducials.len() < 3 {
                fiducials.clear();
            }
        }
        Some(Self {
            task,
            robot: t.device,
            corrections: 0,
            halted: false,
            holds: 0,
            held_ticks: 0,
            fiducials,
            fiducials_at_start: Vec::new(),
            fiducials_now: Vec::new(),
            error_now_mm: f64::NAN,
            error_max_mm: 0.0,
            error_sum_sq: 0.0,
            error_n: 0,
            correction_now_mm: 0.0,
        })
    }

    fn measures_error(&self) -> bool {
        !self.fiducials.is_empty()
    }

    fn prefix(&self, model: &Model) -> String {
        model.tasks[self.task.index()].id.clone()
    }
}

impl Probe for StackProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = self.prefix(model);
        let t = &model.tasks[self.task.index()];
        if !t.correctors.is_empty() {
            out.push(format!("{id}.corrections"));
            out.push(format!("{id}.plan_halted"));
        }
        if !t.safety.is_empty() {
            out.push(format!("{id}.safety_holds"));
            out.push(format!("{id}.held_s"));
        }
        if self.measures_error() {
            for m in [
                "target_error_max_mm",
                "target_error_rms_mm",
                "target_error_final_mm",
            ] {
                out.push(format!("{id}.{m}"));
            }
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        for e in view.events() {
            match e {
                RunEvent::PlanCorrected { task, .. } if *task == self.task => self.corrections += 1,
                RunEvent::PlanHalted { task, .. } if *task == self.task => self.halted = true,
                RunEvent::SafetyHold { task, .. } if *task == self.task => self.holds += 1,
                _ => {}
            }
        }
        if view.task_held(self.task) {
            self.held_ticks += 1;
        }
        let correction = view.correction(self.task);
        // A plan on CT slices is placed in the room by its registration, not corrected:
        // the placement (a metre from the image's origin) is no correction to plot.
        let placed = view.model().tasks[self.task.index()]
            .correctors
            .iter()
            .any(|c| {
                matches!(
                    c,
                    crate::control::stack::CorrectorKind::FrameRegistration(_)
                )
            });
        self.correction_now_mm = if placed {
            f64::NAN
        } else {
            correction.world_from_plan.translation.vector.norm() * 1e3
        };
        if !self.measures_error() {
            return;
        }
        let model = view.model();
        let (Some(p), TaskKind::Cartesian(_)) =
            (&model.patient, &model.tasks[self.task.index()].kind)
        else {
            return;
        };
        let t = view.t_s();
        // Reused every tick: no allocation in the loop.
        let mut now = std::mem::take(&mut self.fiducials_now);
        now.clear();
        now.extend(self.fiducials.iter().map(|&i| p.world_point(i, t)));
        if self.fiducials_at_start.is_empty() {
            self.fiducials_at_start = now.clone();
        }
        // The set moved rigidly since t = 0. When every fiducial moved alike (they move with
        // one structure, and the patient translates) that is their common displacement;
        // otherwise the least-squares rigid motion.
        let d0 = now[0] - self.fiducials_at_start[0];
        let translated = now
            .iter()
            .zip(&self.fiducials_at_start)
            .all(|(p, q)| ((p - q) - d0).norm() <= 1e-12);
        let moved = if translated {
            Some(Isometry3::translation(d0.x, d0.y, d0.z))
        } else {
            kabsch(&now, &self.fiducials_at_start)
                .ok()
                .map(|r| r.isometry())
        };
        self.fiducials_now = now;
        let Some(moved) = moved else {
            return;
        };
        let Some((asked, _)) = view.asked_pose(self.task) else {
            return;
        };
        let want = moved * asked;
        let tool = view.world_from_tool(self.robot);
        let e = (tool.translation.vector - want.translation.vector).norm() * 1e3;
        self.error_now_mm = e;
        self.error_max_mm = self.error_max_mm.max(e);
        self.error_sum_sq += e * e;
        self.error_n += 1;
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let id = self.prefix(model);
        let t = &model.tasks[self.task.index()];
        if !t.correctors.is_empty() {
            out.insert(format!("{id}.corrections"), self.corrections as f64);
            out.insert(
                format!("{id}.plan_halted"),
                f64::from(u8::from(self.halted)),
            );
        }
        if !t.safety.is_empty() {
            out.insert(format!("{id}.safety_holds"), self.holds as f64);
            out.insert(format!("{id}.held_s"), self.held_ticks as f64 * view.dt_s());
        }
        if self.measures_error() {
            let measured = self.error_n > 0;
            out.insert(
                format!("{id}.target_error_max_mm"),
                if measured {
                    self.error_max_mm
                } else {
                    f64::NAN
                },
            );
            out.insert(
                format!("{id}.target_error_rms_mm"),
                if measured {
                    rms(self.error_sum_sq, self.error_n)
                } else {
                    f64::NAN
                },
            );
            out.insert(format!("{id}.target_error_final_mm"), self.error_now_mm);
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = self.prefix(model);
        out.push(format!("metrics/stack/{id}/correction_mm").into());
        out.push(format!("metrics/stack/{id}/held").into());
        if self.measures_error() {
            out.push(format!("metrics/stack/{id}/target_error_mm").into());
        }
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.correction_now_mm);
        out.push(f64::from(u8::from(view.task_held(self.task))));
        if self.measures_error() {
            out.push(self.error_now_mm);
        }
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Plan correction and true error (mm)", "metrics/stack")]
    }
}
