//! Probes (design.md §2.1): each concern of the report owns one probe. A probe declares its
//! metric names, observes every step through the read-only [`Observation`], finishes into the
//! report and logs its own time series to the recorder. The list of names validation checks
//! expectations against is the probes' own ([`metric_names`]), so a new metric is one probe
//! edit.
//!
//! Kinds: the run itself ([`run_probe`]), contacts ([`contacts`]), each robot's path and drive
//! ([`robot`]), the moved bodies ([`bodies`]), and one per task kind: joint tracking
//! ([`joint_tracking`]), the tool path ([`tool_path`]) and the beam ([`beam`]), and one per
//! task with correctors or safety checks ([`stack`]).

pub mod beam;
pub mod bodies;
pub mod calibration;
pub mod contacts;
pub mod drr;
pub mod force;
pub mod imager;
pub mod joint_tracking;
pub mod magnetic;
pub mod motion;
pub mod patient;
pub mod registration;
pub mod replication;
pub mod robot;
pub mod run_probe;
pub mod stack;
pub mod stereotaxy;
pub mod tool_path;
pub mod tracker;
pub mod wall;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::clock::Tick;
use crate::engine::Observation;
use crate::ids::{RobotId, SensorId, TaskId};
use crate::model::{Model, TaskKind};

/// Metric values by name (NaN where a metric could not be measured).
pub type MetricMap = BTreeMap<String, f64>;

/// A time series a probe logs: one entity, with one value per name at each sample (one
/// unnamed value when `names` is empty). A robot's joints are one entity with a value per
/// joint: fewer, larger chunks for rerun to write.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesSpec {
    /// Entity path.
    pub entity: String,
    /// Names of its values (the lines of its plot); empty for a single value.
    pub names: Vec<String>,
    /// Drawn as points (values that exist at instants, NaN between) instead of lines.
    pub points: bool,
}

impl SeriesSpec {
    /// Values per sample.
    pub fn width(&self) -> usize {
        self.names.len().max(1)
    }
}

impl SeriesSpec {
    /// A robot's joints as two series, `metrics/joints/<robot>/q_rad` and `…/<second>` (the
    /// reference or the command), a value per joint, the second's names marked by `label`.
    pub fn joints(
        robot: &crate::model::RobotModel,
        second: &str,
        label: &str,
        out: &mut Vec<Self>,
    ) {
        for (leaf, suffix) in [("q_rad", String::new()), (second, format!(" {label}"))] {
            out.push(Self {
                entity: format!("metrics/joints/{}/{leaf}", robot.id),
                names: robot
                    .description
                    .joint_names
                    .iter()
                    .map(|j| format!("{j}{suffix}"))
                    .collect(),
                points: false,
            });
        }
    }
}

impl SeriesSpec {
    /// A robot's joints and the set-point its drive interpolates towards
    /// ([`SeriesSpec::joints`] with `q_cmd_rad`, labelled `commanded`), sampled by
    /// [`sample_commanded_joints`].
    pub fn commanded_joints(robot: &crate::model::RobotModel, out: &mut Vec<Self>) {
        Self::joints(robot, "q_cmd_rad", "commanded", out);
    }
}

/// One sample of the two series [`SeriesSpec::commanded_joints`] declares: the drive's
/// joints and the set-point it interpolates towards.
pub fn sample_commanded_joints(view: &Observation<'_>, robot: RobotId, out: &mut Vec<f64>) {
    let drive = view.drive(robot);
    out.extend_from_slice(&drive.q);
    out.extend_from_slice(&drive.ramp_to);
}

impl From<String> for SeriesSpec {
    fn from(entity: String) -> Self {
        Self {
            entity,
            names: Vec::new(),
            points: false,
        }
    }
}

impl From<&str> for SeriesSpec {
    fn from(entity: &str) -> Self {
        entity.to_string().into()
    }
}

