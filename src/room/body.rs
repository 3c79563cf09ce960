//! The bodies of the room (tables, instruments, boxes, the patient's structures): their
//! geometry, how each moves, and where it starts. Below the families: motion sources read
//! them, the model holds them.

use nalgebra::{Isometry3, Translation3, Unit, Vector3};

use crate::sim::shape::Shape;

/// How a body moves.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyKind {
    /// Fixed.
    Static,
    /// Moved by physics.
    Dynamic {
        /// Mass (kg).
        mass_kg: f64,
    },
    /// Moved by a script.
    Kinematic(BodyMotion),
    /// A structure of the phantom patient (kinematic, posed by the patient source);
    /// `world_from_body` is its pose at t = 0.
    Patient {
        /// Index into the patient's structures.
        structure: usize,
    },
}

impl BodyKind {
    /// The kind as `validate` describes it, in words and SI units.
    pub fn describe(&self) -> String {
        use crate::bounds::fmt_num;
        match self {
            BodyKind::Static => "static".into(),
            BodyKind::Dynamic { mass_kg } => format!("dynamic, {} kg", fmt_num(*mass_kg)),
            BodyKind::Kinematic(BodyMotion::Still) => "kinematic, still".into(),
            BodyKind::Kinematic(BodyMotion::Sinusoid {
                axis,
                amplitude_m,
                period_s,
                ..
            }) => format!(
                "kinematic, a sinusoid of {} mm along ({:.3}, {:.3}, {:.3}) every {} s",
                fmt_num(amplitude_m * 1e3),
                axis.x,
                axis.y,
                axis.z,
                fmt_num(*period_s)
            ),
            BodyKind::Kinematic(BodyMotion::Waypoints { points }) => format!(
                "kinematic, {} waypoints from {} s to {} s",
                points.len(),
                fmt_num(points.first().map_or(0.0, |p| p.0)),
                fmt_num(points.last().map_or(0.0, |p| p.0))
            ),
            BodyKind::Patient { structure } => format!("the patient's structure {structure}"),
        }
    }
}

/// A scripted motion of a kinematic body.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyMotion {
    /// Stays at its initial pose.
    Still,
    /// `initial pose + axis · amplitude · sin(2π t / period + phase)`.
    Sinusoid {
        /// Direction (world).
        axis: Unit<Vector3<f64>>,
        /// Amplitude (m).
        amplitude_m: f64,
        /// Period (s).
        period_s: f64,
        /// Phase (rad).
        phase_rad: f64,
    },
    /// Linear in position, slerp in rotation, between timed poses; holds before the first
    /// and after the last. Times already include the seeded start delay, positions the
    /// seeded offsets.
    Waypoints {
        /// (time s, world_from_body).
        points: Vec<(f64, Isometry3<f64>)>,
    },
}

impl BodyMotion {
    /// `world_from_body` at time `t_s`, for a body that starts at `initial`.
    pub fn pose_at(&self, initial: &Isometry3<f64>, t_s: f64) -> Isometry3<f64> {
        match self {
            BodyMotion::Still => *initial,
            BodyMotion::Sinusoid {
                axis,
                amplitude_m,
                period_s,
                phase_rad,
            } => {
                let s = (std::f64::consts::TAU * t_s / period_s + phase_rad).sin();
                Translation3::from(axis.into_inner() * (amplitude_m * s)) * initial
            }
            BodyMotion::Waypoints { points } => {
                let Some(first) = points.first() else {
                    return *initial;
                };
                if t_s <= first.0 {
                    return first.1;
                }
                let i = points.partition_point(|p| p.0 <= t_s);
                if i >= points.len() {
                    return points[points.len() - 1].1;
                }
                let (t0, p0) = points[i - 1];
                let (t1, p1) = points[i];
                p0.lerp_slerp(&p1, (t_s - t0) / (t1 - t0))
            }
        }
    }
}

/// A body in the room.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// Scene id.
    pub id: String,
    /// Geometry (body frame = shape frame).
    pub shape: Shape,
    /// Initial `world_from_body`.
    pub world_from_body: Isometry3<f64>,
    /// Static, dynamic or kinematic.
    pub kind: BodyKind,
    /// Coulomb friction.
    pub friction: f64,
}

impl BodyModel {
    /// `world_from_body` at tick 0 (a scripted body's pose at t = 0).
    pub fn start_pose(&self) -> Isometry3<f64> {
        match &self.kind {
            BodyKind::Kinematic(m) => m.pose_at(&self.world_from_body, 0.0),
            _ => self.world_from_body,
        }
    }
}
