//! `[[calibration]]` entries → the navigation stages ([`crate::navigation`]): the tracker
//! and tools each reads, and its window of readings.

use crate::bounds;
use crate::clock::ticks_at;
use crate::navigation::handeye::HandEyeStage;
use crate::navigation::pivot::PivotStage;
use crate::navigation::{StageKind, StageModel};
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::CalibrationKindSpec;

use super::check::Checker;
use super::stack::{StackInputs, tracked_tool, tracker_and_tool};

/// How long after its window a stage waits for the window's last reading (s): longer than
/// any tracker latency a scene may set, shorter than a run would notice.
const GRACE_S: f64 = 1.0;

/// Compiles every `[[calibration]]`.
pub(super) fn compile_calibrations(
    c: &mut Checker,
    file: &Parsed,
    inputs: &StackInputs<'_>,
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<StageModel> {
    let mut out = Vec::new();
    for (i, s) in &file.calibration {
        let at = KeyPath::root().key("calibration").index(*i);
        c.id(at.key("id"), &s.id, ids);
        let kind = match s.kind {
            CalibrationKindSpec::Pivot => pivot(c, &at, s, inputs).map(StageKind::Pivot),
            CalibrationKindSpec::Handeye => handeye(c, &at, s, inputs).map(StageKind::HandEye),
        };
        match kind {
            Some(kind) => out.push(StageModel {
                id: s.id.clone(),
                kind,
            }),
            None => rejected.push(s.id.clone()),
        }
    }
    out
}

fn pivot(
    c: &mut Checker,
    at: &KeyPath,
    s: &crate::scene::schema::CalibrationSection,
    inputs: &StackInputs<'_>,
) -> Option<PivotStage> {
    let (tracker, tool) = tracker_and_tool(c, at, &s.tracker, &s.tool, inputs);
    let reference = match &s.reference {
        Some(r) => {
            let among = tracked_tool(c, &at.key("reference"), r, tracker, inputs);
            if among.is_some() && r == &s.tool {
                c.problems.push(Problem::at(
                    at.key("reference"),
                    format!("\"{r}\""),
                    "is the pointer itself: the reference is the base the divot is on",
                ));
                return None;
            }
            Some(among?)
        }
        None => None,
    };
    let mut required = |key: &str, v: Option<f64>| match v {
        Some(v) => c.time(at.key(key), v).then_some(v),
        None => {
            c.problems.push(Problem::missing(
                at.key(key),
                format!("a pivot calibration needs {key}, the window of readings it uses (s)"),
            ));
            None
        }
    };
    let (from_s, to_s) = (required("from_s", s.from_s), required("to_s", s.to_s));
    let from_ok = from_s.is_some();
    let mut to_ok = to_s.is_some();
    let (from_s, to_s) = (from_s.unwrap_or(0.0), to_s.unwrap_or(0.0));
    if from_ok && to_ok && !(to_s > from_s) {
        c.problems.push(Problem::num(
            at.key("to_s"),
            to_s,
            format!("must be after from_s = {}", bounds::fmt_num(from_s)),
        ));
        to_ok = false;
    }
    for key in ["robot", "at_s"] {
        let given = match key {
            "robot" => s.robot.is_some(),
            _ => !s.at_s.is_empty(),
        };
        if given {
            c.problems.push(Problem::missing(
                at.key(key),
                "is not used by a pivot calibration (it is a handeye key)",
            ));
        }
    }
    let rate_ok = c.positive_max(at.key("rate_hz"), s.rate_hz, inputs.physics_hz, "Hz");
    if !(from_ok && to_ok && rate_ok) {
        return None;
    }
    let hz = inputs.physics_hz;
    let to_tick = ticks_at(to_s, hz);
    Some(PivotStage {
        tracker: tracker?,
        tool: tool?,
        reference,
        from_tick: ticks_at(from_s, hz),
        to_tick,
        every_ticks: ticks_at(1.0 / s.rate_hz, hz).max(1),
        solve_by_tick: to_tick + ticks_at(GRACE_S, hz),
    })
}

/// The most rest poses of a hand-eye calibration.
const MAX_HANDEYE_POSES: usize = 1000;

fn handeye(
    c: &mut Checker,
    at: &KeyPath,
    s: &crate::scene::schema::CalibrationSection,
    inputs: &StackInputs<'_>,
) -> Option<HandEyeStage> {
    let (tracker, plate) = tracker_and_tool(c, at, &s.tracker, &s.tool, inputs);
    let before = c.problems.len();
    let robot = match &s.robot {
        Some(r) => match inputs.robot_ids.iter().position(|id| id == r) {
            Some(k) => Some(k),
            None => {
                if !inputs.rejected.iter().any(|x| x == r) {
                    c.problems.push(Problem::at(
                        at.key("robot"),
                        format!("\"{r}\""),
                        format!(
                            "is not a robot of the scene (robots: {})",
                            crate::text::backticked(inputs.robot_ids)
                        ),
                    ));
                }
                None
            }
        },
        None => {
            c.problems.push(Problem::missing(
                at.key("robot"),
                "a handeye calibration needs robot = \"…\", the arm whose flange carries the plate",
            ));
            None
        }
    };
    if let (Some(r), Some(tool)) = (robot, inputs.tools.iter().find(|t| t.id == s.tool))
        && tool.carrier != crate::room::tool::Carrier::Flange(crate::ids::RobotId::from_index(r))
    {
        c.problems.push(Problem::at(
            at.key("tool"),
            format!("\"{}\"", s.tool),
            "must be carried by the robot's flange (the plate the arm moves)",
        ));
    }
    c.count_within(
        at.key("at_s"),
        s.at_s.len(),
        3..=MAX_HANDEYE_POSES,
        format!("needs 3 to {MAX_HANDEYE_POSES} rest poses"),
    );
    let mut last = f64::NEG_INFINITY;
    for (k, t) in s.at_s.iter().enumerate() {
        if c.time(at.key("at_s").index(k), *t) && !(*t > last) {
            c.problems.push(Problem::num(
                at.key("at_s").index(k),
                *t,
                "must be after the previous time",
            ));
        }
        last = *t;
    }
    for key in ["from_s", "to_s", "reference"] {
        let given = match key {
            "from_s" => s.from_s.is_some(),
            "to_s" => s.to_s.is_some(),
            _ => s.reference.is_some(),
        };
        if given {
            c.problems.push(Problem::missing(
                at.key(key),
                "is not used by a handeye calibration (it is a pivot key)",
            ));
        }
    }
    if c.problems.len() != before {
        return None;
    }
    let hz = inputs.physics_hz;
    let at_ticks: Vec<_> = s.at_s.iter().map(|t| ticks_at(*t, hz)).collect();
    let solve_by_tick = at_ticks.last().copied().unwrap_or(0) + ticks_at(GRACE_S, hz);
    Some(HandEyeStage {
        tracker: tracker?,
        plate: plate?,
        robot: crate::ids::RobotId::from_index(robot?),
        at_ticks,
        solve_by_tick,
    })
}
