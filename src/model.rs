//! The compiled, immutable model of a run (style.md §2.1): ids resolved to indices, all
//! units SI, rates as schedules, random scene elements drawn from the seed. Built once by
//! [`crate::scene::load`]; everything that changes per step lives in [`crate::engine`].

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{Isometry3, Unit, Vector3};

use crate::clock::{Schedule, Tick};
use crate::events::Names;
use crate::ids::{BodyId, RobotId, SensorId, TaskId};
use crate::kinematics::CubicTrajectory;
use crate::sensors::{SensorKind, SensorModel};
use crate::sim::SimParams;
use crate::sim::servo::ServoModel;
use crate::sim::urdf::RobotDescription;

/// Everything a run needs, read-only.
#[derive(Clone, Debug)]
pub struct Model {
    /// Scene name.
    pub name: String,
    /// The scene file.
    pub file: PathBuf,
    /// FNV-1a of the effective scene text (after `--set`) and of every asset it loads.
    pub scene_hash: u64,
    /// The files on disk the scene read: itself first, then its robots, anatomy and traces
    /// (shipped files are not listed). No output of a run may be one of them.
    pub inputs: Vec<PathBuf>,
    /// The one seed.
    pub seed: u64,
    /// Engine parameters.
    pub sim: SimParams,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Number of physics steps.
    pub n_ticks: Tick,
    /// Recording rate (Hz).
    pub record_hz: f64,
    /// Whether the floor plane exists.
    pub floor: bool,
    /// Robots in scene order.
    pub robots: Vec<RobotModel>,
    /// Bodies in scene order.
    pub bodies: Vec<BodyModel>,
    /// Control tasks, each naming its device.
    pub tasks: Vec<TaskModel>,
    /// Sensors: the encoders of every robot (sensor i reads robot i), then the others.
    pub sensors: Vec<SensorModel>,
    /// Motion sources, run first in every step.
    pub sources: Vec<crate::sources::SourceKind>,
    /// The phantom patient, if the scene has one.
    pub patient: Option<crate::sources::patient::PatientModel>,
    /// Tracked tools (marker sets).
    pub tools: Vec<ToolModel>,
    /// Pass/fail conditions.
    pub expectations: Vec<Expectation>,
    /// The effective scene text (after `--set`).
    pub effective_toml: String,
}

/// A robot placed in the room.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Scene id.
    pub id: String,
    /// Kinematics, limits, geometry.
    pub description: Arc<RobotDescription>,
    /// Where its base is.
    pub world_from_base: Isometry3<f64>,
    /// Initial joint values (rad / m).
    pub initial_q: Vec<f64>,
    /// Servo model of its drives.
    pub servo: ServoModel,
    /// `flange_from_tool`.
    pub flange_from_tool: Isometry3<f64>,
}

impl RobotModel {
    /// `world_from_tool` at joint values `q` by the URDF joint tree (ground truth for
    /// metrics and the recorder; the controllers use the closed-form model).
    pub fn world_from_tool(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        Some(self.world_from_base * self.description.flange_pose(q).ok()? * self.flange_from_tool)
    }
}

pub use crate::room::body::{BodyKind, BodyModel, BodyMotion};

/// A control task: what it does and the device it commands.
#[derive(Clone, Debug)]
pub struct TaskModel {
    /// Scene id (`<robot>.<kind>` for tasks written per robot).
    pub id: String,
    /// The device commanded.
    pub device: RobotId,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// When it runs.
    pub schedule: Schedule,
    /// Its executor: what it does.
    pub kind: TaskKind,
    /// Correctors, run before the executor in this order (style.md §6).
    pub correctors: Vec<crate::control::stack::CorrectorKind>,
    /// Safety checks, run after it.
    pub safety: Vec<crate::control::stack::SafetyKind>,
}

/// The kinds of control task.
#[derive(Clone, Debug)]
pub enum TaskKind {
    /// Follow a joint plan (`joint_trajectory`; robots without a task hold still).
    Joint(JointPlan),
    /// Follow a tool path by closed-form IK (`cartesian_path`).
    Cartesian(CartesianPlan),
    /// Aim a C-arm's beam at targets (`carm_aim`).
    Aim(AimPlan),
}

