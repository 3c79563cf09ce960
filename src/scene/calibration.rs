//! `[[calibration]]` entries → the navigation stages ([`crate::navigation`]): the tracker
//! and tools each reads, and its window of readings.

use crate::bounds;
use crate::clock::ticks_at;
use crate::navigation::pivot::PivotStage;
use crate::navigation::{StageKind, StageModel};
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::CalibrationKindSpec;

use super::check::Checker;
use super::stack::{StackInputs, sensor_of, tracked_tool};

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
    let tracker = sensor_of(
        c,
        at.key("tracker"),
        Some(&s.tracker),
        inputs,
        |k| k.capabilities().tracks,
        ("a", "tracker"),
    );
    let tool = tracked_tool(c, &at.key("tool"), &s.tool, tracker, inputs);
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
    let from_ok = c.time(at.key("from_s"), s.from_s);
    let mut to_ok = c.time(at.key("to_s"), s.to_s);
    if from_ok && to_ok && !(s.to_s > s.from_s) {
        c.problems.push(Problem::num(
            at.key("to_s"),
            s.to_s,
            format!("must be after from_s = {}", bounds::fmt_num(s.from_s)),
        ));
        to_ok = false;
    }
    let rate_ok = c.positive_max(at.key("rate_hz"), s.rate_hz, inputs.physics_hz, "Hz");
    if !(from_ok && to_ok && rate_ok) {
        return None;
    }
    let hz = inputs.physics_hz;
    let to_tick = ticks_at(s.to_s, hz);
    Some(PivotStage {
        tracker: tracker?,
        tool: tool?,
        reference,
        from_tick: ticks_at(s.from_s, hz),
        to_tick,
        every_ticks: ticks_at(1.0 / s.rate_hz, hz).max(1),
        solve_by_tick: to_tick + ticks_at(GRACE_S, hz),
    })
}
