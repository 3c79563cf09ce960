//! The stack keys of `[[task]]` entries (style.md §6): `correctors`, `safety` and their
//! parameter tables, checked against the executor they feed and the sensors and tools they
//! read; and the one executor key that names a sensor, a `carm_aim` task's `imager`. Runs
//! after the sensors are built, since these keys name them.

use crate::bounds::{self, fmt_num};
use crate::clock::ticks_at;
use crate::control::beam_enable::BeamEnable;
use crate::control::hold_when_stale::HoldWhenStale;
use crate::control::image_guided::ImageGuided;
use crate::control::motion_compensation::{Correlation, LatencyCalibration, MotionCompensation};
use crate::control::stack::{CorrectorKind, SafetyKind};
use crate::ids::SensorId;
use crate::model::{Carrier, RobotModel, TaskKind, TaskModel, ToolModel};
use crate::motion::double_correlation::PhaseTargets;
use crate::motion::predictors::Params;
use crate::motion::updater::ModelKind;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{
    BeamEnableSection, CorrelationModelSpec, HoldWhenStaleSection, ImageGuidedSection,
    MotionCompensationSection, StackSection,
};
use crate::sensors::{SensorKind, SensorModel};
use crate::sources::patient::PatientModel;

use super::check::Checker;
use crate::text::backticked;

/// What the stacks read: the built sensors and tools, the scene's clock, and what was
/// rejected already.
pub(super) struct StackInputs<'a> {
    pub sensors: &'a [SensorModel],
    pub tools: &'a [ToolModel],
    pub robot_ids: &'a [&'a str],
    pub robots: &'a [RobotModel],
    pub patient: Option<&'a PatientModel>,
    pub physics_hz: f64,
    pub rejected: &'a [String],
}

/// Fills each task's correctors and safety checks from its `[[task]]` entry. Returns the
/// ids of the tasks whose stack had a problem (their metrics are not reported as unknown).
pub(super) fn compile_stacks(
    c: &mut Checker,
    file: &Parsed,
    tasks: &mut [TaskModel],
    inputs: &StackInputs<'_>,
) -> Vec<String> {
    let mut rejected = Vec::new();
    for (i, entry, stack) in &file.task {
        let tp = KeyPath::root().key("task").index(*i);
        let device = entry.device();
        if inputs.rejected.iter().any(|r| r == device) {
            continue;
        }
        let Some(task) = tasks
            .iter_mut()
            .find(|t| inputs.robot_ids.get(t.device.index()) == Some(&device))
        else {
            continue;
        };
        let before = c.problems.len();
        if let crate::scene::schema::TaskSection::Aim(a) = entry
            && let Some(name) = &a.imager
        {
            let imager = aim_imager(c, &tp.key("imager"), name, task, inputs);
            if let TaskKind::Aim(plan) = &mut task.kind {
                plan.imager = imager;
            }
        }
        let (correctors, safety) = stack_of(c, &tp, stack, task, inputs);
        let lost = correctors.len() < stack.correctors.len() || safety.len() < stack.safety.len();
        task.correctors = correctors;
        task.safety = safety;
        // A stack with a problem, or one that lost a part to a sensor rejected for its own
        // problems: its metrics are follow-ons, not reported unknown.
        if c.problems.len() > before || lost {
            rejected.push(task.id.clone());
        }
    }
    rejected
}

/// The `imager` of a `carm_aim` task: a `c_arm` imager riding on the task's C-arm.
fn aim_imager(
    c: &mut Checker,
    at: &KeyPath,
    name: &str,
    task: &TaskModel,
    inputs: &StackInputs<'_>,
) -> Option<SensorId> {
    let imager = sensor_of(
        c,
        at.clone(),
        Some(name),
        inputs,
        |k| matches!(k, SensorKind::CArm(_)),
        ("a", "C-arm imager"),
    )?;
    if let SensorKind::CArm(x) = &inputs.sensors[imager.index()].kind
        && x.robot != task.device
    {
        c.problems.push(Problem::at(
            at.clone(),
            format!("\"{name}\""),
            format!(
                "rides on {}, not on this task's C-arm {}",
                inputs.robot_ids.get(x.robot.index()).unwrap_or(&"?"),
                inputs.robot_ids.get(task.device.index()).unwrap_or(&"?")
            ),
        ));
        return None;
    }
    Some(imager)
}

