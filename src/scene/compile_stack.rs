//! The stack keys of `[[task]]` entries (style.md §6): `correctors`, `safety` and their
//! parameter tables, checked against the executor they feed and the sensors and tools they
//! read. Runs after the sensors are built, since correctors and safety checks name them.

use crate::bounds::{self, fmt_num};
use crate::clock::ticks_at;
use crate::control::hold_when_stale::HoldWhenStale;
use crate::control::image_guided::ImageGuided;
use crate::control::stack::{CorrectorKind, SafetyKind};
use crate::ids::SensorId;
use crate::model::{TaskKind, TaskModel, ToolModel};
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{HoldWhenStaleSection, ImageGuidedSection, StackSection};
use crate::sensors::{SensorKind, SensorModel};

use super::compile::Checker;

/// The corrector and safety kinds a scene may list.
const CORRECTORS: &str = "`image_guided`";
const SAFETY: &str = "`hold_when_stale`";

/// What the stacks read: the built sensors and tools, the scene's clock, and what was
/// rejected already.
pub(super) struct StackInputs<'a> {
    pub sensors: &'a [SensorModel],
    pub tools: &'a [ToolModel],
    pub robot_ids: &'a [&'a str],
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
        let (correctors, safety) = stack_of(c, &tp, stack, &task.kind, inputs);
        task.correctors = correctors;
        task.safety = safety;
        if c.problems.len() > before {
            rejected.push(task.id.clone());
        }
    }
    rejected
}

fn stack_of(
    c: &mut Checker,
    tp: &KeyPath,
    stack: &StackSection,
    executor: &TaskKind,
    inputs: &StackInputs<'_>,
) -> (Vec<CorrectorKind>, Vec<SafetyKind>) {
    let mut correctors = Vec::new();
    let mut safety = Vec::new();
    // A parameter table without its kind in the list would be silently ignored.
    for (key, list_key, given, listed) in [
        (
            "image_guided",
            "correctors",
            stack.image_guided.is_some(),
            &stack.correctors,
        ),
        (
            "hold_when_stale",
            "safety",
            stack.hold_when_stale.is_some(),
            &stack.safety,
        ),
    ] {
        if given && !listed.iter().any(|k| k == key) {
            c.problems.push(Problem::missing(
                tp.key(key),
                format!(
                    "is given but `{key}` is not in {list_key}; add it there, or remove the table"
                ),
            ));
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
            _ => c.problems.push(Problem::at(
                kp,
                format!("\"{name}\""),
                format!("is not a corrector (correctors: {CORRECTORS})"),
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
            _ => c.problems.push(Problem::at(
                kp,
                format!("\"{name}\""),
                format!("is not a safety check (safety: {SAFETY})"),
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
    Some(ImageGuided {
        imager: imager?,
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
    let tool = match inputs.tools.iter().position(|t| t.id == h.tool) {
        Some(k) => Some(k),
        None => {
            if !inputs.rejected.iter().any(|r| r == &h.tool) {
                let known: Vec<&str> = inputs.tools.iter().map(|t| t.id.as_str()).collect();
                c.problems.push(Problem::at(
                    at.key("tool"),
                    format!("\"{}\"", h.tool),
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
            None
        }
    };
    let (tracker, tool) = (tracker?, tool?);
    let SensorKind::Optical(o) = &inputs.sensors[tracker.index()].kind else {
        return None;
    };
    let Some(among) = o.tools.iter().position(|t| t.index() == tool) else {
        c.problems.push(Problem::at(
            at.key("tool"),
            format!("\"{}\"", h.tool),
            format!(
                "is not watched by tracker `{}`: add it to that tracker's tools",
                inputs.sensors[tracker.index()].id
            ),
        ));
        return None;
    };
    age_ok.then(|| HoldWhenStale {
        tracker,
        tool: among,
        max_age_ticks: ticks_at(h.max_age_ms * 1e-3, inputs.physics_hz),
        tick_s: 1.0 / inputs.physics_hz,
    })
}