/// The contract of a probe.
pub trait Probe {
    /// Appends the names of the metrics it reports, in report order.
    fn names(&self, model: &Model, out: &mut Vec<String>);
    /// Reads the room after a step (and once at tick 0).
    fn observe(&mut self, view: &Observation<'_>);
    /// Writes its metrics.
    fn finish(&self, view: &Observation<'_>, completed: bool, out: &mut MetricMap);
    /// Appends the series it logs (default: none).
    fn series(&self, _model: &Model, _out: &mut Vec<SeriesSpec>) {}
    /// Appends each series' values ([`SeriesSpec::width`] each), in [`Probe::series`] order,
    /// for the current tick.
    fn sample(&self, _view: &Observation<'_>, _out: &mut Vec<f64>) {}
    /// Plot panels for its series: (title, entity origin).
    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[]
    }
}

/// The kinds of probe.
#[derive(Clone, Debug)]
pub enum ProbeKind {
    /// Whether the run completed.
    Run(run_probe::RunProbe),
    /// Contact episodes and contact time.
    Contacts(contacts::ContactsProbe),
    /// One robot's flange path, saturation and contacts.
    Robot(robot::RobotProbe),
    /// Displacement of non-static bodies.
    Bodies(bodies::BodiesProbe),
    /// A joint task's tracking and settling.
    JointTracking(joint_tracking::JointTrackingProbe),
    /// A Cartesian task's tool error and dexterity.
    ToolPath(tool_path::ToolPathProbe),
    /// A C-arm task's beam axis against its targets.
    Beam(beam::BeamProbe),
    /// The patient's motion against its model.
    Patient(Box<patient::PatientProbe>),
    /// An optical tracker's accuracy, visibility and staleness.
    Tracker(Box<tracker::TrackerProbe>),
    /// A magnetic tracker's accuracy, near metal and far from it.
    Magnetic(Box<magnetic::MagneticProbe>),
    /// An x-ray imager's exposures and localisation error.
    Imager(Box<imager::ImagerProbe>),
    /// A task's correctors and safety checks, and its true error to plan.
    Stack(Box<stack::StackProbe>),
    /// A motion-compensated beam (mode 3).
    Motion(Box<motion::MotionProbe>),
    /// A calibration stage's result against the truth.
    Calibration(calibration::CalibrationProbe),
    /// A digitiser's points.
    Digitise(calibration::DigitiseProbe),
    /// A hand-eye calibration against the truth.
    HandEye(calibration::HandEyeProbe),
    /// A C-arm focal-length calibration against the truth.
    CarmFocal(calibration::CarmFocalProbe),
    /// A navigated task's accuracy chain.
    Registration(Box<registration::RegistrationProbe>),
    /// A mode-2 task registered on DRRs.
    Drr(Box<drr::DrrProbe>),
    /// A mode-1 task registered to a stereotaxic frame.
    Stereotaxy(Box<stereotaxy::StereotaxyProbe>),
    /// A virtual wall (mode 4).
    Wall(Box<wall::WallProbe>),
    /// A master console (mode 5).
    Console(Box<replication::ConsoleProbe>),
    /// A replicator (mode 5).
    Replication(Box<replication::ReplicationProbe>),
    /// The forces at the force/torque sensors.
    Force(force::ForceProbe),
}

impl ProbeKind {
    fn probe(&self) -> &dyn Probe {
        match self {
            ProbeKind::Run(p) => p,
            ProbeKind::Contacts(p) => p,
            ProbeKind::Robot(p) => p,
            ProbeKind::Bodies(p) => p,
            ProbeKind::JointTracking(p) => p,
            ProbeKind::ToolPath(p) => p,
            ProbeKind::Beam(p) => p,
            ProbeKind::Patient(p) => p.as_ref(),
            ProbeKind::Tracker(p) => p.as_ref(),
            ProbeKind::Magnetic(p) => p.as_ref(),
            ProbeKind::Imager(p) => p.as_ref(),
            ProbeKind::Stack(p) => p.as_ref(),
            ProbeKind::Motion(p) => p.as_ref(),
            ProbeKind::Calibration(p) => p,
            ProbeKind::Digitise(p) => p,
            ProbeKind::HandEye(p) => p,
            ProbeKind::CarmFocal(p) => p,
            ProbeKind::Registration(p) => p.as_ref(),
            ProbeKind::Drr(p) => p.as_ref(),
            ProbeKind::Stereotaxy(p) => p.as_ref(),
            ProbeKind::Wall(p) => p.as_ref(),
            ProbeKind::Console(p) => p.as_ref(),
            ProbeKind::Replication(p) => p.as_ref(),
            ProbeKind::Force(p) => p,
        }
    }

    fn probe_mut(&mut self) -> &mut dyn Probe {
        match self {
            ProbeKind::Run(p) => p,
            ProbeKind::Contacts(p) => p,
            ProbeKind::Robot(p) => p,
            ProbeKind::Bodies(p) => p,
            ProbeKind::JointTracking(p) => p,
            ProbeKind::ToolPath(p) => p,
            ProbeKind::Beam(p) => p,
            ProbeKind::Patient(p) => p.as_mut(),
            ProbeKind::Tracker(p) => p.as_mut(),
            ProbeKind::Magnetic(p) => p.as_mut(),
            ProbeKind::Imager(p) => p.as_mut(),
            ProbeKind::Stack(p) => p.as_mut(),
            ProbeKind::Motion(p) => p.as_mut(),
            ProbeKind::Calibration(p) => p,
            ProbeKind::Digitise(p) => p,
            ProbeKind::HandEye(p) => p,
            ProbeKind::CarmFocal(p) => p,
            ProbeKind::Registration(p) => p.as_mut(),
            ProbeKind::Drr(p) => p.as_mut(),
            ProbeKind::Stereotaxy(p) => p.as_mut(),
            ProbeKind::Wall(p) => p.as_mut(),
            ProbeKind::Console(p) => p.as_mut(),
            ProbeKind::Replication(p) => p.as_mut(),
            ProbeKind::Force(p) => p,
        }
    }
}

/// Something that happened in a run, with its time, in words (the report's form of a
/// [`crate::events::RunEvent`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Tick at which it was seen.
    pub tick: Tick,
    /// Simulated time (s).
    pub t_s: f64,
    /// Kind, e.g. `contact_started`, `non_finite`.
    pub kind: String,
    /// What happened, naming the entities.
    pub message: String,
}

/// The metrics and events of a finished run.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulated {
    /// Metric values by name (NaN where a metric could not be measured).
    pub metrics: MetricMap,
    /// Events, at most [`MAX_EVENTS`].
    pub events: Vec<Event>,
    /// Events beyond [`MAX_EVENTS`], counted but not kept.
    pub events_dropped: u64,
    /// Whether the run reached its end.
    pub completed: bool,
}