fn stack_of(
    c: &mut Checker,
    tp: &KeyPath,
    stack: &StackSection,
    task: &TaskModel,
    inputs: &StackInputs<'_>,
) -> (Vec<CorrectorKind>, Vec<SafetyKind>) {
    let executor = &task.kind;
    let mut correctors = Vec::new();
    let mut safety = Vec::new();
    // A parameter table without its kind in the list would be silently ignored.
    for (names, list_key, listed) in [
        (&CorrectorKind::NAMES[..], "correctors", &stack.correctors),
        (&SafetyKind::NAMES[..], "safety", &stack.safety),
    ] {
        for &key in names {
            if stack.has_table(key) && !listed.iter().any(|k| k == key) {
                c.problems.push(Problem::missing(
                    tp.key(key),
                    format!(
                        "is given but `{key}` is not in {list_key}; add it there, or remove the table"
                    ),
                ));
            }
        }
    }
    for (k, name) in stack.correctors.iter().enumerate() {
        let kp = tp.key("correctors").index(k);
        if stack.correctors[..k].contains(name) {
            c.problems
                .push(Problem::at(kp, format!("\"{name}\""), "is listed twice"));
            continue;
        }
        match name.as_str() {
            "image_guided" => {
                if matches!(executor, TaskKind::Joint(_)) {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "corrects poses, and a joint_trajectory has none: use executor = \"cartesian_path\" or \"carm_aim\"",
                    ));
                    continue;
                }
                let section = stack.image_guided.clone().unwrap_or(ImageGuidedSection {
                    imager: None,
                    threshold_mm: 1.0,
                    threshold_deg: 1.0,
                    stop_mm: 5.0,
                    rotation: true,
                });
                if let Some(g) = image_guided(c, &tp.key("image_guided"), &section, inputs) {
                    correctors.push(CorrectorKind::ImageGuided(g));
                }
            }
            "motion_compensation" => {
                if !matches!(executor, TaskKind::Cartesian(_)) {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "moves the beam poses of a plan: use executor = \"cartesian_path\" with the beam nodes as tool poses",
                    ));
                    continue;
                }
                match &stack.motion_compensation {
                    Some(m) => {
                        if let Some(m) =
                            motion_compensation(c, &tp.key("motion_compensation"), m, task, inputs)
                        {
                            correctors.push(CorrectorKind::MotionCompensation(Box::new(m)));
                        }
                    }
                    None => c.problems.push(Problem::missing(
                        tp.key("motion_compensation"),
                        "motion_compensation needs its table: [task.motion_compensation] with target_xyz_m = [x, y, z] (the planned target)",
                    )),
                }
            }
            _ => c.problems.push(Problem::at(
                kp,
                format!("\"{name}\""),
                format!(
                    "is not a corrector (correctors: {})",
                    backticked(&CorrectorKind::NAMES)
                ),
            )),
        }
    }
    for (k, name) in stack.safety.iter().enumerate() {
        let kp = tp.key("safety").index(k);
        if stack.safety[..k].contains(name) {
            c.problems
                .push(Problem::at(kp, format!("\"{name}\""), "is listed twice"));
            continue;
        }
        match name.as_str() {
            "hold_when_stale" => match &stack.hold_when_stale {
                Some(h) => {
                    if let Some(h) = hold_when_stale(c, &tp.key("hold_when_stale"), h, inputs) {
                        safety.push(SafetyKind::HoldWhenStale(h));
                    }
                }
                None => c.problems.push(Problem::missing(
                    tp.key("hold_when_stale"),
                    "hold_when_stale needs its table: [task.hold_when_stale] with tool = \"…\" (the tracked tool to watch)",
                )),
            },
            "beam_enable" => {
                if k + 1 != stack.safety.len() {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "must be the last safety check: it decides on the beam knowing whether the others hold the device",
                    ));
                    continue;
                }
                let Some(CorrectorKind::MotionCompensation(m)) = correctors
                    .iter()
                    .find(|k| matches!(k, CorrectorKind::MotionCompensation(_)))
                else {
                    if stack.motion_compensation.is_none() {
                        c.problems.push(Problem::at(
                            kp,
                            format!("\"{name}\""),
                            "gates the beam on the tracking of a motion_compensation corrector: add \"motion_compensation\" to correctors",
                        ));
                    }
                    continue;
                };
                let section = stack.beam_enable.clone().unwrap_or_default();
                if let Some(b) = beam_enable(c, &tp.key("beam_enable"), &section, m, task, inputs) {
                    safety.push(SafetyKind::BeamEnable(b));
                }
            }
            _ => c.problems.push(Problem::at(
                kp,
                format!("\"{name}\""),
                format!(
                    "is not a safety check (safety: {})",
                    backticked(&SafetyKind::NAMES)
                ),
            )),
        }
    }
    (correctors, safety)
}

