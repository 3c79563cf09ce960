//! `[task.drr_registration]` → the corrector that registers x-rays to a body's CT
//! ([`crate::control::drr_registration`]): the imager read, the body's CT made an
//! attenuation volume, and for a stereo imager the library of its DRRs under the imager's two
//! views (spec registration.md §2.4 step 1, "offline": what is rendered is fixed here, and
//! rendered before the run's first image); for a C-arm, the tracker and the reference base
//! its shots are registered on.

use std::sync::Arc;

use nalgebra::Point3;

use crate::bounds::fmt_num;
use crate::control::drr_registration::{
    CArmMarker, DrrAnchor, DrrInputs, DrrPrepared, DrrRegistration, MAX_REFERENCE_SKEW_S,
};
use crate::imaging::drr::Projection;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::DrrRegistrationSection;
use crate::sensors::SensorKind;

use super::{Navigation, StackInputs, sensor_of};

/// The most DRR rays a library may cast (entries × views × pixels): about a minute of this
/// machine.
const MAX_LIBRARY_RAYS: f64 = 2e8;

/// The DRR registration of a task's `[task.drr_registration]` table at `at`; None, with the
/// problems, when it cannot run.
pub(super) fn drr_registration(
    c: &mut Checker,
    at: &KeyPath,
    s: &DrrRegistrationSection,
    inputs: &StackInputs<'_>,
    nav: &Navigation<'_>,
) -> Option<DrrRegistration> {
    let imager = sensor_of(
        c,
        at.key("imager"),
        s.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Xray(_) | SensorKind::CArm(_)),
        ("an", "imager"),
    );
    let mut ok = c.positive_max(at.key("threshold_mm"), s.threshold_mm, 1e3, "mm")
        & c.positive_max(at.key("threshold_deg"), s.threshold_deg, 180.0, "deg")
        & c.positive_max(at.key("stop_mm"), s.stop_mm, 1e3, "mm")
        & c.within(at.key("target_mm"), &s.target_mm, 1e4, "mm")
        & c.non_negative_max(
            at.key("library_range_deg"),
            s.library_range_deg,
            20.0,
            "deg",
        )
        & c.positive_max(at.key("library_step_deg"), s.library_step_deg, 20.0, "deg")
        & c.non_negative_max(at.key("pause_s"), s.pause_s, 600.0, "s")
        & c.non_negative_max(at.key("min_similarity"), s.min_similarity, 1.0, "")
        & c.count_within(
            at.key("search_px"),
            s.search_px.max(0) as usize,
            1..=64,
            "searches 1 to 64 px of shift",
        )
        & c.count_within(
            at.key("refine_renders"),
            s.refine_renders,
            0..=5000,
            "renders 0 to 5000 DRRs per registration",
        );
    if s.search_px < 1 {
        ok = false;
    }
    for (k, t) in s.targets_mm.iter().enumerate() {
        ok &= c.within(at.key("targets_mm").index(k), &t.0, 1e4, "mm");
    }
    if ok && s.stop_mm < s.threshold_mm {
        c.problems.push(Problem::num(
            at.key("stop_mm"),
            s.stop_mm,
            format!(
                "is below threshold_mm = {}: the plan would halt before it is ever corrected",
                fmt_num(s.threshold_mm)
            ),
        ));
        ok = false;
    }
    let steps = (s.library_range_deg / s.library_step_deg + 1e-9).floor();
    if ok && steps > 20.0 {
        c.problems.push(Problem::num(
            at.key("library_range_deg"),
            s.library_range_deg,
            format!(
                "is more than 20 steps of library_step_deg = {}: the library would have {} entries",
                fmt_num(s.library_step_deg),
                fmt_num((2.0 * steps + 1.0).powi(3))
            ),
        ));
        ok = false;
    }
    let body = nav.bodies.iter().position(|b| b.id == s.on);
    let body = match body {
        Some(b) if nav.bodies[b].ct.is_some() => Some(b),
        Some(_) => {
            c.problems.push(Problem::at(
                at.key("on"),
                format!("\"{}\"", s.on),
                "has no ct: the plan is registered on a body's CT (give it ct = { phantom = … })",
            ));
            None
        }
        None => {
            if !nav.rejected.iter().any(|r| r == &s.on) {
                let with_ct: Vec<&str> = nav
                    .bodies
                    .iter()
                    .filter(|b| b.ct.is_some())
                    .map(|b| b.id.as_str())
                    .collect();
                c.problems.push(Problem::at(
                    at.key("on"),
                    format!("\"{}\"", s.on),
                    format!(
                        "is not a [[body]] of the scene (bodies with a ct: {})",
                        if with_ct.is_empty() {
                            "none".into()
                        } else {
                            crate::text::backticked(&with_ct)
                        }
                    ),
                ));
            }
            None
        }
    };
    let (imager, body) = (imager?, body?);
    let imager_id = &inputs.sensors[imager.index()].id;
    let (views, anchor) = match &inputs.sensors[imager.index()].kind {
        SensorKind::Xray(x) => {
            let Some(spec) = x.image else {
                c.problems.push(Problem::at(
                    at.key("imager"),
                    format!("\"{imager_id}\""),
                    "takes no images: give it image = { size_px = … } to register its x-rays to DRRs",
                ));
                return None;
            };
            for (key, given) in [
                ("tracker", &s.tracker),
                ("reference", &s.reference),
                ("carm_marker", &s.carm_marker),
            ] {
                if given.is_some() {
                    c.problems.push(Problem::missing(
                        at.key(key),
                        "is for a C-arm's shots on a reference base: a stereo imager's views are fixed in the room",
                    ));
                    ok = false;
                }
            }
            let views: Vec<Projection> =
                x.pairs.iter().map(|p| p.projection(spec.size_px)).collect();
            let entries = (2.0 * steps + 1.0).powi(3);
            let rays = entries * views.len() as f64 * (spec.size_px as f64).powi(2);
            if ok && rays > MAX_LIBRARY_RAYS {
                c.problems.push(Problem::num(
                    at.key("library_range_deg"),
                    s.library_range_deg,
                    format!(
                        "makes a library of {} DRRs of {} px² each ({} rays): at most {} (narrow the range, widen the step, or shrink the imager's image)",
                        fmt_num(entries * views.len() as f64),
                        spec.size_px,
                        fmt_num(rays),
                        fmt_num(MAX_LIBRARY_RAYS)
                    ),
                ));
                return None;
            }
            (views, None)
        }
        SensorKind::CArm(carm) => {
            ok &= c.count_within(
                at.key("shots"),
                s.shots,
                1..=16,
                "registers 1 to 16 shots together",
            );
            if s.refine_renders == 0 {
                c.problems.push(Problem::num(
                    at.key("refine_renders"),
                    0.0,
                    "must be at least 1 with a C-arm: its shots are registered by the refinement alone",
                ));
                ok = false;
            }
            let (Some(tracker), Some(reference)) = (&s.tracker, &s.reference) else {
                c.problems.push(Problem::missing(
                    at.key(if s.tracker.is_none() { "tracker" } else { "reference" }),
                    "a C-arm's shots are registered on a tracked reference base: give tracker = \"…\" and reference = \"…\" (a [[tool]] on the body)",
                ));
                return None;
            };
            let (sensor, tool) =
                super::tracker_and_tool(c, &at.clone(), tracker, reference, inputs);
            let (sensor, tool) = (sensor?, tool?);
            let world_from_tracker = inputs.sensors[sensor.index()].kind.world_from_tracker()?;
            let carm_marker = match &s.carm_marker {
                Some(id) => Some(carm_marker(
                    c,
                    at,
                    id,
                    s,
                    (imager, sensor),
                    carm,
                    (inputs, nav),
                )?),
                None => {
                    for (key, given, what) in [
                        (
                            "carm_calibration_error",
                            s.carm_calibration_error.is_some(),
                            "is the error of the C-arm marker's calibration",
                        ),
                        (
                            "carm_focal",
                            s.carm_focal.is_some(),
                            "places the shots by the C-arm's tracked marker",
                        ),
                    ] {
                        if given {
                            c.problems.push(Problem::missing(
                                at.key(key),
                                format!("{what}: give carm_marker = \"…\" too"),
                            ));
                            return None;
                        }
                    }
                    None
                }
            };
            (
                Vec::new(),
                Some(DrrAnchor {
                    tracker: sensor,
                    reference: tool,
                    carm_marker,
                    world_from_tracker,
                    shots: s.shots,
                    max_skew_ticks: crate::clock::ticks_at(MAX_REFERENCE_SKEW_S, inputs.physics_hz),
                }),
            )
        }
        _ => return None,
    };
    if !ok {
        return None;
    }
    let b = &nav.bodies[body];
    let planned = b.planned_pose(nav.bodies);
    let planned_mm = crate::math::isometry_mm(&planned);
    let ct_of = b.ct.as_ref()?;
    let prepared = Arc::new(DrrPrepared::new(DrrInputs {
        phantom: ct_of.phantom.clone(),
        parts: ct_of.parts.clone(),
        extent_mm: ct_of.extent_mm,
        spacing_mm: ct_of.spacing_mm,
        volume: ct_of.volume.clone(),
        views,
        planned_mm,
        target_mm: Point3::from(s.target_mm),
        range_deg: s.library_range_deg,
        step_deg: s.library_step_deg,
    }));
    let mm = |v: &[f64; 3]| Point3::new(v[0], v[1], v[2]) * 1e-3;
    Some(DrrRegistration {
        imager,
        prepared,
        anchor,
        search_px: s.search_px,
        refine_renders: s.refine_renders,
        min_similarity: s.min_similarity,
        threshold_m: s.threshold_mm * 1e-3,
        threshold_rad: s.threshold_deg.to_radians(),
        stop_m: s.stop_mm * 1e-3,
        pause_ticks: crate::clock::ticks_at(s.pause_s, inputs.physics_hz),
        pause_s: s.pause_s,
        world_from_image_planned: planned,
        centre: mm(&s.target_mm),
        on: crate::ids::BodyId::from_index(body),
        targets: std::iter::once(mm(&s.target_mm))
            .chain(s.targets_mm.iter().map(|t| mm(&t.0)))
            .collect(),
        undistort: s.undistort,
    })
}

