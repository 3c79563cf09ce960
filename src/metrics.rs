//! Metrics: read the ground truth after each step (shared/design.md §3, "metrics read
//! ground truth") and reduce it to the numbers of the report.

use std::collections::BTreeMap;

use nalgebra::Point3;
use serde::Serialize;

use crate::clock::Tick;
use crate::model::{BodyKind, Model, RobotTask};
use crate::run::Simulation;
use crate::sim::Entity;
use crate::sim::urdf::AnalyticKind;

/// Something that happened in a run, with its time.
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
    pub metrics: BTreeMap<String, f64>,
    /// Events, at most [`MAX_EVENTS`].
    pub events: Vec<Event>,
    /// Events beyond [`MAX_EVENTS`], counted but not kept.
    pub events_dropped: u64,
    /// Whether the run reached its end.
    pub completed: bool,
}

/// How many events a report keeps.
pub const MAX_EVENTS: usize = 1000;

#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
/// A robot and what it touches.
enum PairKey {
    Body(usize, usize),
    Floor(usize),
    Robots(usize, usize),
}

#[derive(Clone, Debug)]
struct RobotMetrics {
    sum_sq: f64,
    samples: u64,
    max_abs: Vec<f64>,
    ref_now: Vec<f64>,
    ref_prev: Vec<f64>,
    ref_speed_max: Vec<f64>,
    error_now: f64,
    flange_prev: Point3<f64>,
    path_length_m: f64,
    settle_ticks: Vec<Tick>,
    settled: Vec<f64>,
    contacts: u64,
    // Cartesian tasks.
    tool_sum_sq_mm2: f64,
    tool_samples: u64,
    tool_max_mm: f64,
    tool_max_deg: f64,
    tool_error_now_mm: f64,
    dexterity_min: f64,
    dexterity_sum: f64,
    dexterity_samples: u64,
    /// The DH chain of the robot's closed-form model, for the dexterity along a path.
    dh_chain: Option<crate::kinematics::dh::DhChain>,
    // Aim tasks: beam-axis distance (mm) and direction error (deg) at the end of each hold.
    aim_ticks: Vec<Tick>,
    aim_distance_mm: Vec<f64>,
    aim_direction_deg: Vec<f64>,
    beam_distance_now_mm: f64,
    ik_failures: u64,
}

/// Ticks between dexterity evaluations along a Cartesian path.
const DEXTERITY_EVERY: Tick = 10;

/// Running reductions of a run (cloned with the simulation to branch a run).
#[derive(Clone, Debug)]
pub struct Metrics {
    robots: Vec<RobotMetrics>,
    body_contacts: Vec<u64>,
    pairs_now: Vec<PairKey>,
    pairs_prev: Vec<PairKey>,
    contacts_robot_body: u64,
    contacts_robot_robot: u64,
    contact_ticks_robot_body: u64,
    events: Vec<Event>,
    events_dropped: u64,
}

fn nan_max(v: &[f64]) -> f64 {
    if v.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        v.iter().copied().fold(0.0, f64::max)
    }
}

impl Metrics {
    /// Empty reductions for `model`.
    pub fn new(model: &Model) -> Self {
        let hz = model.sim.physics_hz;
        let tick_of = |t_s: f64| crate::clock::ticks_at(t_s, hz);
        let robots = model
            .robots
            .iter()
            .zip(&model.controller.tasks)
            .map(|(r, task)| {
                let n = r.description.dof();
                let (settle_ticks, aim_ticks): (Vec<Tick>, Vec<Tick>) = match task {
                    RobotTask::Joint(plan) => (
                        plan.settle_checks.iter().map(|c| tick_of(c.t_s)).collect(),
                        Vec::new(),
                    ),
                    RobotTask::Aim(plan) => (
                        Vec::new(),
                        plan.targets
                            .iter()
                            .map(|a| tick_of(a.t_s + a.hold_s))
                            .collect(),
                    ),
                    RobotTask::Cartesian(_) => (Vec::new(), Vec::new()),
                };
                RobotMetrics {
                    sum_sq: 0.0,
                    samples: 0,
                    max_abs: vec![0.0; n],
                    ref_now: vec![0.0; n],
                    ref_prev: vec![0.0; n],
                    ref_speed_max: vec![0.0; n],
                    error_now: 0.0,
                    flange_prev: Point3::origin(),
                    path_length_m: 0.0,
                    settled: vec![f64::NAN; settle_ticks.len()],
                    settle_ticks,
                    contacts: 0,
                    tool_sum_sq_mm2: 0.0,
                    tool_samples: 0,
                    tool_max_mm: 0.0,
                    tool_max_deg: 0.0,
                    tool_error_now_mm: 0.0,
                    dexterity_min: f64::INFINITY,
                    dexterity_sum: 0.0,
                    dexterity_samples: 0,
                    dh_chain: match (task, r.description.analytic.map(|a| a.kind)) {
                        (RobotTask::Cartesian(_), Some(AnalyticKind::Elbow6(e))) => Some(e.chain()),
                        (RobotTask::Cartesian(_), Some(AnalyticKind::Lbr7(l))) => Some(l.chain()),
                        _ => None,
                    },
                    aim_distance_mm: vec![f64::NAN; aim_ticks.len()],
                    aim_direction_deg: vec![f64::NAN; aim_ticks.len()],
                    aim_ticks,
                    beam_distance_now_mm: 0.0,
                    ik_failures: 0,
                }
            })
            .collect();
        Self {
            robots,
            body_contacts: vec![0; model.bodies.len()],
            pairs_now: Vec::new(),
            pairs_prev: Vec::new(),
            contacts_robot_body: 0,
            contacts_robot_robot: 0,
            contact_ticks_robot_body: 0,
            events: Vec::new(),
            events_dropped: 0,
        }
    }

