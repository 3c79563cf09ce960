//! The scene file as written: plain serde data mirroring the TOML (shared/design.md §5).
//! Units are in the key names where they are not SI. Unknown keys are collected by the
//! loader (serde_ignored) and rejected, so a typo is an error, not a silent default.

use std::fmt;

use serde::de::{self, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use crate::control::stack::{CorrectorKind, SafetyKind};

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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct SceneFile {
    /// `[scene]`: name, timing, seed.
    pub scene: SceneSection,
    /// `[[robot]]`: arms from URDF.
    #[serde(default)]
    pub robot: Vec<RobotSection>,
    /// `[[body]]`: tables, boxes, instruments.
    #[serde(default)]
    pub body: Vec<BodySection>,
    /// `[[task]]`: control tasks, each naming the device it commands.
    #[serde(default)]
    #[schemars(schema_with = "task_schema")]
    pub task: Vec<toml::Value>,
    /// The `[controller]` of scenes before medrob 0.2: rejected with what to write instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(skip)]
    pub controller: Option<toml::Value>,
    /// `[patient]`: the phantom patient, its breathing and shifts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patient: Option<PatientSection>,
    /// `[[tool]]`: tracked marker sets on robots or bodies.
    #[serde(default)]
    pub tool: Vec<ToolSection>,
    /// `[[tracker]]`: optical tracking cameras.
    #[serde(default)]
    pub tracker: Vec<TrackerSection>,
    /// `[[imager]]`: stereo x-ray imagers.
    #[serde(default)]
    pub imager: Vec<ImagerSection>,
    /// `[[calibration]]`: calibrations run in the room (a pointer's pivot calibration).
    #[serde(default)]
    pub calibration: Vec<CalibrationSection>,
    /// `[[digitise]]`: a tracked pointer digitising landmarks and surfaces on a body.
    #[serde(default)]
    pub digitise: Vec<DigitiseSection>,
    /// `[[hand]]`: the surgeon's hands: each holds a master's handle or pushes a robot's.
    #[serde(default)]
    pub hand: Vec<HandSection>,
    /// `[[force_sensor]]`: force/torque sensors between a robot's flange and its tool.
    #[serde(default)]
    pub force_sensor: Vec<ForceSensorSection>,
    /// `[[expect]]`: pass/fail conditions on metrics.
    #[serde(default)]
    pub expect: Vec<ExpectSection>,
    /// `[plan]`: radiosurgery inverse planning (`medrob plan`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<PlanSection>,
}

/// `[[hand]]`: the surgeon's hand (book §9.1), a seeded motion source writing an input.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HandSection {
    /// Unique id: its input channel's (and `<id>.clutch` for its pedal).
    pub id: String,
    /// A robot whose tool the hand holds (a master arm): the robot follows the hand's pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub holds: Option<String>,
    /// A robot whose handle (tool point) the hand pushes: the channel carries the force.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pushes: Option<String>,
    /// Pushing hands: the arm's stiffness pulling the handle to the intended point (N/mm).
    /// Default 0.5.
    #[serde(default = "default_hand_stiffness")]
    pub stiffness_n_per_mm: f64,
    /// Pushing hands: a constant push (N, in the path's axes), e.g. outward. Default none.
    #[serde(default, deserialize_with = "vec3")]
    pub push_n: [f64; 3],
    /// Holding hands: the hand's orientation (roll, pitch, yaw, deg, in the frame). Default
    /// zero.
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
    /// The `[[body]]` whose frame the intended motion is in (the surgeon follows a moving
    /// bone). Default the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    /// Where the intended motion's axes sit in the frame (`frame_from_path`). Default
    /// identity.
    #[serde(default)]
    pub path_pose: PoseSpec,
    /// When it starts moving (s). Default 0.
    #[serde(default)]
    pub start_s: f64,
    /// Where it means to be.
    pub intended: IntendedSpec,
    /// Physiological tremor. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tremor: Option<TremorSection>,
    /// Drift: an Ornstein–Uhlenbeck walk. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift: Option<DriftSection>,
    /// White noise on the position (mm). Default 0.
    #[serde(default)]
    pub noise_mm: f64,
    /// Windows `[from_s, to_s]` in which its clutch pedal is pressed (channel
    /// `<id>.clutch`). Default: no pedal.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clutch_s: Vec<[f64; 2]>,
}

fn default_hand_stiffness() -> f64 {
    0.5
}

/// `intended = { still_mm | circle | path | raster }` of a `[[hand]]` (mm, in its frame).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum IntendedSpec {
    /// Held still at a point (mm).
    StillMm(Xyz),
    /// A circle.
    Circle {
        /// Centre (mm).
        centre_mm: Xyz,
        /// Radius (mm).
        radius_mm: f64,
        /// Revolutions per second.
        hz: f64,
        /// Its plane's orientation (its z is the normal; deg). Default: the xy plane.
        #[serde(default, deserialize_with = "vec3")]
        rpy_deg: [f64; 3],
    },
    /// Through points at a constant speed.
    Path {
        /// The points (mm).
        points_mm: Vec<Xyz>,
        /// Speed (mm/s).
        speed_mm_s: f64,
    },
    /// A raster sweep: rows along x, back and forth, `step_mm` apart across y, one layer at
    /// each depth (along −z).
    Raster {
        /// The first row's start (mm).
        corner_mm: Xyz,
        /// Row length and the span across rows (mm).
        size_mm: [f64; 2],
        /// Distance between rows (mm).
        step_mm: f64,
        /// The layers' depths below the corner (mm).
        depths_mm: Vec<f64>,
        /// Speed (mm/s).
        speed_mm_s: f64,
    },
}

/// `tremor = { amplitude_mm, band_hz, components }` of a `[[hand]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TremorSection {
    /// Amplitude of each component (mm). Default 0.1 (spec §3.2 [X]).
    #[serde(default = "default_tremor_mm")]
    pub amplitude_mm: f64,
    /// The band its frequencies are drawn from (Hz). Default 8–12.
    #[serde(default = "default_tremor_band")]
    pub band_hz: [f64; 2],
    /// Sinusoids. Default 1.
    #[serde(default = "default_one_count")]
    pub components: usize,
    /// One direction for every component (frame axes). Default: a random one each.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "opt_vec3"
    )]
    pub direction: Option<[f64; 3]>,
}

fn default_tremor_mm() -> f64 {
    0.1
}
fn default_tremor_band() -> [f64; 2] {
    [8.0, 12.0]
}
fn default_one_count() -> usize {
    1
}

/// `drift = { sigma_mm_per_sqrt_s, correction_s }` of a `[[hand]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DriftSection {
    /// The walk's spread (mm/√s).
    pub sigma_mm_per_sqrt_s: f64,
    /// How long the surgeon takes to correct it (s). Default 2.
    #[serde(default = "default_drift_tau")]
    pub correction_s: f64,
}

fn default_drift_tau() -> f64 {
    2.0
}

/// `[[force_sensor]]`: a force/torque sensor between a robot's flange and its tool.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ForceSensorSection {
    /// Unique id.
    pub id: String,
    /// The robot it is mounted on.
    pub robot: String,
    /// Sample rate (Hz). Default 1000.
    #[serde(default = "default_ft_hz")]
    pub rate_hz: f64,
    /// Measurement to delivery (ms). Default 1.
    #[serde(default = "default_one_f")]
    pub latency_ms: f64,
    /// Force noise σ per axis (N). Default 0.05.
    #[serde(default = "default_ft_noise")]
    pub noise_n: f64,
    /// Moment noise σ per axis (N·m). Default 0.002.
    #[serde(default = "default_ft_noise_nm")]
    pub noise_nm: f64,
    /// The tool's mass beyond it (kg). Default 0.
    #[serde(default)]
    pub payload_kg: f64,
    /// The tool's centre of mass in the flange frame (mm). Default the flange.
    #[serde(default, deserialize_with = "vec3")]
    pub payload_centre_mm: [f64; 3],
}

fn default_ft_hz() -> f64 {
    1000.0
}
fn default_one_f() -> f64 {
    1.0
}
fn default_ft_noise() -> f64 {
    0.05
}
fn default_ft_noise_nm() -> f64 {
    0.002
}

/// `effector = { bur_radius_mm } | { probe_radius_mm }` of a `[[robot]]`: what its tool does.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum EffectorSpec {
    /// A spherical bur: removes the bone of a removable body while on.
    BurRadiusMm(f64),
    /// A probe tip: feels the tissue it presses into.
    ProbeRadiusMm(f64),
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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
    /// rapier's length unit (m), which scales its contact tolerances: 1 (default) for a room
    /// of metre-sized objects, 0.01 where contacts matter at the millimetre.
    #[serde(default = "default_length_unit")]
    pub length_unit_m: f64,
}

fn default_length_unit() -> f64 {
    1.0
}

/// A pose: translation (m) then rotation by roll-pitch-yaw (deg), `R(z,yaw)R(y,pitch)R(x,roll)`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default, schemars::JsonSchema)]
pub struct PoseSpec {
    /// Position (m). Default origin.
    #[serde(default, deserialize_with = "vec3")]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw (deg). Default zero.
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
}

/// `[[robot]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
    /// An instrument on the flange (a drill guide, a needle holder) that x-rays and CT
    /// slices see and the recording draws. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instrument: Option<InstrumentSection>,
    /// What its tool does: a bur (cuts a removable bone while on) or a probe (feels the
    /// tissue it presses). Its tip is a sphere at the tool point. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effector: Option<EffectorSpec>,
}

/// `instrument = { shape, pose, radiopaque }` of a `[[robot]]`: a solid carried by its flange.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InstrumentSection {
    /// Its geometry (a cylinder or capsule along its z, a box, a sphere).
    pub shape: ShapeSpec,
    /// `flange_from_instrument`. Default identity.
    #[serde(default)]
    pub pose: PoseSpec,
    /// What x-rays see it as. Default metal.
    #[serde(default = "default_metal")]
    pub radiopaque: RadiopaqueSpec,
}

fn default_metal() -> RadiopaqueSpec {
    RadiopaqueSpec::Metal
}

fn default_bandwidth() -> f64 {
    8.0
}
fn default_latency() -> f64 {
    2.0
}

