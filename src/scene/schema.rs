//! The scene file as written: plain serde data mirroring the TOML (shared/design.md §5).
//! Units are in the key names where they are not SI. Unknown keys are collected by the
//! loader (serde_ignored) and rejected, so a typo is an error, not a silent default.

use std::fmt;

use serde::de::{self, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

/// Reads `[x, y, z]`: exactly three numbers. serde's `[f64; 3]` takes the first three and
/// accepted `[0.1, 0.1, 0.1, nan, "junk", {a = 1}]`; here any other length, or anything but
/// numbers, is an error naming the key.
fn vec3<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    d.deserialize_seq(Vec3Visitor)
}

fn opt_vec3<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
    vec3(d).map(Some)
}

struct Vec3Visitor;

impl<'de> Visitor<'de> for Vec3Visitor {
    type Value = [f64; 3];

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of 3 numbers [x, y, z]")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 3], A::Error> {
        let mut out = [0.0; 3];
        let (mut n, mut other) = (0usize, None);
        while let Some(e) = seq.next_element::<Element>()? {
            match e {
                Element::Number(x) if n < 3 => out[n] = x,
                Element::Number(_) => {}
                Element::Other(what) => {
                    other.get_or_insert((n, what));
                }
            }
            n += 1;
        }
        if n != 3 {
            return Err(de::Error::custom(format!(
                "expected 3 numbers [x, y, z], found {n} element{}",
                if n == 1 { "" } else { "s" }
            )));
        }
        if let Some((i, what)) = other {
            return Err(de::Error::custom(format!(
                "expected 3 numbers [x, y, z]; element {i} is {what}"
            )));
        }
        Ok(out)
    }
}

/// One element of a `[x, y, z]` array: a number, or what else it is.
enum Element {
    Number(f64),
    Other(&'static str),
}

impl<'de> Deserialize<'de> for Element {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Element;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E>(self, x: f64) -> Result<Element, E> {
                Ok(Element::Number(x))
            }
            fn visit_i64<E>(self, x: i64) -> Result<Element, E> {
                Ok(Element::Number(x as f64))
            }
            fn visit_u64<E>(self, x: u64) -> Result<Element, E> {
                Ok(Element::Number(x as f64))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Element, E> {
                Ok(Element::Other("a boolean"))
            }
            fn visit_str<E>(self, _: &str) -> Result<Element, E> {
                Ok(Element::Other("a string"))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<Element, A::Error> {
                while s.next_element::<IgnoredAny>()?.is_some() {}
                Ok(Element::Other("an array"))
            }
            fn visit_map<A: de::MapAccess<'de>>(self, mut m: A) -> Result<Element, A::Error> {
                while m.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
                Ok(Element::Other("a table"))
            }
        }
        d.deserialize_any(V)
    }
}

/// A whole scene file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct SceneFile {
    /// `[scene]`: name, timing, seed.
    pub scene: SceneSection,
    /// `[[robot]]`: arms from URDF.
    #[serde(default)]
    pub robot: Vec<RobotSection>,
    /// `[[body]]`: tables, boxes, instruments.
    #[serde(default)]
    pub body: Vec<BodySection>,
    /// `[controller]`: the control mode and its plan.
    #[serde(default)]
    pub controller: Option<ControllerSection>,
    /// `[[expect]]`: pass/fail conditions on metrics.
    #[serde(default)]
    pub expect: Vec<ExpectSection>,
}

fn default_physics_hz() -> f64 {
    1000.0
}
fn default_record_hz() -> f64 {
    50.0
}
fn default_true() -> bool {
    true
}
fn default_gravity() -> f64 {
    -9.81
}

/// `[scene]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct SceneSection {
    /// Human-readable name.
    pub name: String,
    /// Simulated time (s); must be a whole number of physics steps.
    pub duration_s: f64,
    /// Physics rate (Hz). Default 1000.
    #[serde(default = "default_physics_hz")]
    pub physics_hz: f64,
    /// The one seed of every random element. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Rate of the recording (Hz), when `--record` is given. Default 50.
    #[serde(default = "default_record_hz")]
    pub record_hz: f64,
    /// Whether a floor plane (z = 0) exists. Default true.
    #[serde(default = "default_true")]
    pub floor: bool,
    /// Gravity along world z (m/s²). Default −9.81.
    #[serde(default = "default_gravity")]
    pub gravity_z_mps2: f64,
}

