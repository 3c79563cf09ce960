//! `[task.hold_when_stale]` → the staleness hold ([`crate::control::hold_when_stale`]): the
//! tracked tool it watches and the oldest measurement the device may act on.

use crate::bounds;
use crate::clock::ticks_at;
use crate::control::hold_when_stale::HoldWhenStale;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::HoldWhenStaleSection;

use super::{StackInputs, sensor_of, tracked_tool};

/// The staleness hold of a task's `[task.hold_when_stale]` table at `at`; None, with the
/// problems, when it cannot run.
pub(super) fn hold_when_stale(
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
        |k| k.capabilities().tracks,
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