/// `servo = { .. }` of a robot: the position-servo model (see `sim::servo::ServoModel`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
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
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
    /// The body is metal: it distorts a magnetic tracker's field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metal: Option<MetalSection>,
    /// The body has a CT (a procedural phantom in the body's frame): what navigation
    /// registers it on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ct: Option<BodyCtSection>,
    /// What x-rays see of a body without a CT: its shape, made of this (a frame's rods are
    /// `metal`, a bone model `bone`). Default: x-rays pass through it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radiopaque: Option<RadiopaqueSpec>,
    /// How far from where the body truly starts the plan assumes it (its CT, and waypoints
    /// in its frame): the patient's set-up error, which a registration must find. Default
    /// none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setup_error: Option<SetupErrorSection>,
    /// A stereotaxic frame screwed to the body (its skull): the N-localizer's rods show in
    /// the room's images, and its base is clamped where the body starts, with a
    /// frame-contact sensor `<id>.frame_contact`. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stereotaxic_frame: Option<StereotaxicFrameSection>,
    /// Metal spheres fixed in the body (a C-arm calibration phantom's, spec §2.6): x-rays
    /// and CT slices see them. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xray_spheres: Option<XraySpheresSection>,
    /// How the body resists a tool tip pressed into it (soft tissue): the contact force is
    /// `k d + b ḋ` along its normal. Default: tools pass through it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<StiffnessSection>,
    /// Part of the body is bone a bur can remove: voxels of `spacing_mm` over the box
    /// `centre_mm ± half_mm` (body frame), bone where the body's shape is. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub removable: Option<RemovableSection>,
}

/// `removable = { centre_mm, half_mm, spacing_mm }` of a `[[body]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RemovableSection {
    /// Centre of the voxel box (mm, body frame).
    pub centre_mm: Xyz,
    /// Its half extents (mm).
    pub half_mm: Xyz,
    /// Voxel size (mm). Default 0.5.
    #[serde(default = "default_half")]
    pub spacing_mm: f64,
}

/// `stiffness = { n_per_mm, damping_ns_per_mm }` of a `[[body]]`.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StiffnessSection {
    /// k (N/mm).
    pub n_per_mm: f64,
    /// b (N·s/mm). Default 0.
    #[serde(default)]
    pub damping_ns_per_mm: f64,
}

/// `xray_spheres = { centres_mm, radius_mm }` of a `[[body]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct XraySpheresSection {
    /// Their centres in the body frame (mm).
    pub centres_mm: Vec<Xyz>,
    /// Their radius (mm). Default 2.
    #[serde(default = "default_sphere_radius_mm")]
    pub radius_mm: f64,
}

fn default_sphere_radius_mm() -> f64 {
    2.0
}

/// `stereotaxic_frame = { … }` of a `[[body]]` (book §1.1.3; spec registration.md §9.2):
/// the Leksell-like localizer box of the spec (three N's, L = W = 120 mm, faces at
/// x = ∓100 mm and y = +120 mm, z from 0 to 120 mm).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StereotaxicFrameSection {
    /// `body_from_frame`: the frame's origin (its base's centroid) and axes (z along the
    /// rods) in the body's frame. Default the body's frame.
    #[serde(default)]
    pub pose: PoseSpec,
    /// The rods' radius (mm). Default 1.5.
    #[serde(default = "default_rod_radius_mm")]
    pub rod_radius_mm: f64,
    /// The frame-contact sensor's rate (Hz). Default 1000.
    #[serde(default = "default_contact_rate_hz")]
    pub contact_rate_hz: f64,
    /// Its noise σ per axis (mm). Default 0.01.
    #[serde(default = "default_contact_noise_mm")]
    pub contact_noise_mm: f64,
}

fn default_rod_radius_mm() -> f64 {
    1.5
}

fn default_contact_rate_hz() -> f64 {
    1000.0
}

fn default_contact_noise_mm() -> f64 {
    0.01
}

/// `setup_error = { xyz_mm, rpy_deg }` of a `[[body]]`: the planned pose is the body's start
/// pose moved by this, in the body's frame.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SetupErrorSection {
    /// Translation (mm).
    #[serde(default, deserialize_with = "vec3")]
    pub xyz_mm: [f64; 3],
    /// Rotation (deg, roll–pitch–yaw).
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
}

impl SetupErrorSection {
    /// The error as a pose (m, rad): `T(xyz) · R(rpy)`.
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        crate::math::pose_from_xyz_rpy(
            self.xyz_mm.map(|v| v * 1e-3),
            self.rpy_deg.map(f64::to_radians),
        )
    }
}

/// What a radiopaque body is made of, as x-rays see it.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RadiopaqueSpec {
    /// Metal (rods, instruments): brightest.
    Metal,
    /// Cortical bone.
    Bone,
    /// Soft tissue.
    SoftTissue,
}

impl RadiopaqueSpec {
    /// The tissue it is imaged as.
    pub fn tissue(self) -> crate::imaging::attenuation::Tissue {
        use crate::imaging::attenuation::Tissue;
        match self {
            RadiopaqueSpec::Metal => Tissue::Metal,
            RadiopaqueSpec::Bone => Tissue::Cortical,
            RadiopaqueSpec::SoftTissue => Tissue::SoftTissue,
        }
    }
}

/// The procedural CT phantoms a body may carry.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PhantomSpec {
    /// An adult head: scalp, three-layer skull, brain, a tumour (180 × 220 × 200 mm).
    Head,
    /// A proximal femur in the thigh (160 × 200 × 150 mm).
    Femur,
}

/// `ct = { .. }` of a `[[body]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BodyCtSection {
    /// The phantom, in the body's frame (its origin at the body's origin).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phantom: Option<PhantomSpec>,
    /// Or a CT volume of your own (NIfTI `.nii`/`.nii.gz`, in HU; relative to the scene, or
    /// `shipped:femur_ct`): its world frame (mm) is the body's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nifti: Option<String>,
    /// The phantom's voxel size (mm), 0.5 to 5. Default 1.5.
    #[serde(default = "default_ct_spacing_mm")]
    pub spacing_mm: f64,
}

fn default_ct_spacing_mm() -> f64 {
    1.5
}

/// Motion kinds of kinematic bodies.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotionKindSpec {
    /// `pose + axis · amplitude · sin(2π t / period + phase)`.
    Sinusoid,
    /// Piecewise-linear through timed poses (rotation by slerp).
    Waypoints,
    /// Rotating about a fixed point of the room, as a pointer pivoted in a divot: the tilt
    /// swings round once a `period_s` and rises and falls between 0 and `tilt_deg` every
    /// three periods, with an optional twist about the vertical.
    Pivot,
}

/// `motion = { .. }` of a kinematic body.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
    /// Pivot: the fixed point (world, m) the body turns about. Pivot only.
    #[serde(
        default,
        deserialize_with = "opt_vec3",
        skip_serializing_if = "Option::is_none"
    )]
    pub about_m: Option<[f64; 3]>,
    /// Pivot: the largest tilt from the initial pose (deg, up to 80). Pivot only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt_deg: Option<f64>,
    /// Pivot: the amplitude of the twist about the vertical (deg). Default 0.
    #[serde(default)]
    pub twist_deg: f64,
}

/// One timed pose of a waypoint motion.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ControlModeSpec {
    /// Timed joint waypoints per robot, cubic interpolation (book Ex. 4.8).
    JointTrajectory,
    /// Timed tool poses for one robot, closed-form IK at every control tick.
    CartesianPath,
    /// Beam targets (point + viewing direction) for a C-arm.
    CarmAim,
    /// Mode 4: a bur pushed by the surgeon, held inside a planned region.
    VirtualWall,
    /// Mode 5's master: the hand's motion filtered and published.
    MasterConsole,
    /// Mode 5's replicator.
    Replication,
}

/// A `[[task]]` entry by its executor: the device it commands, its rate and its plan.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskSection {
    /// `executor = "joint_trajectory"`.
    Joint(JointTaskSection),
    /// `executor = "cartesian_path"`.
    Path(PathTaskSection),
    /// `executor = "carm_aim"`.
    Aim(AimTaskSection),
    /// `executor = "virtual_wall"`.
    Wall(WallTaskSection),
    /// `executor = "master_console"`.
    Console(ConsoleTaskSection),
    /// `executor = "replication"`.
    Replication(ReplicationTaskSection),
}

impl TaskSection {
    /// The device's id.
    pub fn device(&self) -> &str {
        match self {
            TaskSection::Joint(t) => &t.device,
            TaskSection::Path(t) => &t.device,
            TaskSection::Aim(t) => &t.device,
            TaskSection::Wall(t) => &t.device,
            TaskSection::Console(t) => &t.device,
            TaskSection::Replication(t) => &t.device,
        }
    }

    /// The task's rate, if given.
    pub fn rate_hz(&self) -> Option<f64> {
        match self {
            TaskSection::Joint(t) => t.rate_hz,
            TaskSection::Path(t) => t.rate_hz,
            TaskSection::Aim(t) => t.rate_hz,
            TaskSection::Wall(t) => t.rate_hz,
            TaskSection::Console(t) => t.rate_hz,
            TaskSection::Replication(t) => t.rate_hz,
        }
    }
}

/// The stack keys of a `[[task]]` of any executor (style.md §6): its correctors (run before
/// the executor, in order), its safety checks (run after it), and their parameter tables.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StackSection {
    /// Corrector kinds ([`CorrectorKind::NAMES`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correctors: Vec<String>,
    /// Safety kinds ([`SafetyKind::NAMES`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub safety: Vec<String>,
    /// `[task.image_guided]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_guided: Option<ImageGuidedSection>,
    /// `[task.hold_when_stale]`: parameters of that safety check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_when_stale: Option<HoldWhenStaleSection>,
    /// `[task.motion_compensation]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion_compensation: Option<MotionCompensationSection>,
    /// `[task.beam_enable]`: parameters of that safety check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam_enable: Option<BeamEnableSection>,
    /// `[task.point_registration]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_registration: Option<PointRegistrationSection>,
    /// `[task.follow_reference]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub follow_reference: Option<FollowReferenceSection>,
    /// `[task.drr_registration]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drr_registration: Option<DrrRegistrationSection>,
    /// `[task.frame_registration]`: parameters of that corrector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_registration: Option<FrameRegistrationSection>,
    /// `[task.fixation_watchdog]`: parameters of that safety check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixation_watchdog: Option<FixationWatchdogSection>,
}

