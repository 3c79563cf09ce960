//! The run itself: `run_completed` (1 when the run reached its end, 0 when it stopped).

use crate::engine::Observation;
use crate::model::Model;

use super::{MetricMap, Probe};

/// Reports whether the run completed.
#[derive(Clone, Debug)]
pub struct RunProbe;

impl Probe for RunProbe {
    fn names(&self, _model: &Model, out: &mut Vec<String>) {
        out.push("run_completed".into());
    }

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, _view: &Observation<'_>, completed: bool, out: &mut MetricMap) {
        out.insert("run_completed".into(), if completed { 1.0 } else { 0.0 });
    }
}
