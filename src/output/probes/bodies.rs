//! Bodies that can move (kinematic and dynamic): how far each ended from where it started.

use crate::engine::Observation;
use crate::ids::BodyId;
use crate::model::{BodyKind, Model};

use super::{MetricMap, Probe};

/// Measures body displacement at the end.
#[derive(Clone, Debug)]
pub struct BodiesProbe;

impl Probe for BodiesProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        for b in &model.bodies {
            if !matches!(b.kind, BodyKind::Static) {
                out.push(format!("{}.displacement_m", b.id));
            }
        }
    }

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        for (i, b) in view.model().bodies.iter().enumerate() {
            if !matches!(b.kind, BodyKind::Static) {
                let now = view.body_pose(BodyId::from_index(i));
                out.insert(
                    format!("{}.displacement_m", b.id),
                    (now.translation.vector
                        - b.start_pose(&view.model().bodies).translation.vector)
                        .norm(),
                );
            }
        }
    }
}
