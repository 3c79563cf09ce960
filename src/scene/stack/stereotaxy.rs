//! `[task.frame_registration]` and `[task.fixation_watchdog]` → mode 1's corrector
//! ([`crate::control::frame_registration`]) and safety check
//! ([`crate::control::fixation_watchdog`]): the CT scanner and the body with the
//! stereotaxic frame they read, and the frame base's mount in the room.

use crate::clock::ticks_at;
use crate::control::fixation_watchdog::FixationWatchdog;
use crate::control::frame_registration::FrameRegistration;
use crate::ids::SensorId;
use crate::room::body::BodyModel;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::{FixationWatchdogSection, FrameRegistrationSection};
use crate::sensors::SensorKind;

use super::{Navigation, StackInputs, sensor_of};

/// The body with the stereotaxic frame named at `at` (or the scene's only one).
fn framed_body<'a>(
    c: &mut Checker,
    at: KeyPath,
    named: Option<&str>,
    nav: &Navigation<'a>,
) -> Option<(usize, &'a BodyModel)> {
    let framed: Vec<(usize, &BodyModel)> = nav
        .bodies
        .iter()
        .enumerate()
        .filter(|(_, b)| b.stereotaxic_frame.is_some())
        .collect();
    match named {
        Some(n) => match framed.iter().find(|(_, b)| b.id == n) {
            Some(&found) => Some(found),
            None if nav.rejected.iter().any(|r| r == n) => None,
            None => {
                c.problems.push(Problem::at(
                    at,
                    format!("\"{n}\""),
                    "is not a [[body]] with a stereotaxic_frame",
                ));
                None
            }
        },
        None => match framed.as_slice() {
            [one] => Some(*one),
            // A body rejected for its own problems may have been the one.
            [] if !nav.rejected.is_empty() => None,
            [] => {
                c.problems.push(Problem::missing(
                    at,
                    "the scene has no stereotaxic frame: add stereotaxic_frame = { … } to the [[body]] of the head",
                ));
                None
            }
            _ => {
                c.problems.push(Problem::missing(
                    at,
                    "the scene has several stereotaxic frames: name the body, on = \"…\"",
                ));
                None
            }
        },
    }
}

/// The frame registration of a `[task.frame_registration]` table at `at`; None, with the
/// problems, when it cannot run.
pub(super) fn frame_registration(
    c: &mut Checker,
    at: &KeyPath,
    s: &FrameRegistrationSection,
    inputs: &StackInputs<'_>,
    nav: &Navigation<'_>,
) -> Option<FrameRegistration> {
    let imager = sensor_of(
        c,
        at.key("imager"),
        s.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::CtSlice(_)),
        ("a", "ct_slice imager"),
    );
    let body = framed_body(c, at.key("on"), s.on.as_deref(), nav);
    let mut ok = c.positive_max(at.key("tolerance_mm"), s.tolerance_mm, 10.0, "mm");
    if !(s.threshold_hu > -1000.0 && s.threshold_hu < f64::from(crate::sensors::ct_slice::MAX_HU)) {
        c.problems.push(Problem::num(
            at.key("threshold_hu"),
            s.threshold_hu,
            format!(
                "must be between −1000 HU (air) and {} HU (metal)",
                crate::sensors::ct_slice::MAX_HU
            ),
        ));
        ok = false;
    }
    let (imager, (k, body)) = (imager?, body?);
    let frame = body.stereotaxic_frame.as_ref()?;
    ok.then(|| FrameRegistration {
        imager,
        body: crate::ids::BodyId::from_index(k),
        localizers: frame.localizers.clone(),
        world_from_frame: body.world_from_body * frame.body_from_frame,
        threshold_hu: s.threshold_hu as f32,
        min_pixels: 3,
        tolerance_mm: s.tolerance_mm,
        max_off_mm: 15.0,
    })
}

/// The fixation watchdog of a `[task.fixation_watchdog]` table at `at`.
pub(super) fn fixation_watchdog(
    c: &mut Checker,
    at: &KeyPath,
    s: &FixationWatchdogSection,
    inputs: &StackInputs<'_>,
    nav: &Navigation<'_>,
) -> Option<FixationWatchdog> {
    let body = framed_body(c, at.key("on"), s.on.as_deref(), nav);
    let limit_ok = c.positive_max(at.key("limit_mm"), s.limit_mm, 100.0, "mm");
    let age_ok = c.positive_max(at.key("max_age_ms"), s.max_age_ms, 1e4, "ms");
    let (_, body) = body?;
    let frame = body.stereotaxic_frame.as_ref()?;
    let id = format!("{}.frame_contact", body.id);
    let sensor = inputs.sensors.iter().position(|x| x.id == id)?;
    let mut ok = limit_ok && age_ok;
    if age_ok && s.max_age_ms * 1e-3 * frame.contact_rate_hz.min(inputs.physics_hz) < 1.0 {
        c.problems.push(Problem::num(
            at.key("max_age_ms"),
            s.max_age_ms,
            format!(
                "is shorter than the frame-contact sensor's period ({} Hz): the watchdog would hold between its readings",
                crate::bounds::fmt_num(frame.contact_rate_hz)
            ),
        ));
        ok = false;
    }
    ok.then(|| FixationWatchdog {
        sensor: SensorId::from_index(sensor),
        limit_m: s.limit_mm * 1e-3,
        max_age_ticks: ticks_at(s.max_age_ms * 1e-3, inputs.physics_hz),
    })
}