/// The C-arm's marker `id` of `at.carm_marker`: a tool on the C-arm's flange that `tracker`
/// follows, with the shot's projection in that tool's frame (its calibration, spec §2.5).
fn carm_marker(
    c: &mut Checker,
    at: &KeyPath,
    id: &str,
    s: &DrrRegistrationSection,
    (imager, tracker): (crate::ids::SensorId, crate::ids::SensorId),
    carm: &crate::sensors::carm::CArmImager,
    (inputs, nav): (&StackInputs<'_>, &Navigation<'_>),
) -> Option<CArmMarker> {
    let key = at.key("carm_marker");
    let among = super::tracked_tool(c, &key, id, Some(tracker), inputs)?;
    let tool = inputs.tools.iter().find(|t| t.id == id)?;
    if tool.carrier != crate::room::tool::Carrier::Flange(carm.robot) {
        c.problems.push(Problem::at(
            key,
            format!("\"{id}\""),
            format!(
                "is not on the C-arm `{}`: the marker that places its shots rides on its flange (give the tool robot = \"{}\")",
                inputs.robot_ids[carm.robot.index()],
                inputs.robot_ids[carm.robot.index()]
            ),
        ));
        return None;
    }
    let mut assumed_mount = tool.carrier_from_tool;
    if let Some(e) = &s.carm_calibration_error {
        let ek = at.key("carm_calibration_error");
        if !(c.within(ek.key("xyz_mm"), &e.xyz_mm, 1e3, "mm")
            & c.within(ek.key("rpy_deg"), &e.rpy_deg, 90.0, "deg"))
        {
            return None;
        }
        assumed_mount *= e.isometry();
    }
    let focal = match &s.carm_focal {
        Some(f) => {
            let stage = nav.stages.iter().position(|st| &st.id == f);
            match stage.map(|k| &nav.stages[k].kind) {
                Some(crate::navigation::StageKind::CarmFocal(cf)) => {
                    if cf.imager != imager {
                        c.problems.push(Problem::at(
                            at.key("carm_focal"),
                            format!("\"{f}\""),
                            "calibrates another imager than this registration's",
                        ));
                        return None;
                    }
                    stage.map(|k| (crate::ids::StageId::from_index(k), cf.to_tick))
                }
                _ => {
                    if !nav.rejected.iter().any(|r| r == f) {
                        c.problems.push(Problem::at(
                            at.key("carm_focal"),
                            format!("\"{f}\""),
                            "is not a [[calibration]] of kind carm_focal of the scene",
                        ));
                    }
                    return None;
                }
            }
        }
        None => None,
    };
    Some(CArmMarker {
        tool: among,
        detector: carm.detector(&assumed_mount),
        focal,
    })
}