impl TaskKind {
    /// The joint plan, for joint tasks.
    pub fn joint_plan(&self) -> Option<&JointPlan> {
        match self {
            TaskKind::Joint(p) => Some(p),
            _ => None,
        }
    }
}

/// A timed tool path: poses `world_from_tool` that the tool reaches at rest (cubic time
/// scaling `s = 3τ² − 2τ³` between consecutive poses, straight lines and slerp between them).
#[derive(Clone, Debug, PartialEq)]
pub struct CartesianPlan {
    /// (time s, world_from_tool), strictly increasing times; the first is the initial pose at 0.
    pub poses: Vec<(f64, Isometry3<f64>)>,
}

impl CartesianPlan {
    /// The planned tool pose at `t_s`.
    pub fn pose_at(&self, t_s: f64) -> Isometry3<f64> {
        let Some(first) = self.poses.first() else {
            return Isometry3::identity();
        };
        if t_s <= first.0 {
            return first.1;
        }
        let i = self.poses.partition_point(|p| p.0 <= t_s);
        if i >= self.poses.len() {
            return self.poses[self.poses.len() - 1].1;
        }
        let (t0, p0) = self.poses[i - 1];
        let (t1, p1) = self.poses[i];
        let tau = (t_s - t0) / (t1 - t0);
        p0.lerp_slerp(&p1, tau * tau * (3.0 - 2.0 * tau))
    }

    /// Whether the tool dwells at `t_s`: the plan holds one pose there (or has ended), as
    /// opposed to moving between poses.
    pub fn dwells_at(&self, t_s: f64) -> bool {
        let i = self.poses.partition_point(|p| p.0 <= t_s);
        if i == 0 {
            return self.poses.len() <= 1;
        }
        if i >= self.poses.len() {
            return true;
        }
        self.poses[i - 1].1 == self.poses[i].1
    }

    /// Time of the last pose (s).
    pub fn end_s(&self) -> f64 {
        self.poses.last().map_or(0.0, |p| p.0)
    }
}

/// C-arm beam targets.
#[derive(Clone, Debug, PartialEq)]
pub struct AimPlan {
    /// Targets in time order.
    pub targets: Vec<Aim>,
    /// The C-arm's imager, asked for one image at the end of each target's hold.
    pub imager: Option<crate::ids::SensorId>,
}

/// Place the beam centre on `point` with the beam along `direction` by `t_s`, and hold.
#[derive(Clone, Debug, PartialEq)]
pub struct Aim {
    /// Arrival time (s).
    pub t_s: f64,
    /// Target point (world, m).
    pub point: nalgebra::Point3<f64>,
    /// Beam direction, source → detector (world, unit).
    pub direction: Unit<Vector3<f64>>,
    /// Hold time (s); the beam is measured at its end.
    pub hold_s: f64,
}

/// A robot's joint-space plan and the points where it must have settled.
#[derive(Clone, Debug)]
pub struct JointPlan {
    /// Reference trajectory (rad / m).
    pub trajectory: CubicTrajectory,
    /// Settling checks, in time order.
    pub settle_checks: Vec<SettleCheck>,
}

/// "At `t_s` the arm rests at `q`", for the settled-error metric.
#[derive(Clone, Debug, PartialEq)]
pub struct SettleCheck {
    /// Label used in metric names (`wp2`: waypoint index 2).
    pub label: String,
    /// When it is checked (s): end of the hold, or the end of the run for the last waypoint.
    /// A check after the end of the run is not measured (the metric is null).
    pub t_s: f64,
    /// The waypoint (rad / m).
    pub q: Vec<f64>,
}

/// `min ≤ metric ≤ max`.
#[derive(Clone, Debug, PartialEq)]
pub struct Expectation {
    /// Metric name.
    pub metric: String,
    /// Inclusive lower bound.
    pub min: Option<f64>,
    /// Inclusive upper bound.
    pub max: Option<f64>,
}

/// The work a scene asks for, stated by `medrob validate` before anything runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Work {
    /// Physics steps.
    pub ticks: Tick,
    /// Recording samples, when recorded.
    pub record_samples: u64,
    /// Estimated size of the recording (bytes): poses, time series and paths per sample.
    pub record_bytes: f64,
}