/// A pose: translation (m) then rotation by roll-pitch-yaw (deg), `R(z,yaw)R(y,pitch)R(x,roll)`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
pub struct PoseSpec {
    /// Position (m). Default origin.
    #[serde(default, deserialize_with = "vec3")]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw (deg). Default zero.
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
}

/// `[[robot]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct RobotSection {
    /// Unique id, used by controllers, metrics and the recording.
    pub id: String,
    /// URDF file, relative to the scene file.
    pub urdf: String,
    /// `world_from_base`. Default identity.
    #[serde(default)]
    pub base: PoseSpec,
    /// Initial joint values (deg; m for prismatic joints). Default all zero.
    #[serde(default)]
    pub initial_q_deg: Option<Vec<f64>>,
    /// Servo model of the joint drives.
    #[serde(default)]
    pub servo: ServoSection,
    /// `flange_from_tool`: the tool frame on the flange (Cartesian control). Default identity.
    #[serde(default)]
    pub tool: PoseSpec,
}

fn default_bandwidth() -> f64 {
    8.0
}
fn default_latency() -> f64 {
    2.0
}

/// `servo = { .. }` of a robot: the position-servo model (see `sim::servo::ServoModel`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct ServoSection {
    /// First-order lag bandwidth (Hz). Default 8.
    #[serde(default = "default_bandwidth")]
    pub bandwidth_hz: f64,
    /// Command latency (ms), rounded up to whole physics steps. Default 2.
    #[serde(default = "default_latency")]
    pub latency_ms: f64,
}

impl Default for ServoSection {
    fn default() -> Self {
        Self {
            bandwidth_hz: default_bandwidth(),
            latency_ms: default_latency(),
        }
    }
}

/// How a body moves.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BodyKindSpec {
    /// Fixed in the room (table, wall).
    Static,
    /// Moved by a scripted `motion`; pushes dynamic bodies, is not pushed.
    Kinematic,
    /// Moved by physics: gravity and contacts (needs `mass_kg`).
    Dynamic,
}

/// Primitive shape kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKindSpec {
    /// Box of full size `size_m`.
    Box,
    /// Sphere of `radius_m`.
    Sphere,
    /// Capsule along local z: `radius_m`, `length_m` of the cylindrical part.
    Capsule,
    /// Cylinder along local z: `radius_m`, `length_m`.
    Cylinder,
}

/// `shape = { kind = "box", size_m = [..] }` and the like.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct ShapeSpec {
    /// Which primitive.
    pub kind: ShapeKindSpec,
    /// Full box size (m), for boxes.
    #[serde(
        default,
        deserialize_with = "opt_vec3",
        skip_serializing_if = "Option::is_none"
    )]
    pub size_m: Option<[f64; 3]>,
    /// Radius (m), for spheres, capsules, cylinders.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// Length along z (m), for capsules (cylindrical part) and cylinders.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
}

fn default_friction() -> f64 {
    0.5
}

/// `[[body]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct BodySection {
    /// Unique id.
    pub id: String,
    /// static, kinematic or dynamic.
    pub kind: BodyKindSpec,
    /// Geometry.
    pub shape: ShapeSpec,
    /// Initial `world_from_body`.
    #[serde(default)]
    pub pose: PoseSpec,
    /// Mass (kg), dynamic bodies only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f64>,
    /// Coulomb friction coefficient. Default 0.5.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Scripted motion, kinematic bodies only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionSpec>,
}

/// Motion kinds of kinematic bodies.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MotionKindSpec {
    /// `pose + axis · amplitude · sin(2π t / period + phase)`.
    Sinusoid,
    /// Piecewise-linear through timed poses (rotation by slerp).
    Waypoints,
}

