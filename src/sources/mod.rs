//! Motion sources (design.md §2.1): what moves the room by script rather than by control or
//! physics. Each kind poses its kinematic bodies for the next tick through
//! [`MotionSource::advance`]; the engine calls them first in every step. Kinds: scripted
//! bodies (sinusoids and waypoints of `[[body]] motion`) and the phantom patient
//! ([`patient`]).

pub mod hand;
pub mod patient;
pub mod patient_ct;

use nalgebra::Isometry3;

use crate::ids::BodyId;
use crate::inputs::InputValue;
use crate::room::body::{BodyKind, BodyModel};
use crate::room::robot::RobotModel;

use hand::{HandModel, HandState};
use patient::PatientModel;

/// What the motion sources move and see: the room's bodies and the patient, the hands, and
/// where the robots' links and the bodies are now (a hand feels the handle it pushes and
/// follows the bone it looks at).
#[derive(Clone, Copy)]
pub struct Moved<'a> {
    /// The scene's bodies.
    pub bodies: &'a [BodyModel],
    /// The phantom patient, if the scene has one.
    pub patient: Option<&'a PatientModel>,
    /// The scene's hands.
    pub hands: &'a [HandModel],
    /// The robots.
    pub robots: &'a [RobotModel],
    /// `world_from_link` of every robot's links now.
    pub link_poses: &'a [Vec<Isometry3<f64>>],
    /// Each body's pose now.
    pub body_pose: &'a dyn Fn(BodyId) -> Isometry3<f64>,
}

/// What a source writes: body poses for the next tick, and its input channels for this one.
pub struct Moves<'b> {
    /// `(body, world_from_body)` at the next tick.
    pub poses: &'b mut Vec<(BodyId, Isometry3<f64>)>,
    /// The input channels, by index.
    pub inputs: &'b mut [Option<InputValue>],
}

/// The contract of a motion source: from its state, the poses of its bodies at `t_next` and
/// the values of its inputs at `t_now` (s).
pub trait MotionSource {
    /// Advances the source's state and writes what it moves.
    fn advance(
        &self,
        st: &mut SourceState,
        room: Moved<'_>,
        t_now: f64,
        t_next: f64,
        out: &mut Moves<'_>,
    );
}

/// The kinds of motion source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceKind {
    /// Every scripted kinematic `[[body]]`.
    Scripted,
    /// The phantom patient (`Model::patient`).
    Patient,
    /// The surgeon's hand `Model::hands[k]`.
    Hand(usize),
}

/// The changing state of one source.
#[derive(Clone, Debug, PartialEq)]
pub enum SourceState {
    /// A source without memory (scripted bodies, the patient: functions of time).
    Stateless,
    /// A hand's random stream, tremor and drift.
    Hand(Box<HandState>),
}

impl SourceKind {
    /// The state at tick 0.
    pub fn initial(&self, hands: &[HandModel]) -> SourceState {
        match self {
            SourceKind::Hand(k) => hands.get(*k).map_or(SourceState::Stateless, |h| {
                SourceState::Hand(Box::new(h.initial()))
            }),
            _ => SourceState::Stateless,
        }
    }
}

impl MotionSource for SourceKind {
    fn advance(
        &self,
        st: &mut SourceState,
        room: Moved<'_>,
        t_now: f64,
        t_next: f64,
        out: &mut Moves<'_>,
    ) {
        match self {
            SourceKind::Scripted => {
                for (i, b) in room.bodies.iter().enumerate() {
                    if let BodyKind::Kinematic(_) = &b.kind {
                        out.poses
                            .push((BodyId::from_index(i), b.pose_at(room.bodies, t_next)));
                    }
                }
            }
            SourceKind::Patient => {
                if let Some(p) = room.patient {
                    p.pose_bodies(t_next, &mut |b, pose| out.poses.push((b, *pose)));
                }
            }
            SourceKind::Hand(k) => {
                let (Some(h), SourceState::Hand(hs)) = (room.hands.get(*k), st) else {
                    return;
                };
                let frame = h.frame.map_or(Isometry3::identity(), room.body_pose);
                let handle = match &h.role {
                    hand::HandRole::Pushes { robot, .. } => {
                        let r = &room.robots[robot.index()];
                        room.link_poses[robot.index()]
                            .get(r.description.flange)
                            .map(|f| (f * r.flange_from_tool).translation.vector.into())
                    }
                    hand::HandRole::Holds { .. } => None,
                };
                let v = h.value(hs, t_now, &frame, handle);
                if let Some(slot) = out.inputs.get_mut(h.channel) {
                    *slot = Some(v);
                }
                if let Some((ch, pressed)) = h.clutch_pressed(t_now)
                    && let Some(slot) = out.inputs.get_mut(ch)
                {
                    *slot = Some(InputValue::Switch(pressed));
                }
            }
        }
    }
}