/// The sensor a stack entry reads: the one named, or the scene's only one of the kind.
/// None (with a problem, unless the named one was rejected) when there is no such sensor.
fn sensor_of(
    c: &mut Checker,
    at: KeyPath,
    named: Option<&str>,
    inputs: &StackInputs<'_>,
    is_kind: fn(&SensorKind) -> bool,
    (article, kind): (&str, &str),
) -> Option<SensorId> {
    let of_kind: Vec<usize> = (0..inputs.sensors.len())
        .filter(|&s| is_kind(&inputs.sensors[s].kind))
        .collect();
    let names = || {
        let ids: Vec<&str> = of_kind
            .iter()
            .map(|&s| inputs.sensors[s].id.as_str())
            .collect();
        if ids.is_empty() {
            "none".to_string()
        } else {
            ids.join(", ")
        }
    };
    match named {
        Some(n) => match of_kind.iter().find(|&&s| inputs.sensors[s].id == n) {
            Some(&s) => Some(SensorId::from_index(s)),
            None => {
                if !inputs.rejected.iter().any(|r| r == n) {
                    c.problems.push(Problem::at(
                        at,
                        format!("\"{n}\""),
                        format!(
                            "is not {article} {kind} of this scene ({kind}s: {})",
                            names()
                        ),
                    ));
                }
                None
            }
        },
        None => match of_kind.as_slice() {
            [s] => Some(SensorId::from_index(*s)),
            // A sensor rejected for its own problems is not reported missing again.
            [] if !inputs.rejected.is_empty() => None,
            [] => {
                c.problems.push(Problem::missing(
                    at,
                    format!("the scene has no {kind} to read: add {article} [[{kind}]]"),
                ));
                None
            }
            _ => {
                c.problems.push(Problem::missing(
                    at,
                    format!("the scene has several {kind}s ({}): name one", names()),
                ));
                None
            }
        },
    }
}

fn image_guided(
    c: &mut Checker,
    at: &KeyPath,
    g: &ImageGuidedSection,
    inputs: &StackInputs<'_>,
) -> Option<ImageGuided> {
    let imager = sensor_of(
        c,
        at.key("imager"),
        g.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Xray(_)),
        ("an", "imager"),
    );
    let mut ok = c.positive_max(at.key("threshold_mm"), g.threshold_mm, 1e3, "mm")
        & c.positive_max(at.key("threshold_deg"), g.threshold_deg, 180.0, "deg")
        & c.positive_max(at.key("stop_mm"), g.stop_mm, 1e3, "mm");
    if ok && g.stop_mm < g.threshold_mm {
        c.problems.push(Problem::num(
            at.key("stop_mm"),
            g.stop_mm,
            format!(
                "is below threshold_mm = {}: the plan would halt before it is ever corrected",
                fmt_num(g.threshold_mm)
            ),
        ));
        ok = false;
    }
    let imager = imager?;
    if let SensorKind::Xray(x) = &inputs.sensors[imager.index()].kind
        && x.four_d_ct.is_some()
    {
        c.problems.push(Problem::at(
            at.key("imager"),
            format!("\"{}\"", inputs.sensors[imager.index()].id),
            "is marker-less (four_d_ct): image guidance registers the fiducials, and it locates none",
        ));
        return None;
    }
    Some(ImageGuided {
        imager,
        threshold_m: g.threshold_mm * 1e-3,
        threshold_rad: g.threshold_deg.to_radians(),
        stop_m: g.stop_mm * 1e-3,
        correct_rotation: g.rotation,
    })
    .filter(|_| ok)
}