/// `[task.frame_registration]`: mode 1's registration of a plan on CT slices to a
/// stereotaxic frame.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameRegistrationSection {
    /// The `ct_slice` imager whose slices the plan is on; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
    /// The `[[body]]` with the stereotaxic frame; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on: Option<String>,
    /// Pixels above this are rod (HU). Default 1500.
    #[serde(default = "default_rod_threshold_hu")]
    pub threshold_hu: f64,
    /// The parallel-rod check (mm). Default 0.5 (spec §9.3).
    #[serde(default = "default_half")]
    pub tolerance_mm: f64,
}

impl Default for FrameRegistrationSection {
    fn default() -> Self {
        Self {
            imager: None,
            on: None,
            threshold_hu: default_rod_threshold_hu(),
            tolerance_mm: default_half(),
        }
    }
}

fn default_rod_threshold_hu() -> f64 {
    1500.0
}

fn default_half() -> f64 {
    0.5
}

/// `[task.fixation_watchdog]`: holds the device for good once the stereotaxic frame moved.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FixationWatchdogSection {
    /// The `[[body]]` whose frame's contact sensor it reads; default the scene's only frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on: Option<String>,
    /// ε_fix (mm). Default 0.5 (control spec §4.3).
    #[serde(default = "default_half")]
    pub limit_mm: f64,
    /// The oldest reading that vouches for the fixation (ms). Default 20.
    #[serde(default = "default_fixation_age_ms")]
    pub max_age_ms: f64,
}

impl Default for FixationWatchdogSection {
    fn default() -> Self {
        Self {
            on: None,
            limit_mm: default_half(),
            max_age_ms: default_fixation_age_ms(),
        }
    }
}

fn default_fixation_age_ms() -> f64 {
    20.0
}

/// `[task.drr_registration]`: mode 2 on stereo x-rays registered to a body's CT.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DrrRegistrationSection {
    /// The stereo x-ray imager read (it must take images); default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
    /// The `[[body]]` with the CT the plan was made on.
    pub on: String,
    /// The treatment target in the CT (mm): where the deviation is measured. Default the
    /// CT's origin.
    #[serde(default, deserialize_with = "vec3")]
    pub target_mm: [f64; 3],
    /// More points in the CT (mm) where the report gives the registration's error.
    #[serde(default)]
    pub targets_mm: Vec<Xyz>,
    /// ε_t (mm). Default 1.
    #[serde(default = "default_one")]
    pub threshold_mm: f64,
    /// ε_r (deg). Default 1.
    #[serde(default = "default_one")]
    pub threshold_deg: f64,
    /// ε_stop (mm). Default 5.
    #[serde(default = "default_stop_mm")]
    pub stop_mm: f64,
    /// The library's rotations about the isocentre: each of α, β, γ over ± this (deg).
    /// Default 2.
    #[serde(default = "default_library_range_deg")]
    pub library_range_deg: f64,
    /// Their step (deg). Default 1.
    #[serde(default = "default_one")]
    pub library_step_deg: f64,
    /// In-plane shifts searched per library entry (± px). Default 6.
    #[serde(default = "default_search_px")]
    pub search_px: i64,
    /// DRRs the continuous refinement may render per registration; 0 keeps the library's
    /// answer. Default 120.
    #[serde(default = "default_refine_renders")]
    pub refine_renders: usize,
    /// A registration whose DRRs match the images less (the least normalised
    /// cross-correlation over the views) is refused. Default 0.998: at 10⁵ photons per
    /// pixel a right pose matches at 0.9994, a search caught 20° off at 0.994 (the
    /// images are mostly smooth silhouettes); lower it for noisier images.
    #[serde(default = "default_min_similarity")]
    pub min_similarity: f64,
    /// How long one registration takes on the room's computer (s): the plan waits this long
    /// after each acquisition's images arrive. Default 1.
    #[serde(default = "default_one")]
    pub pause_s: f64,
    /// A C-arm registration: the tracker that sees the reference base (required with a
    /// `c_arm` imager).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<String>,
    /// The reference base on the body (a `[[tool]]` the tracker follows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// C-arm: the marker on the C-arm (a `[[tool]]` on its flange that the same tracker
    /// follows, book §1.1.2). Each shot's view is then placed by the tracked marker and its
    /// calibration `^Marker T_S5` (the tool's mount, known as in spec §2.5); without it the
    /// views are where the C-arm's kinematics put them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carm_marker: Option<String>,
    /// C-arm: how far the calibration the registration assumes for `carm_marker` is from
    /// the ring's true mount, `{ xyz_mm, rpy_deg }` (the assumed mount is the true one
    /// times this). Default none: a perfect calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carm_calibration_error: Option<SetupErrorSection>,
    /// C-arm: a `[[calibration]]` of kind `carm_focal` whose focal length places the shots'
    /// sources; the registration waits for it. Default none: the imager's `sid_nominal_m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carm_focal: Option<String>,
    /// C-arm shots registered together. Default 2.
    #[serde(default = "default_shots")]
    pub shots: usize,
    /// C-arm: correct each shot's distortion from its calibration disk before registering
    /// (when the imager models one). Default true.
    #[serde(default = "default_true")]
    pub undistort: bool,
}

fn default_shots() -> usize {
    2
}

fn default_library_range_deg() -> f64 {
    2.0
}

fn default_search_px() -> i64 {
    6
}

fn default_min_similarity() -> f64 {
    0.998
}

fn default_refine_renders() -> usize {
    120
}

/// `[task.point_registration]`: register the plan on a digitiser's points.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointRegistrationSection {
    /// The `[[digitise]]` whose points are registered.
    pub digitiser: String,
    /// A larger landmark FRE (mm) refuses the registration. Default 3.
    #[serde(default = "default_max_fre_mm")]
    pub max_fre_mm: f64,
    /// Surface points before the first ICP. Default 100.
    #[serde(default = "default_min_surface_points")]
    pub min_surface_points: usize,
    /// Refine on the swiped surface points by ICP. Default true.
    #[serde(default = "default_true")]
    pub icp: bool,
    /// Targets in the CT (mm) where the report gives the TRE (not used to register).
    #[serde(default)]
    pub targets_mm: Vec<Xyz>,
    /// An error of the room's calibration of the tracker, as a hand-eye calibration might
    /// leave (mm along x, y, z of the world). Default none.
    #[serde(default, deserialize_with = "vec3")]
    pub tracker_calibration_error_mm: [f64; 3],
    /// The modelled time of each registration (the landmarks', each ICP) on the room's
    /// computer (s): the plan waits that long after each. Default 0.
    #[serde(default)]
    pub pause_s: f64,
}

fn default_max_fre_mm() -> f64 {
    3.0
}

fn default_min_surface_points() -> usize {
    100
}

/// `[task.follow_reference]`: the plan rides on the registered reference base.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FollowReferenceSection {
    /// A larger jump of the plan between two readings (mm) halts it. Default 50.
    #[serde(default = "default_follow_stop_mm")]
    pub stop_mm: f64,
}

fn default_follow_stop_mm() -> f64 {
    50.0
}

impl StackSection {
    /// The keys it takes out of a `[[task]]` table: the two lists, and each corrector's and
    /// safety check's table, keyed by the kind's name (from the kind enums; a test holds
    /// them equal to this struct's fields).
    pub fn keys() -> impl Iterator<Item = &'static str> {
        ["correctors", "safety"]
            .into_iter()
            .chain(CorrectorKind::NAMES)
            .chain(SafetyKind::NAMES)
    }

    /// Whether the scene gave the parameter table of kind `name` (read through the
    /// serialised form, where an absent table is skipped, so no per-kind list is kept).
    pub fn has_table(&self, name: &str) -> bool {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.get(name).map(|t| !t.is_null()))
            .unwrap_or(false)
    }
}

/// Correlation model kinds of `[task.motion_compensation]` (motion spec §3, §9).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CorrelationModelSpec {
    /// M0 two-point.
    TwoPoint,
    /// M0 piecewise-linear.
    PiecewiseLinear,
    /// M1 polynomial of `degree` in the surrogate (plus the velocity linearly, if used).
    Poly,
    /// M1 affine in the features.
    Affine,
    /// M2 two polynomials of `degree` by breathing direction, blended at the ends.
    TwoPoly,
    /// M3 ε-SVR with an RBF kernel on the standardised features.
    Svr,
    /// Double correlation (book §7.4, spec §3.8): the surrogate → the 4D-CT phase (two RBF
    /// SVRs to cos/sin of the phase) → the target marked in that phase, plus the rigid
    /// shift; needs a marker-less imager (`four_d_ct`).
    Double,
}

/// `surrogate` of `[task.motion_compensation]`.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SurrogateSpec {
    /// The coordinate along the markers' principal direction of motion (spec §3.1).
    #[default]
    Principal,
    /// Their whole position (markers on the moving organ: breathing and heartbeat move it
    /// in different directions).
    Position,
}

/// `[task.motion_compensation]`: control mode 3 (control spec §4.5; motion spec §3–4, §9).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionCompensationSection {
    /// The tracker of the chest markers; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<String>,
    /// Surrogate markers (anatomy ids); default every marker the tracker watches.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub markers: Option<Vec<String>>,
    /// The x-ray imager of the fiducials; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
    /// The planned target (world, m): where every beam axis of the plan passes.
    #[serde(deserialize_with = "vec3")]
    pub target_xyz_m: [f64; 3],
    /// Correlation model. Default `poly`.
    #[serde(default = "default_correlation_model")]
    pub model: CorrelationModelSpec,
    /// Polynomial degree of `poly` and `two_poly`. Default 2.
    #[serde(default = "default_degree")]
    pub degree: usize,
    /// Use the surrogate's velocity as a feature (hysteresis). Default true.
    #[serde(default = "default_true")]
    pub velocity: bool,
    /// What the model reads of the markers' mean. Default `principal`.
    #[serde(default)]
    pub surrogate: SurrogateSpec,
    /// Training pairs kept. Default 15 (40 for `svr`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub buffer: Option<usize>,
    /// Pairs before the first model. Default 8.
    #[serde(default = "default_min_pairs")]
    pub min_pairs: usize,
    /// Refit the model at every x-ray. Default true; false freezes the first model.
    #[serde(default = "default_true")]
    pub update: bool,
    /// A model residual above this (mm) marks the model outdated and retrains it from the
    /// new x-rays. Default 3.
    #[serde(default = "default_alarm_mm")]
    pub residual_alarm_mm: f64,
    /// The latency after the control tick (ms) the prediction covers besides the reading's
    /// age; default the drive's: one control period of interpolation, its command latency
    /// and its lag 1/ω.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device_latency_ms: Option<f64>,
    /// SVR: RBF γ, C and ε (mm). Defaults 0.1, 100, 0.1.
    #[serde(default = "default_svr_gamma")]
    pub svr_gamma: f64,
    /// SVR box C.
    #[serde(default = "default_svr_c")]
    pub svr_c: f64,
    /// SVR tube ε (mm).
    #[serde(default = "default_svr_epsilon")]
    pub svr_epsilon_mm: f64,
    /// The predictor over the latency.
    #[serde(default)]
    pub prediction: PredictionSection,
    /// Measure the device latency in the run instead of assuming it (motion spec §1.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_calibration: Option<LatencyCalibrationSection>,
}

