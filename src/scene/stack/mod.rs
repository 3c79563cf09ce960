//! The stack keys of `[[task]]` entries (style.md §6): `correctors`, `safety` and their
//! parameter tables, checked against the executor they feed and the sensors and tools they
//! read; and the one executor key that names a sensor, a `carm_aim` task's `imager`. Runs
//! after the sensors are built, since these keys name them. The lists and the dispatch
//! on a kind's name are here; each kind's table is compiled in its own file.

mod beam_enable;
mod drr_registration;
mod hold_when_stale;
mod image_guided;
mod motion_compensation;
mod point_registration;
mod stereotaxy;

use beam_enable::beam_enable;
use hold_when_stale::hold_when_stale;
use image_guided::image_guided;
use motion_compensation::motion_compensation;

use crate::control::stack::{CorrectorKind, SafetyKind};
use crate::ids::SensorId;
use crate::model::{RobotModel, TaskKind, TaskModel, ToolModel};
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{ImageGuidedSection, StackSection};
use crate::sensors::{SensorKind, SensorModel};
use crate::sources::patient::PatientModel;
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

/// What a compiled digitiser leaves for the registering correctors: its landmarks in the
/// CT (m), as projected onto the body's surface, and the body it registers.
#[derive(Clone, Debug, PartialEq)]
pub(in crate::scene) struct DigitiserInfo {
    pub id: String,
    pub stage: usize,
    pub on: usize,
    pub landmarks_m: Vec<nalgebra::Point3<f64>>,
    /// Whether it swipes a surface.
    pub swipes: bool,
}

/// What the navigation of the scene offers a registering corrector: the digitisers (with
/// the landmarks they project onto the CT), the bodies with their CTs, the stages.
pub(super) struct Navigation<'a> {
    pub digitisers: &'a [DigitiserInfo],
    pub bodies: &'a [crate::room::body::BodyModel],
    pub stages: &'a [crate::navigation::StageModel],
    pub rejected: &'a [String],
}

/// Fills each task's correctors and safety checks from its `[[task]]` entry. Returns the
/// ids of the tasks whose stack had a problem (their metrics are not reported as unknown).
pub(super) fn compile_stacks(
    c: &mut Checker,
    file: &Parsed,
    tasks: &mut [TaskModel],
    inputs: &StackInputs<'_>,
    nav: &Navigation<'_>,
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
        let (correctors, safety) = stack_of(c, &tp, stack, task, inputs, nav);
        if let crate::scene::schema::TaskSection::Path(p) = entry {
            slices_need_frame_registration(c, &tp, p, stack, &file.scanners());
        }
        let lost = correctors.len() < stack.correctors.len() || safety.len() < stack.safety.len();
        // A registered plan is on the anatomy; the robot starts where it stands.
        if correctors.iter().any(|k| {
            matches!(
                k,
                CorrectorKind::PointRegistration(_) | CorrectorKind::FrameRegistration(_)
            )
        }) && let TaskKind::Cartesian(plan) = &mut task.kind
        {
            plan.start_fixed = true;
        }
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

/// Why a registering corrector needs a tool path.
const REGISTERS_A_PATH: &str = "registers the poses of a plan: use executor = \"cartesian_path\"";

/// Whether corrector `name` listed at `kp` has the tool path it moves; a problem saying
/// `why` if not.
fn on_a_path(c: &mut Checker, kp: KeyPath, name: &str, executor: &TaskKind, why: &str) -> bool {
    let ok = matches!(executor, TaskKind::Cartesian(_));
    if !ok {
        c.problems.push(Problem::at(kp, format!("\"{name}\""), why));
    }
    ok
}

/// A kind's parameter table that has required keys, or the problem `needs` at `at`.
fn table_of<'a, T>(
    c: &mut Checker,
    at: &KeyPath,
    table: &'a Option<T>,
    needs: &str,
) -> Option<&'a T> {
    if table.is_none() {
        c.problems.push(Problem::missing(at.clone(), needs));
    }
    table.as_ref()
}