fn hold_when_stale(
    c: &mut Checker,
    at: &KeyPath,
    h: &HoldWhenStaleSection,
    inputs: &StackInputs<'_>,
) -> Option<HoldWhenStale> {
    let tracker = sensor_of(
        c,
        at.key("tracker"),
        h.tracker.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Optical(_)),
        ("a", "tracker"),
    );
    let age_ok = c.positive_max(
        at.key("max_age_ms"),
        h.max_age_ms,
        bounds::MAX_TIME_S * 1e3,
        "ms",
    );
    let tool = tracked_tool(c, &at.key("tool"), &h.tool, tracker, inputs);
    let (tracker, among) = (tracker?, tool?);
    age_ok.then(|| HoldWhenStale {
        tracker,
        tool: among,
        max_age_ticks: ticks_at(h.max_age_ms * 1e-3, inputs.physics_hz),
        tick_s: 1.0 / inputs.physics_hz,
    })
}

/// The index of tool `id` among the tools tracker `tracker` watches; a problem at `key`
/// when no tool has that id or the tracker does not watch it (the id is checked even
/// without a tracker, so one run reports both mistakes).
fn tracked_tool(
    c: &mut Checker,
    key: &KeyPath,
    id: &str,
    tracker: Option<SensorId>,
    inputs: &StackInputs<'_>,
) -> Option<usize> {
    let tool = match inputs.tools.iter().position(|t| t.id == id) {
        Some(k) => k,
        None => {
            if !inputs.rejected.iter().any(|r| r == id) {
                let known: Vec<&str> = inputs.tools.iter().map(|t| t.id.as_str()).collect();
                c.problems.push(Problem::at(
                    key.clone(),
                    format!("\"{id}\""),
                    format!(
                        "no tool has this id (tools: {})",
                        if known.is_empty() {
                            "none".to_string()
                        } else {
                            known.join(", ")
                        }
                    ),
                ));
            }
            return None;
        }
    };
    let tracker = tracker?;
    let SensorKind::Optical(o) = &inputs.sensors[tracker.index()].kind else {
        return None;
    };
    let among = o.tools.iter().position(|t| t.index() == tool);
    if among.is_none() {
        c.problems.push(Problem::at(
            key.clone(),
            format!("\"{id}\""),
            format!(
                "is not watched by tracker `{}`: add it to that tracker's tools",
                inputs.sensors[tracker.index()].id
            ),
        ));
    }
    among
}