/// `latency_calibration = { tool, window_s }`: a tracked tool on the beam device. Once the
/// corrections move the device, the delay between the commanded displacement and the tool's
/// tracked displacement (spec §1.3's shift estimate) replaces `device_latency_ms`, and the
/// predictors restart over the new horizon.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LatencyCalibrationSection {
    /// The tool (a `[[tool]]` id on the task's robot, watched by the surrogate's tracker).
    pub tool: String,
    /// Seconds of corrected motion compared (5–600). Default 20.
    #[serde(default = "default_calibration_window")]
    pub window_s: f64,
}

fn default_calibration_window() -> f64 {
    20.0
}

fn default_correlation_model() -> CorrelationModelSpec {
    CorrelationModelSpec::Poly
}

fn default_degree() -> usize {
    2
}

fn default_alarm_mm() -> f64 {
    3.0
}

fn default_min_pairs() -> usize {
    8
}

fn default_svr_gamma() -> f64 {
    0.1
}

fn default_svr_c() -> f64 {
    100.0
}

fn default_svr_epsilon() -> f64 {
    0.1
}

/// `[task.motion_compensation.prediction]`: the predictor (motion spec §4, defaults §9).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PredictionSection {
    /// `none`, `extrapolate`, `mulin`, `lms`, `nlms`, `wlms`, `fast_lane`, `svr`, `aosvr` or
    /// `wsvr`. Default `wlms`.
    #[serde(default = "default_prediction_method")]
    pub method: crate::motion::predictors::Method,
    /// MULIN order, or the extrapolation's degree.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order: Option<f64>,
    /// MULIN look-back (samples; 0 = the horizon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// Step size or smoothing μ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// LMS / nLMS taps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taps: Option<f64>,
    /// nLMS α.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// wLMS depth J.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levels: Option<f64>,
    /// Training rows: wLMS's M, the SVR predictors' L.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows: Option<f64>,
    /// wLMS ridge λ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// SVR input window s (samples).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<f64>,
    /// SVR input stride τ (samples).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stride: Option<f64>,
    /// SVR box C.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c: Option<f64>,
    /// SVR tube half-width ε (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilon: Option<f64>,
    /// SVR RBF width σ (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// SVRpred batch refit interval (samples).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refit: Option<f64>,
}

impl Default for PredictionSection {
    fn default() -> Self {
        Self {
            method: default_prediction_method(),
            order: None,
            step: None,
            mu: None,
            taps: None,
            alpha: None,
            levels: None,
            rows: None,
            lambda: None,
            window: None,
            stride: None,
            c: None,
            epsilon: None,
            sigma: None,
            refit: None,
        }
    }
}

impl PredictionSection {
    /// The parameters given, by name.
    pub fn given(&self) -> [(&'static str, Option<f64>); 14] {
        [
            ("order", self.order),
            ("step", self.step),
            ("mu", self.mu),
            ("taps", self.taps),
            ("alpha", self.alpha),
            ("levels", self.levels),
            ("rows", self.rows),
            ("lambda", self.lambda),
            ("window", self.window),
            ("stride", self.stride),
            ("c", self.c),
            ("epsilon", self.epsilon),
            ("sigma", self.sigma),
            ("refit", self.refit),
        ]
    }
}

fn default_prediction_method() -> crate::motion::predictors::Method {
    crate::motion::predictors::Method::Wlms
}

/// `[task.beam_enable]`: when a motion-compensated LINAC's beam may be on (control spec
/// §4.5). The surrogate watched is the task's `motion_compensation` one.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BeamEnableSection {
    /// The oldest surrogate reading the beam may rely on (ms). Default 100.
    #[serde(default = "default_beam_age_ms")]
    pub max_age_ms: f64,
    /// ε_model: the largest model residual at an x-ray (mm). Default 2.
    #[serde(default = "default_residual_mm")]
    pub residual_mm: f64,
    /// The oldest x-ray check of the model (s). Default 15 (three 5-s periods).
    #[serde(default = "default_model_age_s")]
    pub model_max_age_s: f64,
    /// The largest distance of the tool, by its encoders, from the pose asked (mm): the
    /// arm has arrived. Default 5.
    #[serde(default = "default_pose_error_mm")]
    pub max_pose_error_mm: f64,
    /// The largest angle of the tool from the pose asked (deg). Default 3.
    #[serde(default = "default_pose_error_deg")]
    pub max_pose_error_deg: f64,
}

fn default_pose_error_mm() -> f64 {
    5.0
}

fn default_pose_error_deg() -> f64 {
    3.0
}

impl Default for BeamEnableSection {
    fn default() -> Self {
        Self {
            max_age_ms: default_beam_age_ms(),
            residual_mm: default_residual_mm(),
            model_max_age_s: default_model_age_s(),
            max_pose_error_mm: default_pose_error_mm(),
            max_pose_error_deg: default_pose_error_deg(),
        }
    }
}

fn default_beam_age_ms() -> f64 {
    100.0
}

fn default_residual_mm() -> f64 {
    2.0
}

fn default_model_age_s() -> f64 {
    15.0
}

/// `[task.image_guided]`: control mode 2 (control spec §4.4).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImageGuidedSection {
    /// The x-ray imager read; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
    /// ε_t (mm): a larger deviation of the fiducials' centroid corrects the plan. Default 1.
    #[serde(default = "default_one")]
    pub threshold_mm: f64,
    /// ε_r (deg): a larger rotation corrects the plan. Default 1.
    #[serde(default = "default_one")]
    pub threshold_deg: f64,
    /// ε_stop (mm): a larger deviation halts the plan. Default 5.
    #[serde(default = "default_stop_mm")]
    pub stop_mm: f64,
    /// Estimate and correct the rotation too (6 DoF); false corrects the translation of
    /// the fiducials' centroid only. Default true.
    #[serde(default = "default_true")]
    pub rotation: bool,
}

fn default_one() -> f64 {
    1.0
}

fn default_stop_mm() -> f64 {
    5.0
}

/// `[task.hold_when_stale]`: hold the device while a tracked tool's measurement is stale.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HoldWhenStaleSection {
    /// The tool watched (a `[[tool]]` id).
    pub tool: String,
    /// The optical tracker; default the scene's only one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<String>,
    /// The oldest measurement (ms) the device may act on. Default 100.
    #[serde(default = "default_max_age_ms")]
    pub max_age_ms: f64,
}

fn default_max_age_ms() -> f64 {
    100.0
}

/// `[[task]] executor = "joint_trajectory"`: timed joint waypoints, cubic interpolation
/// (book Ex. 4.8).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct JointTaskSection {
    /// The robot commanded.
    pub device: String,
    /// `joint_trajectory`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Timed joint waypoints.
    pub waypoints: Vec<WaypointSpec>,
}

/// `[[task]] executor = "cartesian_path"`: timed tool poses, closed-form IK at every
/// control tick.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct PathTaskSection {
    /// The robot commanded.
    pub device: String,
    /// `cartesian_path`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Timed tool poses in the world; the path starts at the tool pose of the initial
    /// configuration.
    pub waypoints: Vec<PoseWaypoint>,
    /// Targets commanded from outside (a navigation system over OpenIGTLink, a log):
    /// once one arrives it takes over from the waypoints. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<PathTargetSpec>,
}

/// `target = { input = "CoilTarget" }` on a `cartesian_path` task.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PathTargetSpec {
    /// The input channel's id: the device name an OpenIGTLink client sends its TRANSFORM or
    /// POINT to, and the `input` of an inputs log.
    pub input: String,
    /// A body whose frame the targets are in (as the scene places it), as a waypoint's
    /// `frame`: the task's correctors move them as they move the waypoints. Default the
    /// world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    /// Top tool speed on the way to a target (mm/s). Default 20.
    #[serde(default = "default_target_speed")]
    pub speed_mm_s: f64,
    /// Top turn rate on the way to a target (deg/s). Default 30.
    #[serde(default = "default_target_turn")]
    pub turn_deg_s: f64,
}

fn default_target_speed() -> f64 {
    20.0
}

fn default_target_turn() -> f64 {
    30.0
}

/// `[[task]] executor = "carm_aim"`: beam targets of a C-arm.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct AimTaskSection {
    /// The C-arm commanded.
    pub device: String,
    /// `carm_aim`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Timed targets.
    pub targets: Vec<AimTarget>,
    /// A `c_arm` imager on this C-arm: one image is acquired at the end of each target's
    /// hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
}

/// `[[task]] executor = "virtual_wall"`: control mode 4.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct WallTaskSection {
    /// The arm holding the bur.
    pub device: String,
    /// `virtual_wall`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// `[task.virtual_wall]`: the plan and the wall's parameters.
    pub virtual_wall: WallSection,
}

/// `[task.virtual_wall]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WallSection {
    /// The `[[body]]` cut: the plan is in its frame (a `removable` bone).
    pub bone: String,
    /// The tracker that follows the bone.
    pub tracker: String,
    /// The `[[tool]]` fixed on the bone (its marker fixture).
    pub fixture: String,
    /// The handle's `[[force_sensor]]`.
    pub force_sensor: String,
    /// The planned cut, in the bone's frame: its pieces' intersection.
    pub region: Vec<RegionPieceSpec>,
    /// Margin m over which the outward push is ramped down (mm). Default 1.
    #[serde(default = "default_one_f")]
    pub margin_mm: f64,
    /// ε_pen: the bur is off beyond this penetration (mm). Default 0.5.
    #[serde(default = "default_pen_mm")]
    pub pen_tolerance_mm: f64,
    /// k_p of the return beyond the wall (1/s). Default 20.
    #[serde(default = "default_k_return")]
    pub k_return_per_s: f64,
    /// K_v: the bur's speed per newton of push (mm/(N·s)). Default 10.
    #[serde(default = "default_kv")]
    pub admittance_mm_per_n_s: f64,
    /// Pushes below this are none (N). Default 0.5.
    #[serde(default = "default_dead_band")]
    pub dead_band_n: f64,
    /// The fastest the bur is moved (mm/s). Default 50.
    #[serde(default = "default_wall_speed")]
    pub max_speed_mm_s: f64,
    /// The oldest measurement of the bone the wall relies on (ms); older, the arm holds and
    /// the bur stops. Default 20.
    #[serde(default = "default_wall_max_age_ms")]
    pub max_age_ms: f64,
    /// The wall is on. Default true (false: the hand moves the bur freely, the bur always
    /// runs).
    #[serde(default = "default_true")]
    pub enabled: bool,
}

