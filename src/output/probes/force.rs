//! The forces of a room you can touch, for the recording's plots (no metrics: the wall and
//! console probes judge them): per force/torque sensor, what it delivered (its force's size,
//! the tool's weight included, noise and latency as it reads) against the truth at its robot's
//! tool, the contact with tissue or bone (`F = max(0, k d + b ḋ)`) and the hand's push.

use crate::engine::Observation;
use crate::ids::{RobotId, SensorId};
use crate::model::Model;
use crate::sensors::{Reading, SensorKind};

use super::{MetricMap, Probe, SeriesSpec};

/// Plots the forces at each force/torque sensor's robot.
#[derive(Clone, Debug)]
pub struct ForceProbe {
    sensors: Vec<(SensorId, RobotId)>,
}

impl ForceProbe {
    /// For the model's force/torque sensors; None without one.
    pub fn new(model: &Model) -> Option<Self> {
        let sensors: Vec<(SensorId, RobotId)> = model
            .sensors
            .iter()
            .enumerate()
            .filter_map(|(k, s)| match &s.kind {
                SensorKind::ForceTorque(f) => Some((SensorId::from_index(k), f.robot)),
                _ => None,
            })
            .collect();
        (!sensors.is_empty()).then_some(Self { sensors })
    }
}

impl Probe for ForceProbe {
    fn names(&self, _model: &Model, _out: &mut Vec<String>) {}

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, _view: &Observation<'_>, _completed: bool, _out: &mut MetricMap) {}

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        for (s, _) in &self.sensors {
            let id = &model.sensors[s.index()].id;
            for leaf in ["reading_n", "contact_n", "hand_push_n"] {
                out.push(format!("metrics/forces/{id}/{leaf}").into());
            }
        }
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        for (s, robot) in &self.sensors {
            let reading = match view.delivered(*s).map(|d| &d.value) {
                Some(Reading::Wrench(w)) => w.force.norm(),
                _ => f64::NAN,
            };
            let load = view.load(*robot);
            out.extend([reading, load.contact_force().norm(), load.hand_force.norm()]);
        }
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[(
            "forces (N): F/T reading (with the tool's weight), true contact, hand's push; rendered at the master",
            "metrics/forces",
        )]
    }
}
