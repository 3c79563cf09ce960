//! `[[calibration]]` entries → the navigation stages ([`crate::navigation`]): the tracker
//! and tools each reads, and its window of readings.

use crate::bounds;
use crate::clock::ticks_at;
use crate::navigation::carm_focal::CarmFocalStage;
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
            CalibrationKindSpec::CarmFocal => {
                carm_focal(c, &at, s, inputs).map(StageKind::CarmFocal)
            }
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
    foreign_keys(c, at, s, CalibrationKindSpec::Pivot);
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
    foreign_keys(c, at, s, CalibrationKindSpec::Handeye);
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

/// A problem for each key given that `kind` does not use, naming the kind it is for.
fn foreign_keys(
    c: &mut Checker,
    at: &KeyPath,
    s: &crate::scene::schema::CalibrationSection,
    kind: CalibrationKindSpec,
) {
    use CalibrationKindSpec::{CarmFocal, Handeye, Pivot};
    let name = |k: CalibrationKindSpec| match k {
        Pivot => "pivot",
        Handeye => "handeye",
        CarmFocal => "carm_focal",
    };
    let keys: [(&str, bool, &[CalibrationKindSpec]); 8] = [
        ("from_s", s.from_s.is_some(), &[Pivot, CarmFocal]),
        ("to_s", s.to_s.is_some(), &[Pivot, CarmFocal]),
        ("reference", s.reference.is_some(), &[Pivot]),
        ("robot", s.robot.is_some(), &[Handeye]),
        ("at_s", !s.at_s.is_empty(), &[Handeye]),
        ("imager", s.imager.is_some(), &[CarmFocal]),
        ("carm_marker", s.carm_marker.is_some(), &[CarmFocal]),
        ("spheres_mm", !s.spheres_mm.is_empty(), &[CarmFocal]),
    ];
    for (key, given, used_by) in keys {
        if given && !used_by.contains(&kind) {
            c.problems.push(Problem::missing(
                at.key(key),
                format!(
                    "is not used by a {} calibration (it is a {} key)",
                    name(kind),
                    name(used_by[0])
                ),
            ));
        }
    }
}

/// The spec's phantom (§2.6): spheres at the origin and the tips of the x, y, z axes (mm).
const SPEC_PHANTOM_L_MM: f64 = 50.0;

fn carm_focal(
    c: &mut Checker,
    at: &KeyPath,
    s: &crate::scene::schema::CalibrationSection,
    inputs: &StackInputs<'_>,
) -> Option<CarmFocalStage> {
    use crate::sensors::SensorKind;
    let before = c.problems.len();
    let (tracker, phantom) = tracker_and_tool(c, at, &s.tracker, &s.tool, inputs);
    let imager = super::stack::sensor_of(
        c,
        at.key("imager"),
        s.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::CArm(_)),
        ("a", "C-arm imager"),
    );
    let marker_id = match &s.carm_marker {
        Some(m) => Some(m.as_str()),
        None => {
            c.problems.push(Problem::missing(
                at.key("carm_marker"),
                "a carm_focal calibration needs carm_marker = \"…\", the tracked marker on the C-arm",
            ));
            None
        }
    };
    let marker =
        marker_id.and_then(|m| tracked_tool(c, &at.key("carm_marker"), m, tracker, inputs));
    foreign_keys(c, at, s, CalibrationKindSpec::CarmFocal);
    let spheres: Vec<nalgebra::Point3<f64>> = if s.spheres_mm.is_empty() {
        let l = SPEC_PHANTOM_L_MM;
        vec![
            nalgebra::Point3::origin(),
            nalgebra::Point3::new(l, 0.0, 0.0),
            nalgebra::Point3::new(0.0, l, 0.0),
            nalgebra::Point3::new(0.0, 0.0, l),
        ]
    } else {
        c.count_within(
            at.key("spheres_mm"),
            s.spheres_mm.len(),
            2..=64,
            "places 2 to 64 spheres",
        );
        for (k, p) in s.spheres_mm.iter().enumerate() {
            c.within(at.key("spheres_mm").index(k), &p.0, 1e3, "mm");
        }
        s.spheres_mm
            .iter()
            .map(|p| nalgebra::Point3::from(p.0))
            .collect()
    };
    if s.to_s.is_none() {
        c.problems.push(Problem::missing(
            at.key("to_s"),
            "a carm_focal calibration needs to_s, the end of its window of shots (s): later shots are the registration's",
        ));
    }
    let from_s = s.from_s.unwrap_or(0.0);
    let to_s = s.to_s.unwrap_or(0.0);
    if let Some(v) = s.from_s {
        c.time(at.key("from_s"), v);
    }
    if let Some(v) = s.to_s
        && c.time(at.key("to_s"), v)
        && !(v > from_s)
    {
        c.problems.push(Problem::num(
            at.key("to_s"),
            v,
            format!("must be after from_s = {}", bounds::fmt_num(from_s)),
        ));
    }
    let imager = imager?;
    let SensorKind::CArm(carm) = &inputs.sensors[imager.index()].kind else {
        return None;
    };
    let marker_tool = marker_id.and_then(|m| inputs.tools.iter().find(|t| t.id == m));
    if let Some(t) = marker_tool
        && t.carrier != crate::room::tool::Carrier::Flange(carm.robot)
    {
        c.problems.push(Problem::at(
            at.key("carm_marker"),
            format!("\"{}\"", t.id),
            format!(
                "is not on the C-arm `{}`: give the tool robot = \"{}\"",
                inputs.robot_ids[carm.robot.index()],
                inputs.robot_ids[carm.robot.index()]
            ),
        ));
    }
    if c.problems.len() != before {
        return None;
    }
    let hz = inputs.physics_hz;
    let to_tick = ticks_at(to_s, hz);
    Some(CarmFocalStage {
        imager,
        tracker: tracker?,
        phantom: phantom?,
        carm_marker: marker?,
        spheres_mm: spheres,
        detector: carm.detector(&marker_tool?.carrier_from_tool),
        from_tick: ticks_at(from_s, hz),
        to_tick,
        solve_by_tick: to_tick.saturating_add(ticks_at(GRACE_S, hz)),
        max_skew_ticks: ticks_at(crate::control::drr_registration::MAX_REFERENCE_SKEW_S, hz),
    })
}