fn default_wall_max_age_ms() -> f64 {
    20.0
}

fn default_pen_mm() -> f64 {
    0.5
}
fn default_k_return() -> f64 {
    20.0
}
fn default_kv() -> f64 {
    10.0
}
fn default_dead_band() -> f64 {
    0.5
}
fn default_wall_speed() -> f64 {
    50.0
}

/// `[[task]] executor = "master_console"`: mode 5's master.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ConsoleTaskSection {
    /// The master arm (held by a `[[hand]]`).
    pub device: String,
    /// `master_console`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz): the master's sampling rate f_s. Default 250, or physics_hz if lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// `[task.master_console]`.
    #[serde(default)]
    pub master_console: ConsoleSection,
}

/// The tremor filters of spec §3.2.2.
#[derive(
    Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TremorFilterSpec {
    /// TF-B: the à trous bands (default).
    #[default]
    Bands,
    /// TF-A: regression, predict, threshold.
    Regression,
    /// No filter.
    Off,
}

/// TF-A's regressor.
#[derive(
    Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum RegressorSpec {
    /// A least-squares line in time (the deterministic reference).
    #[default]
    Line,
    /// A least-squares parabola in time.
    Quadratic,
    /// An online ε-SVR with a linear kernel in time (the book's).
    Svr,
}

/// `[task.master_console]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConsoleSection {
    /// The tremor filter. Default `bands`.
    #[serde(default)]
    pub filter: TremorFilterSpec,
    /// TF-B: J, the number of bands. Default 4.
    #[serde(default = "default_levels")]
    pub levels: usize,
    /// TF-B: bands whose −3 dB span reaches this are removed (Hz). Default 8.
    #[serde(default = "default_f_lo")]
    pub f_lo_hz: f64,
    /// TF-B: the bands' gains, W1 first (overrides `f_lo_hz`). Default from `f_lo_hz`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gains: Option<Vec<f64>>,
    /// TF-A: the window (samples). Default 32.
    #[serde(default = "default_window")]
    pub window: usize,
    /// TF-A: δ (mm). Default 0.14.
    #[serde(default = "default_delta_mm")]
    pub delta_mm: f64,
    /// TF-A: the regressor. Default `line`.
    #[serde(default)]
    pub regressor: RegressorSpec,
    /// δ_safe (mm): the filtered position stays this close to the raw one. Default 0.5.
    #[serde(default = "default_pen_mm")]
    pub delta_safe_mm: f64,
    /// The clutch pedal: a `[[hand]]`'s `<id>.clutch` input. Default: always engaged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clutch: Option<String>,
    /// Force feedback from the replicator's tool. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<FeedbackSection>,
    /// Hold the master's own weight (gravity compensation). Default true.
    #[serde(default = "default_true")]
    pub gravity_compensation: bool,
    /// R_map (deg), as the replicator's. Default identity.
    #[serde(default, deserialize_with = "vec3")]
    pub map_rpy_deg: [f64; 3],
}

impl Default for ConsoleSection {
    fn default() -> Self {
        Self {
            filter: TremorFilterSpec::Bands,
            levels: default_levels(),
            f_lo_hz: default_f_lo(),
            gains: None,
            window: default_window(),
            delta_mm: default_delta_mm(),
            regressor: RegressorSpec::Line,
            delta_safe_mm: default_pen_mm(),
            clutch: None,
            feedback: None,
            gravity_compensation: true,
            map_rpy_deg: [0.0; 3],
        }
    }
}

fn default_levels() -> usize {
    4
}
fn default_f_lo() -> f64 {
    8.0
}
fn default_window() -> usize {
    32
}
fn default_delta_mm() -> f64 {
    0.14
}

/// `feedback = { force_sensor, replicator, gain }` of a console.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FeedbackSection {
    /// The replicator's `[[force_sensor]]`.
    pub force_sensor: String,
    /// k_f: newtons at the master per newton at the tool. Default 1.
    #[serde(default = "default_one_f")]
    pub gain: f64,
}

/// `[[task]] executor = "replication"`: mode 5's replicator.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ReplicationTaskSection {
    /// The replicator arm.
    pub device: String,
    /// `replication`.
    pub executor: ControlModeSpec,
    /// Control rate (Hz). Default 250, or physics_hz if that is lower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// `[task.replication]`.
    pub replication: ReplicationSection,
}

/// `[task.replication]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplicationSection {
    /// The master arm (its `master_console` task).
    pub master: String,
    /// s. Default 0.1 (book: 1 cm → 1 mm).
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// R_map (deg): the master's frame into the replicator's. Default identity.
    #[serde(default, deserialize_with = "vec3")]
    pub map_rpy_deg: [f64; 3],
    /// The tool's speed limit (mm/s). Default 50.
    #[serde(default = "default_wall_speed")]
    pub max_speed_mm_s: f64,
    /// Move the tool with the target the task's `motion_compensation` corrector tracks
    /// (mode 5 + 3). Default true; false leaves the corrector estimating and the tool still.
    #[serde(default = "default_true")]
    pub compensate: bool,
}

fn default_scale() -> f64 {
    0.1
}

/// One piece of a planned region (mm, deg, in the bone's frame).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RegionPieceSpec {
    /// A box.
    Box {
        /// Centre (mm).
        centre_mm: Xyz,
        /// Half extents (mm).
        half_mm: Xyz,
        /// Orientation (deg). Default none.
        #[serde(default, deserialize_with = "vec3")]
        rpy_deg: [f64; 3],
    },
    /// A ball.
    Sphere {
        /// Centre (mm).
        centre_mm: Xyz,
        /// Radius (mm).
        radius_mm: f64,
    },
    /// A capped cylinder about its z.
    Cylinder {
        /// Centre (mm).
        centre_mm: Xyz,
        /// Radius (mm).
        radius_mm: f64,
        /// Half height (mm).
        half_height_mm: f64,
        /// Orientation (deg). Default none.
        #[serde(default, deserialize_with = "vec3")]
        rpy_deg: [f64; 3],
    },
    /// The half-space `n·p ≤ offset` (a cutting plane's kept side).
    Plane {
        /// Outward normal.
        normal: Xyz,
        /// Offset along it (mm).
        offset_mm: f64,
    },
    /// The bone one cut of a total knee removes (book §10.2; its kept side, the removed bone,
    /// is where the saw or bur may go): the cut's plane among the implant's 3–5 femoral
    /// cuts and one tibial, in the knee's frame (origin the centre of the distal joint line, z
    /// proximal along the mechanical axis, y anterior, x lateral) placed in the bone's frame.
    TotalKnee(TotalKneeSpec),
    /// The voxels of a label volume (a CT phantom's NIfTI, relative to the scene file, or
    /// `shipped:femur_ct`) whose value lies in `values`: a label `L` is `[L, L]`, a CT's bone
    /// `[300, 3000]` HU. The volume's world (mm) is the bone's frame, as for a body's `ct`;
    /// resampled on an isotropic grid.
    LabelVolume {
        /// The volume.
        file: String,
        /// The values inside, lowest and highest.
        values: [f64; 2],
        /// Grid spacing (mm). Default 0.5.
        #[serde(default = "default_half")]
        spacing_mm: f64,
    },
    /// A closed triangle mesh (Wavefront OBJ, mm), relative to the scene file, sampled on a
    /// grid.
    MeshObj {
        /// The file.
        file: String,
        /// Grid spacing (mm). Default 0.5.
        #[serde(default = "default_half")]
        spacing_mm: f64,
    },
}

/// `{ total_knee = { cut, … } }`: a total knee's cut (mm, deg); the sizes default to a
/// mid-size implant.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TotalKneeSpec {
    /// `distal`, `anterior`, `posterior`, `anterior_chamfer`, `posterior_chamfer` or
    /// `tibial`.
    pub cut: String,
    /// The knee frame's origin in the bone's frame (mm). Default the bone's origin.
    #[serde(default, deserialize_with = "vec3")]
    pub origin_mm: [f64; 3],
    /// The knee frame's orientation in the bone's frame (deg). Default none.
    #[serde(default, deserialize_with = "vec3")]
    pub rpy_deg: [f64; 3],
    /// The distal resection above the joint line (mm). Default 9.
    #[serde(default = "default_tka_distal")]
    pub distal_mm: f64,
    /// y of the anterior cut (mm). Default 25.
    #[serde(default = "default_tka_anterior")]
    pub anterior_mm: f64,
    /// y of the posterior cut (mm). Default −25.
    #[serde(default = "default_tka_posterior")]
    pub posterior_mm: f64,
    /// How far the chamfers cut into the distal cut's edges (mm). Default 6.
    #[serde(default = "default_tka_chamfer")]
    pub chamfer_mm: f64,
    /// Femoral cuts, 3 to 5. Default 5.
    #[serde(default = "default_tka_cuts")]
    pub femoral_cuts: usize,
    /// The tibial cut below the joint line (mm). Default 8.
    #[serde(default = "default_tka_tibial")]
    pub tibial_mm: f64,
    /// The tibial cut's posterior slope (deg). Default 5.
    #[serde(default = "default_tka_slope")]
    pub tibial_slope_deg: f64,
}

fn default_tka_distal() -> f64 {
    9.0
}
fn default_tka_anterior() -> f64 {
    25.0
}
fn default_tka_posterior() -> f64 {
    -25.0
}
fn default_tka_chamfer() -> f64 {
    6.0
}
fn default_tka_cuts() -> usize {
    5
}
fn default_tka_tibial() -> f64 {
    8.0
}
fn default_tka_slope() -> f64 {
    5.0
}

/// A timed tool pose.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
    /// A body whose frame `xyz_m` and `rpy_deg` are in (as the scene places it), e.g. a
    /// target in a head's CT. Default the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
}

