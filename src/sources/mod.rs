//! Motion sources (design.md §2.1): what moves the room by script rather than by control or
//! physics. Each kind poses its kinematic bodies for the next tick through
//! [`MotionSource::advance`]; the engine calls them first in every step. Kinds: scripted
//! bodies (sinusoids and waypoints of `[[body]] motion`) and the phantom patient
//! ([`patient`]).

pub mod patient;
pub mod patient_ct;

use nalgebra::Isometry3;

use crate::ids::BodyId;
use crate::room::body::{BodyKind, BodyModel};

use patient::PatientModel;

/// What the motion sources move: the room's bodies and the patient.
#[derive(Clone, Copy)]
pub struct Moved<'a> {
    /// The scene's bodies.
    pub bodies: &'a [BodyModel],
    /// The phantom patient, if the scene has one.
    pub patient: Option<&'a PatientModel>,
}

/// The contract of a motion source: the poses of its bodies at time `t_next`.
pub trait MotionSource {
    /// Calls `pose(body, world_from_body)` for each body it moves, for time `t_next` (s).
    fn advance(&self, room: Moved<'_>, t_next: f64, pose: &mut dyn FnMut(BodyId, &Isometry3<f64>));
}

/// The kinds of motion source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceKind {
    /// Every scripted kinematic `[[body]]`.
    Scripted,
    /// The phantom patient (`Model::patient`).
    Patient,
}

impl MotionSource for SourceKind {
    fn advance(&self, room: Moved<'_>, t_next: f64, pose: &mut dyn FnMut(BodyId, &Isometry3<f64>)) {
        match self {
            SourceKind::Scripted => {
                for (i, b) in room.bodies.iter().enumerate() {
                    if let BodyKind::Kinematic(_) = &b.kind {
                        pose(BodyId::from_index(i), &b.pose_at(room.bodies, t_next));
                    }
                }
            }
            SourceKind::Patient => {
                if let Some(p) = room.patient {
                    p.pose_bodies(t_next, pose);
                }
            }
        }
    }
}