/// A plan on a CT scanner's slices (in its image coordinates) is placed in the room only by
/// a `frame_registration`, and such a registration places nothing else: every waypoint of
/// the plan must be on the slices.
fn slices_need_frame_registration(
    c: &mut Checker,
    tp: &KeyPath,
    p: &crate::scene::schema::PathTaskSection,
    stack: &StackSection,
    scanners: &[&str],
) {
    let registers = stack.correctors.iter().any(|n| n == "frame_registration");
    for (k, w) in p.waypoints.iter().enumerate() {
        let on_slices = w.frame.as_deref().is_some_and(|f| scanners.contains(&f));
        let at = tp.key("waypoints").index(k).key("frame");
        if on_slices && !registers {
            c.problems.push(Problem::at(
                at,
                format!("\"{}\"", w.frame.as_deref().unwrap_or_default()),
                "is a CT scanner's image frame, which only a registration places in the room: add \"frame_registration\" to correctors",
            ));
        } else if registers && !on_slices {
            c.problems.push(Problem::missing(
                at,
                format!(
                    "a plan registered by frame_registration is on the CT's slices: give frame = \"{}\" (its image coordinates)",
                    scanners.first().copied().unwrap_or("<ct_slice imager>")
                ),
            ));
        }
    }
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
    nav: &Navigation<'_>,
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
                if !matches!(executor, TaskKind::Cartesian(_) | TaskKind::Replication(_)) {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "moves the beam poses of a plan or a replicator's tool with the target: use executor = \"cartesian_path\" (the beam nodes as tool poses) or \"replication\"",
                    ));
                    continue;
                }
                let at = tp.key("motion_compensation");
                if let Some(m) = table_of(
                    c,
                    &at,
                    &stack.motion_compensation,
                    "motion_compensation needs its table: [task.motion_compensation] with target_xyz_m = [x, y, z] (the planned target)",
                ) && let Some(m) = motion_compensation(c, &at, m, task, inputs)
                {
                    correctors.push(CorrectorKind::MotionCompensation(Box::new(m)));
                }
            }
            "point_registration" => {
                if !on_a_path(c, kp, name, executor, REGISTERS_A_PATH) {
                    continue;
                }
                let at = tp.key("point_registration");
                if let Some(s) = table_of(
                    c,
                    &at,
                    &stack.point_registration,
                    "point_registration needs its table: [task.point_registration] with digitiser = \"…\" (a [[digitise]] id)",
                ) && let Some(p) = point_registration::point_registration(c, &at, s, inputs, nav)
                {
                    correctors.push(CorrectorKind::PointRegistration(Box::new(p)));
                }
            }
            "drr_registration" => {
                if !on_a_path(c, kp, name, executor, REGISTERS_A_PATH) {
                    continue;
                }
                let at = tp.key("drr_registration");
                if let Some(s) = table_of(
                    c,
                    &at,
                    &stack.drr_registration,
                    "drr_registration needs its table: [task.drr_registration] with on = \"…\" (the [[body]] whose CT the plan was made on)",
                ) && let Some(d) = drr_registration::drr_registration(c, &at, s, inputs, nav)
                {
                    correctors.push(CorrectorKind::DrrRegistration(Box::new(d)));
                }
            }
            "frame_registration" => {
                if !on_a_path(c, kp.clone(), name, executor, REGISTERS_A_PATH) {
                    continue;
                }
                // Mode 1 never re-plans from the sensed anatomy (control spec §4.3).
                if let Some(other) = stack
                    .correctors
                    .iter()
                    .find(|n| n.as_str() != "frame_registration")
                {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        format!("is stereotaxy (mode 1), which never corrects the plan from the anatomy: it does not combine with \"{other}\""),
                    ));
                    continue;
                }
                let section = stack.frame_registration.clone().unwrap_or_default();
                let at = tp.key("frame_registration");
                if let Some(f) = stereotaxy::frame_registration(c, &at, &section, inputs, nav) {
                    correctors.push(CorrectorKind::FrameRegistration(Box::new(f)));
                }
            }
            "follow_reference" => {
                let before_it = stack.correctors[..k]
                    .iter()
                    .any(|n| n == "point_registration" || n == "drr_registration");
                if !before_it {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "carries a registered plan with its reference base: list \"point_registration\" or \"drr_registration\" before it",
                    ));
                    continue;
                }
                if !correctors.iter().any(|k| {
                    matches!(
                        k,
                        CorrectorKind::PointRegistration(_) | CorrectorKind::DrrRegistration(_)
                    )
                }) {
                    // The registration had its own problem, reported there.
                    continue;
                }
                let anchors = correctors.iter().any(|k| match k {
                    CorrectorKind::PointRegistration(p) => p.reference.is_some(),
                    CorrectorKind::DrrRegistration(d) => d.anchor.is_some(),
                    _ => false,
                });
                if !anchors {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "has no reference base to carry the plan with: the registration before it is made in the room (a stereo imager's, or a digitiser's without a reference); register on a base (a c_arm imager with tracker and reference, or a [[digitise]] with reference)",
                    ));
                    continue;
                }
                let section = stack
                    .follow_reference
                    .clone()
                    .unwrap_or(crate::scene::schema::FollowReferenceSection { stop_mm: 50.0 });
                if let Some(f) =
                    point_registration::follow_reference(c, &tp.key("follow_reference"), &section)
                {
                    correctors.push(CorrectorKind::FollowReference(f));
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
            "fixation_watchdog" => {
                let section = stack.fixation_watchdog.clone().unwrap_or_default();
                if let Some(w) = stereotaxy::fixation_watchdog(
                    c,
                    &tp.key("fixation_watchdog"),
                    &section,
                    inputs,
                    nav,
                ) {
                    safety.push(SafetyKind::FixationWatchdog(w));
                }
            }
            "beam_enable" => {
                if k + 1 != stack.safety.len() {
                    c.problems.push(Problem::at(
                        kp,
                        format!("\"{name}\""),
                        "must be the last safety check: it decides on the beam knowing whether the others hold the device",
                    ));
                    continue;
                }
                let tracking = correctors.iter().find_map(|k| match k {
                    CorrectorKind::MotionCompensation(m) => Some(&**m),
                    _ => None,
                });
                let registers = correctors.iter().any(|k| {
                    matches!(
                        k,
                        CorrectorKind::ImageGuided(_)
                            | CorrectorKind::DrrRegistration(_)
                            | CorrectorKind::FrameRegistration(_)
                    )
                });
                if tracking.is_none() && !registers {
                    let listed = |n: &str| stack.correctors.iter().any(|k| k == n);
                    // A listed corrector that was rejected had its own problem reported.
                    if !(listed("motion_compensation")
                        || listed("image_guided")
                        || listed("drr_registration")
                        || listed("frame_registration"))
                    {
                        c.problems.push(Problem::at(
                            kp,
                            format!("\"{name}\""),
                            "gates the beam on a corrector that places it: add \"motion_compensation\" (mode 3), \"image_guided\" / \"drr_registration\" (mode 2) or \"frame_registration\" (mode 1) to correctors",
                        ));
                    }
                    continue;
                }
                let section = stack.beam_enable.clone().unwrap_or_default();
                if let Some(b) =
                    beam_enable(c, &tp.key("beam_enable"), &section, tracking, task, inputs)
                {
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

/// The tracker named at `at.tracker` and the tool named at `at.tool` among its tools (each
/// None, with a problem, when it cannot be found): what every navigation entry reads.
pub(in crate::scene) fn tracker_and_tool(
    c: &mut Checker,
    at: &KeyPath,
    tracker: &str,
    tool: &str,
    inputs: &StackInputs<'_>,
) -> (Option<SensorId>, Option<usize>) {
    let sensor = sensor_of(
        c,
        at.key("tracker"),
        Some(tracker),
        inputs,
        |k| k.capabilities().tracks,
        ("a", "tracker"),
    );
    let tool = tracked_tool(c, &at.key("tool"), tool, sensor, inputs);
    (sensor, tool)
}

/// The sensor a stack entry reads: the one named, or the scene's only one of the kind.
/// None (with a problem, unless the named one was rejected) when there is no such sensor.
pub(super) fn sensor_of(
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

/// The index of tool `id` among the tools tracker `tracker` watches; a problem at `key`
/// when no tool has that id or the tracker does not watch it (the id is checked even
/// without a tracker, so one run reports both mistakes).
pub(super) fn tracked_tool(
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
    let among = inputs.sensors[tracker.index()]
        .kind
        .watched_tools()
        .iter()
        .position(|t| t.index() == tool);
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