/// Aim the beam through `point_m` along `direction` (source → detector) by `t_s`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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

/// A timed joint waypoint.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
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

/// `[patient]`: the phantom patient (spec motion.md §2.2 "3-D phantom").
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct PatientSection {
    /// Anatomy file (`assets/phantoms/…`, or `shipped:chest`).
    pub anatomy: String,
    /// `world_from_patient`: the patient frame (x = LR, y = SI, z = AP) in the room.
    #[serde(default)]
    pub pose: PoseSpec,
    /// Heart rate (Hz); 0 turns the heartbeat off. Default 1.2 (72 per minute).
    #[serde(default = "default_heart_hz")]
    pub heart_rate_hz: f64,
    /// The breathing signal.
    pub breathing: BreathingSection,
    /// `[[patient.shift]]`: scripted rigid shifts of the whole patient.
    #[serde(default)]
    pub shift: Vec<ShiftSection>,
    /// Seeded "patient moves" events.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_shifts: Option<RandomShiftsSection>,
}

fn default_heart_hz() -> f64 {
    1.2
}

/// `[patient.breathing]`: a preset of generator G, or a recorded trace.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct BreathingSection {
    /// `R0` (sine), `R1` (realistic) or `H1` (hysteresis pair); default R1 without a trace.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<crate::motion::Preset>,
    /// A CSV trace (time, 1–3 axes in mm) instead of the generator; when given it replaces
    /// the preset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<String>,
    /// After the trace's end: `loop` (default) or `hold`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace_end: Option<crate::motion::TraceEnd>,
    /// The trace excursion (mm) that counts as one nominal breath; default the range of
    /// the trace's first axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace_nominal_mm: Option<f64>,
    /// The patient holds their breath for the whole run: no respiratory motion (the
    /// heartbeat and the shifts remain). Replaces the preset and the trace. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold: bool,
}

/// `[[patient.shift]]`: the whole patient moves by `xyz_mm` (patient frame: LR, SI, AP)
/// from `t_s` over `duration_s`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ShiftSection {
    /// Start (s).
    pub t_s: f64,
    /// Offset (mm) in the patient frame (x = LR, y = SI, z = AP).
    #[serde(deserialize_with = "vec3")]
    pub xyz_mm: [f64; 3],
    /// Ramp time (s). Default 0.2.
    #[serde(default = "default_shift_duration")]
    pub duration_s: f64,
}

fn default_shift_duration() -> f64 {
    0.2
}

/// `[patient.random_shifts]`: shifts drawn from the seed (Poisson times, uniform offsets).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct RandomShiftsSection {
    /// Mean shifts per minute.
    pub per_minute: f64,
    /// Largest offset per axis (mm).
    pub max_mm: f64,
}

/// `[[tool]]`: a marker set in its own frame, carried by a robot's flange or a body.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ToolSection {
    /// Tool id.
    pub id: String,
    /// The robot whose flange carries it (or `body`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// The body that carries it (or `robot`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<String>,
    /// The tool frame in the carrier's frame (flange or body).
    #[serde(default)]
    pub pose: PoseSpec,
    /// Marker centres in the tool frame (mm): at least 3 for an optical tracker to locate
    /// it; none for a tool only a magnetic tracker follows (its coil is the tool frame).
    #[serde(default)]
    pub markers_mm: Vec<Xyz>,
    /// The tip in the tool frame (mm). Default the origin.
    #[serde(default, deserialize_with = "vec3")]
    pub tip_mm: [f64; 3],
}

/// Tracker kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrackerKindSpec {
    /// An infrared stereo camera (spec registration §10.2).
    Optical,
    /// An electromagnetic field generator (spec registration §10.3).
    Magnetic,
}

/// `[[tracker]]` of `kind = "magnetic"`: a field generator with a cubic working volume
/// centred on its pose, no line of sight, noise that doubles from the centre to the faces
/// and a bias near metal bodies (spec registration §10.3; defaults [A]).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct MagneticTrackerSection {
    /// Tracker id.
    pub id: String,
    /// Kind: `magnetic`.
    pub kind: TrackerKindSpec,
    /// `world_from_generator`: the centre of the working volume and its axes.
    pub pose: PoseSpec,
    /// Sample rate (Hz), up to 1000 (the spec's devices: 40–250). Default 40.
    #[serde(default = "default_magnetic_hz")]
    pub rate_hz: f64,
    /// Latency (ms). Default 10.
    #[serde(default = "default_magnetic_latency")]
    pub latency_ms: f64,
    /// Side of the cubic working volume (mm). Default 500.
    #[serde(default = "default_magnetic_side")]
    pub volume_side_mm: f64,
    /// Position noise σ per axis at the centre (mm); twice that at the faces. Default 0.5.
    #[serde(default = "default_magnetic_noise")]
    pub noise_position_mm: f64,
    /// Orientation noise σ per axis at the centre (deg); twice that at the faces. Default 0.2.
    #[serde(default = "default_magnetic_noise_deg")]
    pub noise_orientation_deg: f64,
    /// Probability that a dropout burst starts at a sample. Default 0.
    #[serde(default)]
    pub dropout_probability: f64,
    /// Mean dropout burst length (samples). Default 5.
    #[serde(default = "default_burst")]
    pub dropout_mean_samples: f64,
    /// Tools whose sensor coil it follows; default every tool.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tools: Option<Vec<String>>,
}

fn default_magnetic_hz() -> f64 {
    40.0
}
fn default_magnetic_latency() -> f64 {
    10.0
}
fn default_magnetic_side() -> f64 {
    500.0
}
fn default_magnetic_noise() -> f64 {
    0.5
}
fn default_magnetic_noise_deg() -> f64 {
    0.2
}

/// `metal = { .. }` of a body: it distorts a magnetic tracker's field, biasing a sensor at
/// distance d from the body's centre by `bias_mm · (reach_mm / d)³`, away from it, with d
/// taken as at least reach_mm (spec registration §10.3).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct MetalSection {
    /// c: the bias at distance reach_mm (mm).
    pub bias_mm: f64,
    /// r0 (mm).
    pub reach_mm: f64,
}

/// `[[tracker]]`: an optical tracking camera (spec registration §10.2; defaults [A]).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct TrackerSection {
    /// Tracker id.
    pub id: String,
    /// Kind: `optical`.
    pub kind: TrackerKindSpec,
    /// `world_from_camera`: the base frame, z along the boresight, x along the baseline.
    pub pose: PoseSpec,
    /// Sample rate (Hz), 20–4000. Default 60.
    #[serde(default = "default_tracker_hz")]
    pub rate_hz: f64,
    /// Latency (ms): the sample at t reports the room at t − latency. Default 5.
    #[serde(default = "default_tracker_latency")]
    pub latency_ms: f64,
    /// Stereo baseline (m). Default 0.5.
    #[serde(default = "default_baseline")]
    pub baseline_m: f64,
    /// Depth at which the toed-in axes meet (m). Default 1.5.
    #[serde(default = "default_convergence")]
    pub convergence_m: f64,
    /// Working volume: nearest depth (m). Default 0.95.
    #[serde(default = "default_near")]
    pub near_m: f64,
    /// Working volume: farthest depth (m). Default 2.4.
    #[serde(default = "default_far")]
    pub far_m: f64,
    /// Working volume: half-angle about the boresight (deg). Default 25.
    #[serde(default = "default_half_angle")]
    pub half_angle_deg: f64,
    /// Lateral noise σ (mm) in the camera frame. Default 0.04.
    #[serde(default = "default_noise_lateral")]
    pub noise_lateral_mm: f64,
    /// Depth noise σ (mm) in the camera frame. Default 0.08 (3-D RMS ≈ 0.1 mm).
    #[serde(default = "default_noise_depth")]
    pub noise_depth_mm: f64,
    /// How seen markers are measured: `camera_frame` (3-D noise of noise_lateral_mm and
    /// noise_depth_mm) or `pixel` (projection into both cameras, pixel noise, midpoint
    /// triangulation). Default `camera_frame`.
    #[serde(default)]
    pub noise_model: NoiseModelSpec,
    /// Pixel noise σ (px) of the `pixel` model; default the σ that gives the 3-D RMS of
    /// noise_lateral_mm and noise_depth_mm at the convergence depth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pixel_noise_px: Option<f64>,
    /// Focal length of each camera (px). Default 2000.
    #[serde(default = "default_focal_px")]
    pub focal_px: f64,
    /// Square image side of each camera (px). Default 1024.
    #[serde(default = "default_image_px")]
    pub image_px: f64,
    /// Flat markers are seen up to this angle between their normal and the camera (deg).
    /// Default 70.
    #[serde(default = "default_facing")]
    pub facing_max_deg: f64,
    /// Probability that a dropout burst starts at a sample. Default 0.
    #[serde(default)]
    pub dropout_probability: f64,
    /// Mean dropout burst length (samples). Default 5.
    #[serde(default = "default_burst")]
    pub dropout_mean_samples: f64,
    /// Patient skin markers it watches (ids of the anatomy); default all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub markers: Option<Vec<String>>,
    /// Tools it tracks; default all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tools: Option<Vec<String>>,
}

/// Tracker noise models.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum NoiseModelSpec {
    /// 3-D noise in the camera frame.
    #[default]
    CameraFrame,
    /// Pixel noise and triangulation.
    Pixel,
}

fn default_focal_px() -> f64 {
    2000.0
}
fn default_image_px() -> f64 {
    1024.0
}

fn default_tracker_hz() -> f64 {
    60.0
}
fn default_tracker_latency() -> f64 {
    5.0
}
fn default_baseline() -> f64 {
    0.5
}
fn default_convergence() -> f64 {
    1.5
}
fn default_near() -> f64 {
    0.95
}
fn default_far() -> f64 {
    2.4
}
fn default_half_angle() -> f64 {
    25.0
}
fn default_noise_lateral() -> f64 {
    0.04
}
fn default_noise_depth() -> f64 {
    0.08
}
fn default_facing() -> f64 {
    70.0
}
fn default_burst() -> f64 {
    5.0
}

/// Imager kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ImagerKindSpec {
    /// Two fixed x-ray source/detector pairs (robotic radiosurgery rooms).
    StereoXray,
    /// The x-ray source and detector of a C-arm robot, posed by its joints.
    CArm,
    /// A CT scanner's axial slices, taken once at the start (a stereotaxic plan's images).
    CtSlice,
}