/// How many events a report keeps.
pub const MAX_EVENTS: usize = 1000;

/// Metrics the driver adds from the wall clock (left out of determinism checks).
pub const PERFORMANCE_METRICS: [&str; 2] = ["real_time_factor", "steps_per_second"];

/// Every probe of a run, and its event log (cloned with the simulation to branch a run).
#[derive(Clone, Debug)]
pub struct Probes {
    list: Vec<ProbeKind>,
    events: Vec<Event>,
    events_dropped: u64,
}

impl Probes {
    /// The probes `model` needs: the run, one per robot, one per task, contacts, bodies.
    pub fn for_model(model: &Model) -> Self {
        let mut list = vec![ProbeKind::Run(run_probe::RunProbe)];
        for i in 0..model.robots.len() {
            list.push(ProbeKind::Robot(robot::RobotProbe::new(
                RobotId::from_index(i),
            )));
        }
        for (k, t) in model.tasks.iter().enumerate() {
            let id = TaskId::from_index(k);
            list.push(match &t.kind {
                TaskKind::Joint(p) => {
                    ProbeKind::JointTracking(joint_tracking::JointTrackingProbe::new(model, id, p))
                }
                TaskKind::Cartesian(_) => {
                    ProbeKind::ToolPath(tool_path::ToolPathProbe::new(model, id))
                }
                TaskKind::Aim(p) => ProbeKind::Beam(beam::BeamProbe::new(model, id, p)),
                TaskKind::VirtualWall(_) => match wall::WallProbe::new(model, id) {
                    Some(p) => ProbeKind::Wall(Box::new(p)),
                    None => ProbeKind::Run(run_probe::RunProbe),
                },
                TaskKind::Console(_) => {
                    ProbeKind::Console(Box::new(replication::ConsoleProbe::new(model, id)))
                }
                TaskKind::Replication(_) => {
                    ProbeKind::Replication(Box::new(replication::ReplicationProbe::new(model, id)))
                }
            });
            if let Some(p) = stack::StackProbe::new(model, id) {
                list.push(ProbeKind::Stack(Box::new(p)));
            }
            if let Some(p) = motion::MotionProbe::new(model, id) {
                list.push(ProbeKind::Motion(Box::new(p)));
            }
        }
        if let Some(p) = force::ForceProbe::new(model) {
            list.push(ProbeKind::Force(p));
        }
        if let Some(p) = &model.patient {
            list.push(ProbeKind::Patient(Box::new(patient::PatientProbe::new(p))));
        }
        for (k, s) in model.sensors.iter().enumerate() {
            let id = SensorId::from_index(k);
            let can = s.kind.capabilities();
            if let crate::sensors::SensorKind::Magnetic(_) = &s.kind {
                list.push(ProbeKind::Magnetic(Box::new(magnetic::MagneticProbe::new(
                    model, id,
                ))));
            } else if can.tracks {
                list.push(ProbeKind::Tracker(Box::new(tracker::TrackerProbe::new(
                    model, id,
                ))));
            } else if can.localises || can.images.is_some() {
                list.push(ProbeKind::Imager(Box::new(imager::ImagerProbe::new(
                    model, id,
                ))));
            }
        }
        for (k, stage) in model.stages.iter().enumerate() {
            let id = crate::ids::StageId::from_index(k);
            list.push(match stage.kind {
                crate::navigation::StageKind::Pivot(_) => {
                    ProbeKind::Calibration(calibration::CalibrationProbe::new(id))
                }
                crate::navigation::StageKind::Digitise(_) => {
                    ProbeKind::Digitise(calibration::DigitiseProbe::new(id))
                }
                crate::navigation::StageKind::HandEye(_) => {
                    ProbeKind::HandEye(calibration::HandEyeProbe::new(id))
                }
                crate::navigation::StageKind::CarmFocal(_) => {
                    ProbeKind::CarmFocal(calibration::CarmFocalProbe::new(id))
                }
            });
        }
        for p in registration::RegistrationProbe::for_model(model) {
            list.push(ProbeKind::Registration(Box::new(p)));
        }
        for p in drr::DrrProbe::for_model(model) {
            list.push(ProbeKind::Drr(Box::new(p)));
        }
        for p in stereotaxy::StereotaxyProbe::for_model(model) {
            list.push(ProbeKind::Stereotaxy(Box::new(p)));
        }
        list.push(ProbeKind::Contacts(contacts::ContactsProbe::new(model)));
        list.push(ProbeKind::Bodies(bodies::BodiesProbe));
        Self {
            list,
            events: Vec::new(),
            events_dropped: 0,
        }
    }