    fn event(&mut self, tick: Tick, dt: f64, kind: &str, message: String) {
        if self.events.len() < MAX_EVENTS {
            self.events.push(Event {
                tick,
                t_s: tick as f64 * dt,
                kind: kind.to_string(),
                message,
            });
        } else {
            self.events_dropped += 1;
        }
    }

    /// Reads the simulation after a step (and once at tick 0).
    pub fn observe(&mut self, sim: &Simulation<'_>) {
        let model = sim.model();
        let tick = sim.state().tick;
        let dt = model.sim.dt_s();
        let t_s = tick as f64 * dt;
        for (i, (r, task)) in model.robots.iter().zip(&model.controller.tasks).enumerate() {
            let m = &mut self.robots[i];
            let q = &sim.state().servos[i].q;
            let world_from_flange = sim.link_poses(i)[r.description.flange];
            let flange = Point3::from(world_from_flange.translation.vector);
            if tick > 0 {
                m.path_length_m += (flange - m.flange_prev).norm();
            }
            m.flange_prev = flange;
            match task {
                RobotTask::Joint(plan) => {
                    std::mem::swap(&mut m.ref_prev, &mut m.ref_now);
                    plan.trajectory.eval_into(t_s, &mut m.ref_now, None);
                    let mut worst: f64 = 0.0;
                    for j in 0..q.len() {
                        let e = (m.ref_now[j] - q[j]).abs();
                        worst = worst.max(e);
                        m.max_abs[j] = m.max_abs[j].max(e);
                        m.sum_sq += e * e;
                        if tick > 0 {
                            m.ref_speed_max[j] =
                                m.ref_speed_max[j].max((m.ref_now[j] - m.ref_prev[j]).abs() / dt);
                        }
                    }
                    m.samples += q.len() as u64;
                    m.error_now = worst;
                    for (k, check) in plan.settle_checks.iter().enumerate() {
                        if m.settle_ticks[k] == tick {
                            m.settled[k] = q
                                .iter()
                                .zip(&check.q)
                                .map(|(a, b)| (a - b).abs())
                                .fold(0.0, f64::max);
                        }
                    }
                }
                RobotTask::Cartesian(plan) => {
                    let actual = world_from_flange * r.flange_from_tool;
                    let want = plan.pose_at(t_s);
                    let e_mm = (actual.translation.vector - want.translation.vector).norm() * 1e3;
                    let e_deg = actual.rotation.angle_to(&want.rotation).to_degrees();
                    m.tool_error_now_mm = e_mm;
                    m.tool_max_mm = m.tool_max_mm.max(e_mm);
                    m.tool_max_deg = m.tool_max_deg.max(e_deg);
                    m.tool_sum_sq_mm2 += e_mm * e_mm;
                    m.tool_samples += 1;
                    if tick.is_multiple_of(DEXTERITY_EVERY)
                        && let Some(j) = m.dh_chain.as_ref().and_then(|c| c.jacobian(q).ok())
                    {
                        let d = crate::kinematics::dexterity::dexterity(&j);
                        m.dexterity_min = m.dexterity_min.min(d);
                        m.dexterity_sum += d;
                        m.dexterity_samples += 1;
                    }
                }
                RobotTask::Aim(plan) => {
                    let o5 = world_from_flange.translation.vector;
                    let u = world_from_flange.rotation * nalgebra::Vector3::z();
                    let current = plan.targets.iter().rposition(|a| a.t_s <= t_s).unwrap_or(0);
                    if let Some(a) = plan.targets.get(current) {
                        m.beam_distance_now_mm = (a.point.coords - o5).cross(&u).norm() * 1e3;
                    }
                    for (k, a) in plan.targets.iter().enumerate() {
                        if m.aim_ticks[k] == tick {
                            m.aim_distance_mm[k] = (a.point.coords - o5).cross(&u).norm() * 1e3;
                            m.aim_direction_deg[k] =
                                crate::math::angle_between(&u, &a.direction).to_degrees();
                        }
                    }
                }
            }
        }
        for (robot, kind, msg) in &sim.last_report().events {
            if *kind == "ik_failure" {
                self.robots[*robot].ik_failures += 1;
            }
            self.event(tick, dt, kind, msg.clone());
        }

        // Contact episodes: a pair counts once each time it starts touching.
        self.pairs_now.clear();
        for c in sim.contacts() {
            self.pairs_now.push(match c.other {
                Entity::Body(b) => PairKey::Body(c.robot, b),
                Entity::Floor => PairKey::Floor(c.robot),
                Entity::RobotLink { robot, .. } => {
                    PairKey::Robots(c.robot.min(robot), c.robot.max(robot))
                }
            });
        }
        self.pairs_now.sort();
        self.pairs_now.dedup();
        if self
            .pairs_now
            .iter()
            .any(|p| !matches!(p, PairKey::Robots(..)))
        {
            self.contact_ticks_robot_body += 1;
        }
        let started: Vec<PairKey> = self
            .pairs_now
            .iter()
            .filter(|p| self.pairs_prev.binary_search(p).is_err())
            .cloned()
            .collect();
        for p in started {
            let (msg, robots): (String, Vec<usize>) = match p {
                PairKey::Body(r, b) => {
                    self.contacts_robot_body += 1;
                    self.body_contacts[b] += 1;
                    (
                        format!(
                            "robot `{}` touches body `{}`",
                            model.robots[r].id, model.bodies[b].id
                        ),
                        vec![r],
                    )
                }
                PairKey::Floor(r) => {
                    self.contacts_robot_body += 1;
                    (
                        format!("robot `{}` touches the floor", model.robots[r].id),
                        vec![r],
                    )
                }
                PairKey::Robots(a, b) => {
                    self.contacts_robot_robot += 1;
                    (
                        format!(
                            "robot `{}` touches robot `{}`",
                            model.robots[a].id, model.robots[b].id
                        ),
                        vec![],
                    )
                }
            };
            for r in robots {
                self.robots[r].contacts += 1;
            }
            self.event(tick, dt, "contact_started", msg);
        }
        std::mem::swap(&mut self.pairs_prev, &mut self.pairs_now);
        if sim.last_report().non_finite {
            self.event(
                tick,
                dt,
                "non_finite",
                "rapier quarantined a body with non-finite numbers; the run stops".into(),
            );
        }
    }