fn motion_compensation(
    c: &mut Checker,
    at: &KeyPath,
    m: &MotionCompensationSection,
    task: &TaskModel,
    inputs: &StackInputs<'_>,
) -> Option<MotionCompensation> {
    let tracker = sensor_of(
        c,
        at.key("tracker"),
        m.tracker.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Optical(_)),
        ("a", "tracker"),
    );
    let imager = sensor_of(
        c,
        at.key("imager"),
        m.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Xray(_)),
        ("an", "imager"),
    );
    let mut ok = c.within(
        at.key("target_xyz_m"),
        &m.target_xyz_m,
        bounds::MAX_LENGTH_M,
        "m",
    );
    let degree_ok = (1..=5).contains(&m.degree);
    if !degree_ok {
        c.problems.push(Problem::num(
            at.key("degree"),
            m.degree as f64,
            "must be from 1 to 5",
        ));
        ok = false;
    }
    let buffer = m.buffer.unwrap_or(if m.model == CorrelationModelSpec::Svr {
        40
    } else {
        15
    });
    if !(2..=500).contains(&buffer) {
        c.problems.push(Problem::num(
            at.key("buffer"),
            buffer as f64,
            "must be from 2 to 500 pairs",
        ));
        ok = false;
    }
    if !(1..=buffer).contains(&m.min_pairs) {
        c.problems.push(Problem::num(
            at.key("min_pairs"),
            m.min_pairs as f64,
            format!("must be from 1 to buffer = {buffer}"),
        ));
        ok = false;
    }
    let model = match m.model {
        CorrelationModelSpec::TwoPoint => ModelKind::TwoPoint,
        CorrelationModelSpec::PiecewiseLinear => ModelKind::PiecewiseLinear,
        CorrelationModelSpec::Poly if m.velocity => ModelKind::PolynomialPlus(m.degree),
        CorrelationModelSpec::Poly => ModelKind::Polynomial(m.degree),
        CorrelationModelSpec::Affine => ModelKind::Affine,
        CorrelationModelSpec::TwoPoly => ModelKind::TwoBranch(m.degree, 0.1),
        CorrelationModelSpec::Svr => ModelKind::Svr {
            gamma: m.svr_gamma,
            c: m.svr_c,
            epsilon: m.svr_epsilon_mm,
        },
        // The targets come from the imager's 4D CT, below.
        CorrelationModelSpec::Double => ModelKind::Affine,
    };
    if m.model == CorrelationModelSpec::TwoPoly && !m.velocity {
        c.problems.push(Problem::at(
            at.key("velocity"),
            "false",
            "two_poly chooses its branch by the breathing direction: it needs velocity = true",
        ));
        ok = false;
    }
    if m.model == CorrelationModelSpec::Svr {
        ok &= c.positive_max(at.key("svr_gamma"), m.svr_gamma, 1e6, "")
            & c.positive_max(at.key("svr_c"), m.svr_c, 1e9, "")
            & c.positive_max(at.key("svr_epsilon_mm"), m.svr_epsilon_mm, 1e3, "mm");
    }
    let mut params = Params::defaults(m.prediction.method);
    for (key, value) in m.prediction.given() {
        if let Some(v) = value
            && let Err(e) = params.set_for(m.prediction.method, key, v)
        {
            c.problems
                .push(Problem::num(at.key("prediction").key(key), v, e));
            ok = false;
        }
    }
    ok &= c.positive_max(at.key("residual_alarm_mm"), m.residual_alarm_mm, 1e3, "mm");
    let period_s = 1.0 / task.rate_hz;
    let robot = &inputs.robots[task.device.index()];
    let device_lag_s = match m.device_latency_ms {
        Some(ms) => {
            ok &= c.non_negative_max(at.key("device_latency_ms"), ms, 1e4, "ms");
            ms * 1e-3
        }
        None => {
            period_s
                + robot.servo.latency_ticks as f64 / inputs.physics_hz
                + 1.0 / robot.servo.omega_rad_s.max(1e-9)
        }
    };
    let calibration_tool = m.latency_calibration.as_ref().and_then(|l| {
        let key = at.key("latency_calibration");
        let window_ok = if (5.0..=600.0).contains(&l.window_s) {
            true
        } else {
            c.problems.push(Problem::num(
                key.key("window_s"),
                l.window_s,
                "must be from 5 to 600 s",
            ));
            false
        };
        let among = tracked_tool(c, &key.key("tool"), &l.tool, tracker, inputs)?;
        let carried = inputs
            .tools
            .iter()
            .find(|t| t.id == l.tool)
            .is_some_and(|t| t.carrier == Carrier::Flange(task.device));
        if !carried {
            c.problems.push(Problem::at(
                key.key("tool"),
                format!("\"{}\"", l.tool),
                format!(
                    "is not carried by the task's robot `{}`: the calibration compares the device's commanded and tracked motion",
                    inputs.robot_ids.get(task.device.index()).copied().unwrap_or("?")
                ),
            ));
        }
        (window_ok && carried).then_some(LatencyCalibration {
            tool: among,
            window_s: l.window_s,
        })
    });
    if m.latency_calibration.is_some() && calibration_tool.is_none() {
        ok = false;
    }
    let (tracker, imager) = (tracker?, imager?);
    let SensorKind::Optical(o) = &inputs.sensors[tracker.index()].kind else {
        return None;
    };
    let structure_id = |i: usize| {
        inputs
            .patient
            .and_then(|p| p.structures.get(i))
            .map_or("?", |s| s.id.as_str())
    };
    let markers: Vec<usize> = match &m.markers {
        None => (0..o.markers.len()).collect(),
        Some(names) => {
            let mut out = Vec::new();
            for (k, name) in names.iter().enumerate() {
                match o.markers.iter().position(|&i| structure_id(i) == name) {
                    Some(j) => out.push(j),
                    None => {
                        let watched: Vec<&str> =
                            o.markers.iter().map(|&i| structure_id(i)).collect();
                        c.problems.push(Problem::at(
                            at.key("markers").index(k),
                            format!("\"{name}\""),
                            format!(
                                "is not a marker tracker `{}` watches (markers: {})",
                                inputs.sensors[tracker.index()].id,
                                if watched.is_empty() {
                                    "none".to_string()
                                } else {
                                    watched.join(", ")
                                }
                            ),
                        ));
                        ok = false;
                    }
                }
            }
            out
        }
    };
    if markers.is_empty() && ok {
        let why = if m.markers.is_some() {
            "is empty: the surrogate needs at least one of the tracker's markers".to_string()
        } else {
            format!(
                "tracker `{}` watches no patient marker: the surrogate needs at least one (a [patient] with skin markers)",
                inputs.sensors[tracker.index()].id
            )
        };
        c.problems.push(Problem::missing(at.key("markers"), why));
        ok = false;
    }
    let tracker_model = &inputs.sensors[tracker.index()];
    // A reading is on average half a tracker period old when a control tick reads it, plus
    // the tracker's latency.
    let nominal_age_s = (tracker_model.latency_ticks as f64
        + 0.5 * tracker_model.schedule.period_ticks())
        / inputs.physics_hz;
    let TaskKind::Cartesian(plan) = &task.kind else {
        return None;
    };
    let target = nalgebra::Point3::from(m.target_xyz_m);
    if ok {
        // Every beam of the plan must pass through the planned target (the tool's z axis).
        // (The first pose is the initial one, where the arm starts, not a beam.)
        for (t_s, pose) in plan.poses.iter().skip(1) {
            let axis = pose.rotation * nalgebra::Vector3::z();
            let d = target - nalgebra::Point3::from(pose.translation.vector);
            let miss = (d - axis * d.dot(&axis)).norm();
            if miss > 1e-3 {
                c.problems.push(Problem::at(
                    at.key("target_xyz_m"),
                    format!("{:?}", m.target_xyz_m),
                    format!(
                        "is {:.2} mm off the beam axis (the tool's z axis) of the waypoint at t = {} s: every planned beam must pass through the target",
                        miss * 1e3,
                        fmt_num(*t_s)
                    ),
                ));
                ok = false;
                break;
            }
        }
    }
    let imager_model = &inputs.sensors[imager.index()];
    let xray = match &imager_model.kind {
        SensorKind::Xray(x) => Some(x.as_ref()),
        _ => None,
    };
    let four_d_ct = xray.and_then(|x| x.four_d_ct.as_ref());
    let mut target_from_fiducials = nalgebra::Vector3::zeros();
    let correlation = match (m.model, four_d_ct) {
        (CorrelationModelSpec::Double, Some(ct)) => {
            let marked = ct
                .marked_targets(target)
                .into_iter()
                .map(|p| p * 1e3)
                .collect();
            match PhaseTargets::new(marked) {
                Ok(t) => Some(Correlation::Double(t)),
                Err(e) => {
                    c.problems.push(Problem::missing(
                        at.key("model"),
                        format!("the 4D CT's marked targets cannot be interpolated: {e}"),
                    ));
                    None
                }
            }
        }
        (CorrelationModelSpec::Double, None) => {
            c.problems.push(Problem::at(
                at.key("model"),
                "\"double\"",
                format!(
                    "needs a marker-less imager: imager `{}` has no four_d_ct to match its images with",
                    imager_model.id
                ),
            ));
            None
        }
        (_, Some(_)) => {
            c.problems.push(Problem::at(
                at.key("model"),
                serde_json::to_string(&m.model).unwrap_or_default(),
                format!(
                    "needs the target from fiducials, but imager `{}` is marker-less (four_d_ct): use model = \"double\"",
                    imager_model.id
                ),
            ));
            None
        }
        (_, None) => {
            // The fiducials where the plan (the anatomy at rest) has them.
            let fiducials: Vec<nalgebra::Vector3<f64>> = match (xray, inputs.patient) {
                (Some(x), Some(p)) => x
                    .fiducials
                    .iter()
                    .map(|&i| {
                        (p.world_from_patient * p.structures[i].patient_from_rest)
                            .translation
                            .vector
                    })
                    .collect(),
                _ => Vec::new(),
            };
            if fiducials.is_empty() {
                c.problems.push(Problem::missing(
                    at.key("imager"),
                    format!(
                        "imager `{}` locates no fiducial: the correlation model needs the target from x-ray images (a [patient] whose anatomy has fiducials)",
                        imager_model.id
                    ),
                ));
                None
            } else {
                let centroid =
                    fiducials.iter().sum::<nalgebra::Vector3<f64>>() / fiducials.len() as f64;
                target_from_fiducials = target.coords - centroid;
                Some(Correlation::Direct(model))
            }
        }
    };
    let correlation = correlation?;
    ok.then(|| MotionCompensation {
        tracker,
        markers,
        imager,
        plan_target: target,
        target_from_fiducials,
        model: correlation,
        velocity: m.velocity,
        buffer,
        min_pairs: m.min_pairs,
        update: m.update,
        alarm_mm: m.residual_alarm_mm,
        method: m.prediction.method,
        params,
        period_s,
        device_lag_s,
        nominal_age_s,
        tick_s: 1.0 / inputs.physics_hz,
        calibration: calibration_tool,
    })
}

