//! One robot: the length of its flange path, the ticks its drive saturated, and its contact
//! episodes with bodies or the floor.

use nalgebra::Point3;

use crate::engine::Observation;
use crate::events::{RunEvent, Touched};
use crate::ids::RobotId;
use crate::model::Model;

use super::{MetricMap, Probe};

/// Measures one robot.
#[derive(Clone, Debug)]
pub struct RobotProbe {
    robot: RobotId,
    path_length_m: f64,
    flange_prev: Option<Point3<f64>>,
    contacts: u64,
}

impl RobotProbe {
    /// For `robot`.
    pub fn new(robot: RobotId) -> Self {
        Self {
            robot,
            path_length_m: 0.0,
            flange_prev: None,
            contacts: 0,
        }
    }
}

impl Probe for RobotProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.robots[self.robot.index()].id;
        for m in [
            "flange_path_length_m",
            "saturated_ticks",
            "contacts_robot_body",
        ] {
            out.push(format!("{id}.{m}"));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let flange = Point3::from(view.world_from_flange(self.robot).translation.vector);
        if let Some(prev) = self.flange_prev {
            self.path_length_m += (flange - prev).norm();
        }
        self.flange_prev = Some(flange);
        for e in view.events() {
            if let RunEvent::ContactStarted { robot, other } = e
                && *robot == self.robot
                && !matches!(other, Touched::Robot(_))
            {
                self.contacts += 1;
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().robots[self.robot.index()].id;
        out.insert(format!("{id}.flange_path_length_m"), self.path_length_m);
        out.insert(
            format!("{id}.saturated_ticks"),
            view.drive(self.robot).saturated_ticks as f64,
        );
        out.insert(format!("{id}.contacts_robot_body"), self.contacts as f64);
    }
}