    /// The largest joint tracking error of robot `i` at the last observed tick (rad).
    pub fn tracking_error_now(&self, i: usize) -> f64 {
        self.robots[i].error_now
    }

    /// Tool position error of robot `i` (Cartesian task) at the last observed tick (mm).
    pub fn tool_error_now_mm(&self, i: usize) -> f64 {
        self.robots[i].tool_error_now_mm
    }

    /// Distance of robot `i`'s current aim target from its beam axis (mm).
    pub fn beam_distance_now_mm(&self, i: usize) -> f64 {
        self.robots[i].beam_distance_now_mm
    }

    /// Contact episodes between robots and bodies (or the floor) so far.
    pub fn contacts_robot_body(&self) -> u64 {
        self.contacts_robot_body
    }

    /// The final metrics.
    pub fn finish(self, sim: &Simulation<'_>, completed: bool) -> Simulated {
        let model = sim.model();
        let mut out = BTreeMap::new();
        out.insert(
            "run_completed".to_string(),
            if completed { 1.0 } else { 0.0 },
        );
        out.insert(
            "contacts_robot_body".into(),
            self.contacts_robot_body as f64,
        );
        out.insert(
            "contacts_robot_robot".into(),
            self.contacts_robot_robot as f64,
        );
        out.insert(
            "contact_time_robot_body_s".into(),
            self.contact_ticks_robot_body as f64 * model.sim.dt_s(),
        );
        for (i, (r, task)) in model.robots.iter().zip(&model.controller.tasks).enumerate() {
            let m = &self.robots[i];
            let id = &r.id;
            out.insert(format!("{id}.flange_path_length_m"), m.path_length_m);
            out.insert(
                format!("{id}.saturated_ticks"),
                sim.state().servos[i].saturated_ticks as f64,
            );
            out.insert(format!("{id}.contacts_robot_body"), m.contacts as f64);
            match task {
                RobotTask::Joint(plan) => {
                    let bound = r.servo.tracking_bound(
                        &m.ref_speed_max,
                        model.controller.schedule.period_ticks() * model.sim.dt_s(),
                    );
                    let ratio = m
                        .max_abs
                        .iter()
                        .zip(&bound)
                        .map(|(e, b)| {
                            if *b > 0.0 {
                                e / b
                            } else if *e > 1e-12 {
                                f64::INFINITY
                            } else {
                                0.0
                            }
                        })
                        .fold(0.0, f64::max);
                    let rms = if m.samples > 0 {
                        (m.sum_sq / m.samples as f64).sqrt()
                    } else {
                        0.0
                    };
                    out.insert(format!("{id}.tracking_error_rms_rad"), rms);
                    out.insert(
                        format!("{id}.tracking_error_max_rad"),
                        m.max_abs.iter().copied().fold(0.0, f64::max),
                    );
                    out.insert(
                        format!("{id}.tracking_error_bound_rad"),
                        bound.iter().copied().fold(0.0, f64::max),
                    );
                    out.insert(format!("{id}.tracking_error_bound_ratio"), ratio);
                    out.insert(
                        format!("{id}.settled_joint_error_max_rad"),
                        nan_max(&m.settled),
                    );
                    for (c, v) in plan.settle_checks.iter().zip(&m.settled) {
                        out.insert(format!("{id}.settled_joint_error_{}_rad", c.label), *v);
                    }
                }
                RobotTask::Cartesian(_) => {
                    let rms = if m.tool_samples > 0 {
                        (m.tool_sum_sq_mm2 / m.tool_samples as f64).sqrt()
                    } else {
                        0.0
                    };
                    out.insert(format!("{id}.tool_position_error_max_mm"), m.tool_max_mm);
                    out.insert(format!("{id}.tool_position_error_rms_mm"), rms);
                    out.insert(
                        format!("{id}.tool_orientation_error_max_deg"),
                        m.tool_max_deg,
                    );
                    let (dmin, dmean) = if m.dexterity_samples > 0 {
                        (
                            m.dexterity_min,
                            m.dexterity_sum / m.dexterity_samples as f64,
                        )
                    } else {
                        (f64::NAN, f64::NAN)
                    };
                    out.insert(format!("{id}.dexterity_min"), dmin);
                    out.insert(format!("{id}.dexterity_mean"), dmean);
                    out.insert(format!("{id}.ik_failures"), m.ik_failures as f64);
                }
                RobotTask::Aim(_) => {
                    out.insert(
                        format!("{id}.beam_axis_distance_max_mm"),
                        nan_max(&m.aim_distance_mm),
                    );
                    out.insert(
                        format!("{id}.beam_direction_error_max_deg"),
                        nan_max(&m.aim_direction_deg),
                    );
                    out.insert(format!("{id}.ik_failures"), m.ik_failures as f64);
                    for (k, v) in m.aim_distance_mm.iter().enumerate() {
                        out.insert(format!("{id}.beam_axis_distance_aim{k}_mm"), *v);
                    }
                }
            }
        }
        for (i, b) in model.bodies.iter().enumerate() {
            out.insert(
                format!("{}.robot_contacts", b.id),
                self.body_contacts[i] as f64,
            );
            if !matches!(b.kind, BodyKind::Static) {
                let start = match &b.kind {
                    BodyKind::Kinematic(m) => m.pose_at(&b.world_from_body, 0.0),
                    _ => b.world_from_body,
                };
                let now = sim.world().body_pose(i);
                out.insert(
                    format!("{}.displacement_m", b.id),
                    (now.translation.vector - start.translation.vector).norm(),
                );
            }
        }
        Simulated {
            metrics: out,
            events: self.events,
            events_dropped: self.events_dropped,
            completed,
        }
    }
}