/// `motion = { .. }` of a kinematic body.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct MotionSpec {
    /// sinusoid or waypoints.
    pub kind: MotionKindSpec,
    /// Sinusoid direction (world, normalised). Sinusoid only.
    #[serde(
        default,
        deserialize_with = "opt_vec3",
        skip_serializing_if = "Option::is_none"
    )]
    pub axis: Option<[f64; 3]>,
    /// Sinusoid amplitude (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_m: Option<f64>,
    /// Sinusoid period (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
    /// Sinusoid phase (deg). Default 0.
    #[serde(default)]
    pub phase_deg: f64,
    /// Waypoints: timed poses (world). Waypoints only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<MotionPoint>>,
    /// Seeded random delay of the whole motion, uniform in [0, jitter_start_s] (s). Default 0.
    #[serde(default)]
    pub jitter_start_s: f64,
    /// Seeded random offset of each waypoint position, uniform in ±jitter_m per axis (m). Default 0.
    #[serde(default)]
    pub jitter_m: f64,
}

/// One timed pose of a waypoint motion.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct MotionPoint {
    /// Time (s) from the start of the run (before jitter).
    pub t_s: f64,
    /// Position (m).
    #[serde(deserialize_with = "vec3")]
    pub xyz_m: [f64; 3],
    /// Orientation (deg). Default zero.
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
}

/// Control modes.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ControlModeSpec {
    /// Timed joint waypoints per robot, cubic interpolation (book Ex. 4.8).
    JointTrajectory,
    /// Timed tool poses for one robot, closed-form IK at every control tick.
    CartesianPath,
    /// Beam targets (point + viewing direction) for a C-arm.
    CarmAim,
}

/// `[controller]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct ControllerSection {
    /// The control mode.
    pub mode: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// `[[controller.trajectory]]`: one joint plan per robot.
    #[serde(default)]
    pub trajectory: Vec<TrajectorySection>,
    /// `[[controller.path]]`: a tool path per robot (cartesian_path mode).
    #[serde(default)]
    pub path: Vec<PathSection>,
    /// `[[controller.aim]]`: beam targets per C-arm (carm_aim mode).
    #[serde(default)]
    pub aim: Vec<AimSection>,
}

/// One robot's tool path.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct PathSection {
    /// Robot id.
    pub robot: String,
    /// Timed tool poses in the world; the path starts at the tool pose of the initial
    /// configuration.
    pub waypoints: Vec<PoseWaypoint>,
}

/// A timed tool pose.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct PoseWaypoint {
    /// Arrival time (s).
    pub t_s: f64,
    /// Tool position in the world (m).
    #[serde(deserialize_with = "vec3")]
    pub xyz_m: [f64; 3],
    /// Tool orientation in the world (deg, roll-pitch-yaw).
    #[serde(deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
    /// Time to stay (s). Default 0.
    #[serde(default)]
    pub hold_s: f64,
}

/// One C-arm's beam targets.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct AimSection {
    /// C-arm id.
    pub robot: String,
    /// Timed targets.
    pub targets: Vec<AimTarget>,
}

/// Aim the beam through `point_m` along `direction` (source → detector) by `t_s`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct AimTarget {
    /// Arrival time (s).
    pub t_s: f64,
    /// The target point in the world (m); the beam centre O5 is placed on it.
    #[serde(deserialize_with = "vec3")]
    pub point_m: [f64; 3],
    /// Beam direction in the world (normalised).
    #[serde(deserialize_with = "vec3")]
    pub direction: [f64; 3],
    /// Time to stay (s); the beam-axis distance is measured at its end. Default 0.5.
    #[serde(default = "default_aim_hold")]
    pub hold_s: f64,
}

fn default_aim_hold() -> f64 {
    0.5
}

/// One robot's joint plan.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct TrajectorySection {
    /// Robot id.
    pub robot: String,
    /// Timed joint waypoints.
    pub waypoints: Vec<WaypointSpec>,
}

/// A timed joint waypoint.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct WaypointSpec {
    /// Arrival time (s).
    pub t_s: f64,
    /// Joint values (deg; m for prismatic joints).
    pub q_deg: Vec<f64>,
    /// Time to stay at the waypoint (s). With hold_s > 0 the arm stops here, and its settled
    /// joint error is measured at the end of the hold. Default 0 (pass through).
    #[serde(default)]
    pub hold_s: f64,
}

/// `[[expect]]`: `min ≤ metric ≤ max`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct ExpectSection {
    /// Metric name as listed in the report.
    pub metric: String,
    /// Lower bound (inclusive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// Upper bound (inclusive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}