/// `[[imager]]`: an x-ray imager. A `stereo_xray` localises the patient's fiducials from two
/// fixed views (and takes their pixel images when `image` is given); a `c_arm` takes pixel
/// images along a C-arm robot's beam.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct ImagerSection {
    /// Imager id.
    pub id: String,
    /// Kind: `stereo_xray` or `c_arm`.
    pub kind: ImagerKindSpec,
    /// The C-arm robot whose beam it images along (`c_arm` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// The point both beams cross (m); the default pairs are placed about it (`stereo_xray`
    /// only, required).
    #[serde(
        default,
        deserialize_with = "opt_vec3",
        skip_serializing_if = "Option::is_none"
    )]
    pub isocenter_m: Option<[f64; 3]>,
    /// Period between acquisitions (s). Default 5, unless `on_request`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
    /// Acquire only when a controller asks (then no period). Default false.
    #[serde(default)]
    pub on_request: bool,
    /// Processing delay from exposure to delivery (ms). Default 200.
    #[serde(default = "default_xray_latency")]
    pub latency_ms: f64,
    /// Source–isocentre distance (m). Default 2.2 (`stereo_xray`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_distance_m: Option<f64>,
    /// Isocentre–detector distance (m). Default 0.65 (`stereo_xray`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector_distance_m: Option<f64>,
    /// Source–detector distance (m), centred on the beam's midpoint O5. Default 1.0, the
    /// shipped C-arm's (`c_arm`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sid_m: Option<f64>,
    /// The source–detector distance the C-arm's data give (m): what the registration and a
    /// `carm_focal` calibration assume before measuring it. Default `sid_m` (`c_arm`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sid_nominal_m: Option<f64>,
    /// Angle of each beam from the vertical, in the room's x–z plane (deg). Default 45
    /// (`stereo_xray`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam_angle_deg: Option<f64>,
    /// Square detector side (m). Default 0.4 (`stereo_xray`), 0.3 (`c_arm`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector_size_m: Option<f64>,
    /// Localisation noise σ on each detector (mm). Default 0.15 (`stereo_xray`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_mm: Option<f64>,
    /// Marker-less imaging (double correlation, book §7.4): the imager locates the bones
    /// and matches them with the phases of this planning 4D CT instead of locating
    /// fiducials (`stereo_xray`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub four_d_ct: Option<FourDctSection>,
    /// Pixel images of each acquisition. Default none for a `stereo_xray`, the defaults of
    /// [`ImageSection`] for a `c_arm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageSection>,
    /// The slices of a `ct_slice` scanner (required there, nowhere else).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slices: Option<CtSlicesSection>,
    /// A `c_arm`'s image-intensifier distortion with its calibration disk. Default none
    /// (the images are exact).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<DistortionSection>,
}

/// `distortion = { … }` of a `c_arm` imager (spec registration.md §2.7 [A], book Example
/// 5.7): the image intensifier's pincushion and S-distortion, and a calibration disk of
/// 11 × 11 crosses at 20 mm pitch on the detector whose detected positions each image carries.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DistortionSection {
    /// The pincushion coefficient k1 (mm⁻²). Default 2e-7.
    #[serde(default = "default_k1")]
    pub k1_per_mm2: f64,
    /// The S-distortion's amount at θ5 = 90°: `s = s_max sin θ5`. Default 0.01.
    #[serde(default = "default_s_max")]
    pub s_max: f64,
    /// σ of each cross's detection (px). Default 0.1.
    #[serde(default = "default_disk_noise_px")]
    pub disk_noise_px: f64,
}

fn default_k1() -> f64 {
    2e-7
}

fn default_s_max() -> f64 {
    0.01
}

fn default_disk_noise_px() -> f64 {
    0.1
}

/// `slices = { … }` of a `ct_slice` imager: where its slices lie and how they are imaged.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CtSlicesSection {
    /// `world_from_scanner`: slice k is the plane z = `offsets_mm[k]` of this frame, its
    /// columns along x and rows along y, centred on the z axis.
    pub pose: PoseSpec,
    /// The slices' offsets along the scanner's z (mm).
    pub offsets_mm: Vec<f64>,
    /// Pixel side (mm). Default 0.5.
    #[serde(default = "default_half")]
    pub pixel_mm: f64,
    /// Pixels along each side. Default 512.
    #[serde(default = "default_slice_px")]
    pub size_px: usize,
    /// Slab thickness (mm). Default 1.
    #[serde(default = "default_one")]
    pub thickness_mm: f64,
    /// Noise σ per pixel (HU). Default 10.
    #[serde(default = "default_slice_noise_hu")]
    pub noise_hu: f64,
}

fn default_slice_px() -> usize {
    512
}

fn default_slice_noise_hu() -> f64 {
    10.0
}

/// `image = { … }` of an imager: the pixel images of the patient each acquisition takes
/// (exact line integrals through the patient's CT phantom at the exposure, spec
/// registration.md §2.3).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImageSection {
    /// Pixels along each side of the square detector. Default 256.
    #[serde(default = "default_xray_image_px")]
    pub size_px: usize,
    /// Photons per pixel of the unattenuated beam, I0, for Poisson noise; 0 is noise-free.
    /// Default 0.
    #[serde(default)]
    pub photons_per_px: f64,
    /// Detector blur σ (px); 0 is none. Default 0.
    #[serde(default)]
    pub blur_px: f64,
    /// μ of water (per mm) of the HU → attenuation map. Default 0.02.
    #[serde(default = "default_mu_water")]
    pub mu_water_per_mm: f64,
}

impl Default for ImageSection {
    fn default() -> Self {
        Self {
            size_px: default_xray_image_px(),
            photons_per_px: 0.0,
            blur_px: 0.0,
            mu_water_per_mm: default_mu_water(),
        }
    }
}

fn default_xray_image_px() -> usize {
    256
}
fn default_mu_water() -> f64 {
    crate::imaging::attenuation::MU_WATER_PER_MM
}

/// `four_d_ct = { … }` of an imager: the planning 4D CT, one breathing cycle in K phases.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FourDctSection {
    /// K, the phases. Default 10.
    #[serde(default = "default_ct_phases")]
    pub phases: usize,
    /// When the imaged cycle starts (s of the patient's breathing). Default: the second
    /// cycle of the generated breathing (needed for a trace).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// How long the imaged cycle lasts (s). Default: that cycle's period and pause.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
}

fn default_ct_phases() -> usize {
    10
}

/// The imager's period when the scene gives none and it is not on request (s).
pub const DEFAULT_XRAY_PERIOD_S: f64 = 5.0;
fn default_xray_latency() -> f64 {
    200.0
}
/// A stereo imager's source–isocentre distance when the scene gives none (m).
pub const DEFAULT_SOURCE_DISTANCE_M: f64 = 2.2;
/// A stereo imager's isocentre–detector distance when the scene gives none (m).
pub const DEFAULT_DETECTOR_DISTANCE_M: f64 = 0.65;
/// A stereo imager's beam angle from the vertical when the scene gives none (deg).
pub const DEFAULT_BEAM_ANGLE_DEG: f64 = 45.0;
/// A stereo imager's detector side when the scene gives none (m).
pub const DEFAULT_STEREO_DETECTOR_M: f64 = 0.4;
/// A C-arm imager's detector side when the scene gives none (m).
pub const DEFAULT_CARM_DETECTOR_M: f64 = 0.3;
/// A C-arm imager's source–detector distance when the scene gives none (m).
pub const DEFAULT_CARM_SID_M: f64 = 1.0;
/// A stereo imager's localisation noise when the scene gives none (mm).
pub const DEFAULT_XRAY_NOISE_MM: f64 = 0.15;

/// Three numbers `[x, y, z]` in a list of points.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Xyz(#[serde(deserialize_with = "vec3")] pub [f64; 3]);

/// Calibration kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationKindSpec {
    /// A tracked pointer pivoted in a divot: its tip offset.
    Pivot,
    /// The arm carries a marker plate through rest poses: `A X = Y B`.
    Handeye,
    /// The C-arm's focal length from a tracked phantom's metal spheres (Ex. 5.9).
    CarmFocal,
}

/// `[[calibration]]`: a calibration run in the room on what a tracker delivers.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
pub struct CalibrationSection {
    /// Id (its metrics are `<id>.<metric>`).
    pub id: String,
    /// Kind: `pivot`, `handeye` or `carm_focal`.
    pub kind: CalibrationKindSpec,
    /// The tracker read.
    pub tracker: String,
    /// The pointer (a `[[tool]]` the tracker follows).
    pub tool: String,
    /// A reference base carrying the divot (a `[[tool]]` the tracker follows): the poses are
    /// taken relative to it. Default none: the divot is fixed in the room.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// Pivot: start of the window of readings used (s, measurement time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_s: Option<f64>,
    /// Pivot: end of the window (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_s: Option<f64>,
    /// Pivot: poses used per second, at most (Hz). Default 20.
    #[serde(default = "default_calibration_hz")]
    pub rate_hz: f64,
    /// Handeye: the arm that carries the plate (`tool` is the plate on its flange).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// Handeye: the times (s) at which the arm rests in a pose, increasing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub at_s: Vec<f64>,
    /// Carm_focal: the C-arm imager (`tool` is the phantom, a `[[tool]]` on the body with the
    /// spheres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imager: Option<String>,
    /// Carm_focal: the C-arm's marker (a `[[tool]]` on its flange that the tracker follows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carm_marker: Option<String>,
    /// Carm_focal: the sphere centres in the phantom's tool frame (mm). Default the spec's:
    /// the origin and the tips of its x, y and z axes at 50 mm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spheres_mm: Vec<Xyz>,
}

fn default_calibration_hz() -> f64 {
    20.0
}