fn beam_enable(
    c: &mut Checker,
    at: &KeyPath,
    b: &BeamEnableSection,
    m: &MotionCompensation,
    task: &TaskModel,
    inputs: &StackInputs<'_>,
) -> Option<BeamEnable> {
    let ok = c.positive_max(
        at.key("max_age_ms"),
        b.max_age_ms,
        bounds::MAX_TIME_S * 1e3,
        "ms",
    ) & c.positive_max(at.key("residual_mm"), b.residual_mm, 1e3, "mm")
        & c.positive_max(
            at.key("model_max_age_s"),
            b.model_max_age_s,
            bounds::MAX_TIME_S,
            "s",
        )
        & c.positive_max(at.key("max_pose_error_mm"), b.max_pose_error_mm, 1e4, "mm")
        & c.positive_max(
            at.key("max_pose_error_deg"),
            b.max_pose_error_deg,
            180.0,
            "deg",
        );
    let hz = inputs.physics_hz;
    let period_ticks = ticks_at(1.0 / task.rate_hz, hz);
    let max_age_ticks = ticks_at(b.max_age_ms * 1e-3, hz);
    if ok && period_ticks >= max_age_ticks {
        c.problems.push(Problem::num(
            at.key("max_age_ms"),
            b.max_age_ms,
            format!(
                "is not longer than the task's control period ({} ms): the beam could never be on",
                fmt_num(1e3 / task.rate_hz)
            ),
        ));
        return None;
    }
    ok.then(|| BeamEnable {
        tracker: m.tracker,
        markers: m.markers.clone(),
        max_age_ticks,
        period_ticks,
        residual_max_m: b.residual_mm * 1e-3,
        model_max_age_ticks: ticks_at(b.model_max_age_s, hz),
        max_pose_error_m: b.max_pose_error_mm * 1e-3,
        max_pose_error_rad: b.max_pose_error_deg.to_radians(),
        tick_s: 1.0 / hz,
    })
}
