//! The compiled, immutable model of a run (style.md §2.1): ids resolved to indices, all
//! units SI, rates as schedules, random scene elements drawn from the seed. Built once by
//! [`crate::scene::load`]; everything that changes per step lives in [`crate::engine`].

use std::path::PathBuf;

use crate::clock::{Schedule, Tick};
use crate::events::Names;
use crate::ids::{BodyId, RobotId, SensorId, StageId, TaskId};
use crate::sensors::SensorModel;
use crate::sim::SimParams;

// The parts the model aggregates live below it, beside what reads them; they are named here
// too so that the layers above (scene, output, cli) find the whole model in one place.
pub use crate::control::carm_aim::{Aim, AimPlan};
pub use crate::control::cartesian::CartesianPlan;
pub use crate::control::joint::{JointPlan, SettleCheck};
pub use crate::control::task::{TaskKind, TaskModel};
pub use crate::room::body::{BodyKind, BodyModel, BodyMotion};
pub use crate::room::robot::RobotModel;
pub use crate::room::tool::{Carrier, ToolModel};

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
    /// The surgeon's hands (motion sources that write inputs).
    pub hands: Vec<crate::sources::hand::HandModel>,
    /// Input channels written between steps (by the hands or from outside).
    pub input_channels: Vec<crate::inputs::InputModel>,
    /// The phantom patient, if the scene has one.
    pub patient: Option<crate::sources::patient::PatientModel>,
    /// Tracked tools (marker sets).
    pub tools: Vec<ToolModel>,
    /// Calibration stages (run before the tasks in each tick).
    pub stages: Vec<crate::navigation::StageModel>,
    /// Pass/fail conditions.
    pub expectations: Vec<Expectation>,
    /// The effective scene text (after `--set`).
    pub effective_toml: String,
    /// `[plan]`: radiosurgery inverse planning, for `medrob plan`.
    pub plan: Option<crate::treatment::PlanModel>,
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
    /// The same room with its hands taken out and every input channel written from outside:
    /// the model a logged run is replayed on (its inputs fed by `Simulation::set_input`).
    pub fn with_external_inputs(&self) -> Model {
        let mut m = self.clone();
        m.sources
            .retain(|s| !matches!(s, crate::sources::SourceKind::Hand(_)));
        for c in &mut m.input_channels {
            c.writer = crate::inputs::InputWriter::External;
        }
        m
    }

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
            let Some(images) = s.kind.capabilities().images else {
                continue;
            };
            let (views, px) = (images.views as f64, images.spec.size_px);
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
        let structure = self
            .sensors
            .get(sensor.index())
            .and_then(|s| s.kind.watched_markers().get(k).copied());
        match (structure, &self.patient) {
            (Some(i), Some(p)) => p.structures.get(i).map_or("?", |s| s.id.as_str()),
            _ => "?",
        }
    }
    fn tool(&self, sensor: SensorId, k: usize) -> &str {
        self.sensors
            .get(sensor.index())
            .and_then(|s| s.kind.watched_tools().get(k))
            .and_then(|t| self.tools.get(t.index()))
            .map_or("?", |t| t.id.as_str())
    }
    fn stage(&self, id: StageId) -> &str {
        self.stages.get(id.index()).map_or("?", |c| c.id.as_str())
    }
}
