//! `[task.beam_enable]` → the LINAC beam gate ([`crate::control::beam_enable`]): on the
//! tracking of the task's motion_compensation corrector (mode 3), or on the registration and
//! the arm alone (mode 2).

use crate::bounds::{self, fmt_num};
use crate::clock::ticks_at;
use crate::control::beam_enable::{BeamEnable, TrackingGate};
use crate::control::motion_compensation::MotionCompensation;
use crate::model::TaskModel;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::BeamEnableSection;

use super::StackInputs;

/// The beam gate of a task's `[task.beam_enable]` table at `at`, on the tracking of its
/// motion-compensation corrector `m` if it has one; None, with the problems, when it
/// cannot run.
pub(super) fn beam_enable(
    c: &mut Checker,
    at: &KeyPath,
    b: &BeamEnableSection,
    m: Option<&MotionCompensation>,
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
    if ok && m.is_some() && period_ticks >= max_age_ticks {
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
        tracking: m.map(|m| TrackingGate {
            tracker: m.tracker,
            markers: m.markers.clone(),
            max_age_ticks,
            residual_max_m: b.residual_mm * 1e-3,
            model_max_age_ticks: ticks_at(b.model_max_age_s, hz),
        }),
        period_ticks,
        max_pose_error_m: b.max_pose_error_mm * 1e-3,
        max_pose_error_rad: b.max_pose_error_deg.to_radians(),
        tick_s: 1.0 / hz,
    })
}