/// `[[digitise]]`: the surgeon's hand touches landmarks on a body with a tracked pointer,
/// pressing a pedal at each, then swipes the pointer over the body's surface; the digitiser
/// takes the tip's points relative to a reference base.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DigitiseSection {
    /// Id (its metrics are `<id>.<metric>`).
    pub id: String,
    /// The tracker read.
    pub tracker: String,
    /// The pointer (a `[[tool]]` on a kinematic body without a motion: the hand moves it).
    pub tool: String,
    /// The reference base (a `[[tool]]` on the `on` body): points are taken in its frame.
    pub reference: String,
    /// The body touched; it has a `ct`.
    pub on: String,
    /// A `[[calibration]]` of kind pivot of this pointer: its tip is used instead of the
    /// tool's configured one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_from: Option<String>,
    /// The landmarks in the body's CT (mm), in the order of the protocol (at least 3).
    pub landmarks_mm: Vec<Xyz>,
    /// The order the hand touches them in (1-based), default the protocol's: a
    /// permutation here is a landmark touched out of turn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order: Option<Vec<usize>>,
    /// When the hand starts (s). Default 0.5.
    #[serde(default = "default_digitise_from_s")]
    pub from_s: f64,
    /// The time from one landmark to the next (s). Default 1.5.
    #[serde(default = "default_move_s")]
    pub move_s: f64,
    /// The time the tip rests on each landmark (s); the pedal averages its middle half.
    /// Default 1.
    #[serde(default = "default_one")]
    pub dwell_s: f64,
    /// How far the hand lifts the tip off the surface between landmarks (mm). Default 30.
    #[serde(default = "default_lift_mm")]
    pub lift_mm: f64,
    /// The RMS distance from the true landmark at which the hand puts the tip, along the
    /// surface (mm; a seeded 2-D normal error in the tangent plane). Default 1.
    #[serde(default = "default_one")]
    pub touch_error_mm: f64,
    /// The swipe over the surface after the landmarks. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swipe: Option<SwipeSection>,
}

fn default_digitise_from_s() -> f64 {
    0.5
}

fn default_move_s() -> f64 {
    1.5
}

fn default_lift_mm() -> f64 {
    30.0
}

/// `swipe = { .. }` of a `[[digitise]]`: a spiral over a cap of the body's surface.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SwipeSection {
    /// How long the swipe takes (s).
    pub duration_s: f64,
    /// Points taken per second (Hz). Default 20.
    #[serde(default = "default_calibration_hz")]
    pub rate_hz: f64,
    /// How far down from the +z axis the cap reaches (deg, up to 150). Default 100.
    #[serde(default = "default_cap_deg")]
    pub cap_deg: f64,
    /// Turns of the spiral. Default 6.
    #[serde(default = "default_turns")]
    pub turns: f64,
    /// The cap's centre, a direction from the body's origin in its CT frame. Default
    /// `[0, 0, 1]`. A cap over distinct relief (the forehead and the nose) pins the
    /// registration; a smooth one lets ICP slide.
    #[serde(default = "default_cap_axis", deserialize_with = "vec3")]
    pub axis: [f64; 3],
}

fn default_cap_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

fn default_cap_deg() -> f64 {
    100.0
}

fn default_turns() -> f64 {
    6.0
}

/// The properties of `T`'s own schema (inline, not a reference).
fn schema_properties<T: schemars::JsonSchema>(
    g: &mut schemars::SchemaGenerator,
) -> (
    serde_json::Map<String, serde_json::Value>,
    Vec<serde_json::Value>,
) {
    let s = T::json_schema(g).to_value();
    let props = s
        .get("properties")
        .and_then(serde_json::Value::as_object)
        .cloned()
        .unwrap_or_default();
    let required = s
        .get("required")
        .and_then(serde_json::Value::as_array)
        .cloned()
        .unwrap_or_default();
    (props, required)
}

/// The JSON Schema of `[[task]]` (`medrob schema`): an array of tables, each one executor's
/// keys with the stack's, as the loader reads them (the stack's keys apart).
fn task_schema(g: &mut schemars::SchemaGenerator) -> schemars::Schema {
    let (stack, _) = schema_properties::<StackSection>(g);
    let kinds = [
        ("joint_trajectory", schema_properties::<JointTaskSection>(g)),
        ("cartesian_path", schema_properties::<PathTaskSection>(g)),
        ("carm_aim", schema_properties::<AimTaskSection>(g)),
        ("virtual_wall", schema_properties::<WallTaskSection>(g)),
        ("master_console", schema_properties::<ConsoleTaskSection>(g)),
        (
            "replication",
            schema_properties::<ReplicationTaskSection>(g),
        ),
    ];
    let one_of: Vec<serde_json::Value> = kinds
        .into_iter()
        .map(|(name, (mut props, required))| {
            for (k, v) in &stack {
                props.insert(k.clone(), v.clone());
            }
            props.insert(
                "executor".into(),
                serde_json::json!({ "const": name, "description": "The task's executor." }),
            );
            serde_json::json!({
                "title": format!("task: {name}"),
                "type": "object",
                "properties": props,
                "required": required,
                "additionalProperties": false,
            })
        })
        .collect();
    let schema = serde_json::json!({
        "description": "`[[task]]`: control tasks, each naming the device it commands, its executor, and its stack (correctors, safety checks and their tables).",
        "type": "array",
        "items": { "oneOf": one_of },
    });
    schemars::Schema::try_from(schema).unwrap_or_default()
}

/// `[plan]`: radiosurgery inverse planning on the room's patient (book §6.2–6.3; spec
/// planning-replication-control.md §2): beams from a node sphere the robot can reach, LP
/// weights, the dose evaluated against the prescription. `medrob plan` reads it; `medrob
/// run` ignores it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanSection {
    /// The robot that carries the LINAC: its tool's z axis is the beam.
    pub robot: String,
    /// The anatomy structure to treat (role `target`).
    pub target: String,
    /// The instant (s) of the planning CT: regions are the structures where they are then.
    #[serde(default)]
    pub reference_s: f64,
    /// The target's least dose (cGy), the prescription.
    pub target_min_cgy: f64,
    /// The target's greatest dose (cGy), the homogeneity bound.
    pub target_max_cgy: f64,
    /// `[[plan.critical]]`: the organs at risk and their maxima.
    #[serde(default)]
    pub critical: Vec<CriticalSection>,
    /// Structures whose dose is evaluated (DVH, statistics) without a constraint, e.g. a lung
    /// whose tolerance is a dose-volume limit the LP's maxima cannot state.
    #[serde(default)]
    pub evaluate: Vec<String>,
    /// A healthy shell around the target with a maximum (requirements 3–4 of book §6.2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shell: Option<ShellSection>,
    /// Spacing of the constraint points (mm). Default 2.
    #[serde(default = "default_plan_grid")]
    pub grid_mm: f64,
    /// Spacing of the dose grid the plan is evaluated on (mm). Default 1.
    #[serde(default = "default_eval_grid")]
    pub eval_grid_mm: f64,
    /// Beams per round. Default 300.
    #[serde(default = "default_plan_beams")]
    pub beams: usize,
    /// Candidate nodes on the sphere (before reachability). Default 200.
    #[serde(default = "default_plan_nodes")]
    pub nodes: usize,
    /// Radius of the node sphere, source to the target's centre (mm): the arm's reach decides.
    pub sad_mm: f64,
    /// The sphere's cap: a node's direction from the target has world z ≥ this. Default 0.2.
    #[serde(default = "default_cap")]
    pub cap_min_z: f64,
    /// `cone` (default) or `cylinder` (book Fig. 6.21).
    #[serde(default)]
    pub collimator: CollimatorSpec,
    /// The collimator radii (mm) a beam draws from. Default [7.5, 10, 12.5].
    #[serde(default = "default_collimators")]
    pub collimators_mm: Vec<f64>,
    /// `binary` (default), `depth` or `full` (spec §2.3).
    #[serde(default)]
    pub dose_model: DoseModelSpec,
    /// `isocentric` (every beam through the target's centre) or `random` (default: aim
    /// points drawn in the target, retracted by the collimator, book §6.2.1).
    #[serde(default)]
    pub placement: PlacementSpec,
    /// Rounds of resampling (spec §2.7). Default 6.
    #[serde(default = "default_rounds")]
    pub rounds: usize,
    /// `simplex` (microlp, default) or `interior_point` (clarabel).
    #[serde(default)]
    pub solver: SolverSpec,
    /// The least clearance (mm) of the robot from the couch, the patient and the room. Default 20.
    #[serde(default = "default_clearance")]
    pub clearance_mm: f64,
    /// 4-D planning (book §6.3): coefficients weighted over the breathing cycle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub four_d: Option<FourDSection>,
}

/// `[[plan.critical]]`: an organ at risk.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CriticalSection {
    /// The anatomy structure.
    pub structure: String,
    /// The most dose any of its points may get (cGy).
    pub max_cgy: f64,
}

/// `[plan.shell]`: the ring of healthy tissue `gap_mm` to `gap_mm + width_mm` outside the target.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShellSection {
    /// Distance from the target's surface (mm). Default 3.
    #[serde(default = "default_shell_mm")]
    pub gap_mm: f64,
    /// Thickness (mm). Default 3.
    #[serde(default = "default_shell_mm")]
    pub width_mm: f64,
    /// The most dose there (cGy).
    pub max_cgy: f64,
}

/// `[plan.four_d]`: the breathing cycle in phases (book §6.3: a 4-D CT has about ten).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FourDSection {
    /// Phases, equally spaced over the cycle. Default 10.
    #[serde(default = "default_phases")]
    pub phases: usize,
    /// The cycle (s, from and to). Default: the breathing generator's cycle at `reference_s`
    /// (a recorded trace needs it written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_s: Option<Vec<f64>>,
}

/// A beam's collimator opening.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum CollimatorSpec {
    /// The collimator's radius at the aim point, apex at the source.
    #[default]
    Cone,
    /// The collimator's radius all along.
    Cylinder,
}

/// A plan's dose model (spec §2.3).
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DoseModelSpec {
    /// 1 inside the beam.
    #[default]
    Binary,
    /// The depth-dose table from the skin.
    Depth,
    /// Depth, inverse square and penumbra.
    Full,
}

/// Where the beams aim.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PlacementSpec {
    /// Every beam through the target's centre.
    Isocentric,
    /// Aim points drawn in the target.
    #[default]
    Random,
}

/// The LP solver.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SolverSpec {
    /// microlp's simplex.
    #[default]
    Simplex,
    /// clarabel's interior point.
    InteriorPoint,
}

fn default_plan_grid() -> f64 {
    2.0
}
fn default_eval_grid() -> f64 {
    1.0
}
fn default_plan_beams() -> usize {
    300
}
fn default_plan_nodes() -> usize {
    200
}
fn default_cap() -> f64 {
    0.2
}
fn default_collimators() -> Vec<f64> {
    vec![7.5, 10.0, 12.5]
}
fn default_rounds() -> usize {
    6
}
fn default_clearance() -> f64 {
    20.0
}
fn default_shell_mm() -> f64 {
    3.0
}
fn default_phases() -> usize {
    10
}
