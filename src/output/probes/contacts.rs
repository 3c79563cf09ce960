//! Contacts: episodes (one per pair each time it starts touching) between robots and bodies
//! or the floor, between robots, per body, and the time any robot touches a body.

use crate::engine::Observation;
use crate::events::{RunEvent, Touched};
use crate::model::Model;
use crate::sim::Entity;

use super::{MetricMap, Probe, SeriesSpec};

/// Counts contact episodes from the engine's contact events.
#[derive(Clone, Debug)]
pub struct ContactsProbe {
    robot_body: u64,
    robot_robot: u64,
    ticks_robot_body: u64,
    per_body: Vec<u64>,
}

impl ContactsProbe {
    /// Zero counts for `model`'s bodies.
    pub fn new(model: &Model) -> Self {
        Self {
            robot_body: 0,
            robot_robot: 0,
            ticks_robot_body: 0,
            per_body: vec![0; model.bodies.len()],
        }
    }

    /// Robot–body (or floor) episodes so far.
    pub fn robot_body(&self) -> u64 {
        self.robot_body
    }
}

impl Probe for ContactsProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        for m in [
            "contacts_robot_body",
            "contacts_robot_robot",
            "contact_time_robot_body_s",
        ] {
            out.push(m.into());
        }
        for b in &model.bodies {
            out.push(format!("{}.robot_contacts", b.id));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        if view
            .contacts()
            .iter()
            .any(|c| !matches!(c.other, Entity::RobotLink { .. }))
        {
            self.ticks_robot_body += 1;
        }
        for e in view.events() {
            if let RunEvent::ContactStarted { other, .. } = e {
                match other {
                    Touched::Body(b) => {
                        self.robot_body += 1;
                        self.per_body[b.index()] += 1;
                    }
                    Touched::Floor => self.robot_body += 1,
                    Touched::Robot(_) => self.robot_robot += 1,
                }
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        out.insert("contacts_robot_body".into(), self.robot_body as f64);
        out.insert("contacts_robot_robot".into(), self.robot_robot as f64);
        out.insert(
            "contact_time_robot_body_s".into(),
            self.ticks_robot_body as f64 * view.dt_s(),
        );
        for (b, n) in view.model().bodies.iter().zip(&self.per_body) {
            out.insert(format!("{}.robot_contacts", b.id), *n as f64);
        }
    }

    fn series(&self, _model: &Model, out: &mut Vec<SeriesSpec>) {
        out.push("metrics/contacts_robot_body".into());
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.robot_body as f64);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Robot–body contacts", "metrics/contacts_robot_body")]
    }
}