    /// Every metric name of the report, in report order (the probes', then performance).
    pub fn names(&self, model: &Model) -> Vec<String> {
        let mut names = Vec::new();
        for p in &self.list {
            p.probe().names(model, &mut names);
        }
        names.extend(PERFORMANCE_METRICS.iter().map(|s| s.to_string()));
        names
    }

    /// Every probe reads the room after a step; the step's events enter the log.
    pub fn observe(&mut self, view: &Observation<'_>) {
        for p in &mut self.list {
            p.probe_mut().observe(view);
        }
        let model = view.model();
        for e in view.events() {
            if self.events.len() < MAX_EVENTS {
                self.events.push(Event {
                    tick: view.tick(),
                    t_s: view.t_s(),
                    kind: e.kind().to_string(),
                    message: e.describe(model),
                });
            } else {
                self.events_dropped += 1;
            }
        }
    }

    /// The series every probe logs, in [`Self::sample_into`] order.
    pub fn series(&self, model: &Model) -> Vec<SeriesSpec> {
        let mut out = Vec::new();
        for p in &self.list {
            p.probe().series(model, &mut out);
        }
        out
    }

    /// The current value of every series.
    pub fn sample_into(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.clear();
        for p in &self.list {
            p.probe().sample(view, out);
        }
    }

    /// The plot panels of the probes, without repeats, in probe order.
    pub fn panels(&self) -> Vec<(&'static str, &'static str)> {
        let mut out: Vec<(&'static str, &'static str)> = Vec::new();
        for p in &self.list {
            for panel in p.probe().panels() {
                if !out.contains(panel) {
                    out.push(*panel);
                }
            }
        }
        out
    }

    /// The final metrics and the event log.
    pub fn finish(self, view: &Observation<'_>, completed: bool) -> Simulated {
        let mut metrics = MetricMap::new();
        for p in &self.list {
            p.probe().finish(view, completed, &mut metrics);
        }
        Simulated {
            metrics,
            events: self.events,
            events_dropped: self.events_dropped,
            completed,
        }
    }
}

/// Names of every metric a run of `model` reports: what validation checks expectations
/// against.
pub fn metric_names(model: &Model) -> Vec<String> {
    Probes::for_model(model).names(model)
}

/// Whether a metric depends on the machine (wall clock), so determinism checks skip it.
pub fn is_performance_metric(name: &str) -> bool {
    PERFORMANCE_METRICS.contains(&name)
}

/// The largest value, NaN if any is NaN (a check that could not be measured).
fn nan_max(v: &[f64]) -> f64 {
    if v.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        v.iter().copied().fold(0.0, f64::max)
    }
}

/// `sqrt(sum / n)`, 0 without samples.
fn rms(sum_sq: f64, n: u64) -> f64 {
    if n > 0 {
        (sum_sq / n as f64).sqrt()
    } else {
        0.0
    }
}