impl Model {
    /// What a run of this scene costs: ticks, and the size of its recording.
    pub fn work(&self) -> Work {
        let samples =
            Schedule::new(self.record_hz, self.sim.physics_hz).count_through(self.n_ticks);
        let links: usize = self
            .robots
            .iter()
            .map(|r| r.description.tree.links.len())
            .sum();
        let scalars: usize = self
            .robots
            .iter()
            .map(|r| 2 + 2 * r.description.dof())
            .sum::<usize>()
            + 1;
        // Per sample (measured on the shipped scenes, within 20 %): a pose ≈ 64 B, a scalar
        // ≈ 24 B, a path point ≈ 24 B (two paths a robot); geometry and blueprint ≈ 100 kB.
        let per_sample = 64 * (links + self.bodies.len()) + 24 * scalars + 48 * self.robots.len();
        Work {
            ticks: self.n_ticks,
            record_samples: samples,
            record_bytes: samples as f64 * per_sample as f64 + 100e3 + self.image_bytes(samples),
        }
    }

    /// The x-ray images a recording holds, a byte a pixel (at most one acquisition per record
    /// sample): periodic imagers by their schedule, on-request ones one per target of the aim
    /// tasks asking them. An upper bound: the file compresses noisy images to about 65 %,
    /// noise-free ones to about 30 % (measured on carm_xray's fluoroscopy).
    fn image_bytes(&self, samples: u64) -> f64 {
        let mut bytes = 0.0;
        for (k, s) in self.sensors.iter().enumerate() {
            let (views, px) = match &s.kind {
                SensorKind::Xray(x) => (2.0, x.image.map_or(0, |i| i.size_px)),
                SensorKind::CArm(x) => (1.0, x.image.size_px),
                _ => continue,
            };
            let shots = if s.on_request {
                self.tasks
                    .iter()
                    .filter_map(|t| match &t.kind {
                        TaskKind::Aim(a) if a.imager.map(|i| i.index()) == Some(k) => {
                            Some(a.targets.len() as u64)
                        }
                        _ => None,
                    })
                    .sum()
            } else {
                s.schedule.count_through(self.n_ticks)
            };
            bytes += shots.min(samples) as f64 * views * (px as f64).powi(2);
        }
        bytes
    }
}

impl Names for Model {
    fn robot(&self, id: RobotId) -> &str {
        self.robots.get(id.index()).map_or("?", |r| r.id.as_str())
    }
    fn body(&self, id: BodyId) -> &str {
        self.bodies.get(id.index()).map_or("?", |b| b.id.as_str())
    }
    fn task(&self, id: TaskId) -> &str {
        self.tasks.get(id.index()).map_or("?", |t| t.id.as_str())
    }
    fn sensor(&self, id: SensorId) -> &str {
        self.sensors.get(id.index()).map_or("?", |s| s.id.as_str())
    }
    fn marker(&self, sensor: SensorId, k: usize) -> &str {
        let structure = match self.sensors.get(sensor.index()).map(|s| &s.kind) {
            Some(SensorKind::Optical(o)) => o.markers.get(k).copied(),
            _ => None,
        };
        match (structure, &self.patient) {
            (Some(i), Some(p)) => p.structures.get(i).map_or("?", |s| s.id.as_str()),
            _ => "?",
        }
    }
    fn tool(&self, sensor: SensorId, k: usize) -> &str {
        match self.sensors.get(sensor.index()).map(|s| &s.kind) {
            Some(SensorKind::Optical(o)) => o
                .tools
                .get(k)
                .and_then(|t| self.tools.get(t.index()))
                .map_or("?", |t| t.id.as_str()),
            _ => "?",
        }
    }
}

/// What carries a tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Carrier {
    /// A robot's flange.
    Flange(RobotId),
    /// A scene body.
    Body(BodyId),
}

/// A tracked tool: markers in its own frame, carried by a flange or a body
/// (spec registration §10.2 "Tool pose").
#[derive(Clone, Debug, PartialEq)]
pub struct ToolModel {
    /// Scene id.
    pub id: String,
    /// What carries it.
    pub carrier: Carrier,
    /// The tool frame in the carrier's frame.
    pub carrier_from_tool: Isometry3<f64>,
    /// Marker centres in the tool frame (m).
    pub markers_in_tool: Vec<nalgebra::Point3<f64>>,
    /// The tip in the tool frame (m).
    pub tip_in_tool: nalgebra::Point3<f64>,
}
