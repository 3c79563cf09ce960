//! `[task.point_registration]` and `[task.follow_reference]` → the registering correctors
//! ([`crate::control::point_registration`], [`crate::control::follow_reference`]): the
//! digitiser read, the CT's landmarks and outer surface (extracted here, at compile time,
//! from the body's CT at its voxel size), the room's calibration of the tracker.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3};

use crate::control::follow_reference::FollowReference;
use crate::control::point_registration::PointRegistration;
use crate::imaging::surface::CtSurface;
use crate::navigation::StageKind;
use crate::registration::icp::{IcpOptions, Metric};
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::{FollowReferenceSection, PointRegistrationSection};

use super::{Navigation, StackInputs};

/// The point registration of a task's table at `at`.
pub(super) fn point_registration(
    c: &mut Checker,
    at: &KeyPath,
    s: &PointRegistrationSection,
    inputs: &StackInputs<'_>,
    nav: &Navigation<'_>,
) -> Option<PointRegistration> {
    let ok = c.positive_max(at.key("max_fre_mm"), s.max_fre_mm, 1e3, "mm")
        & c.non_negative_max(at.key("pause_s"), s.pause_s, 600.0, "s")
        & c.count_within(
            at.key("min_surface_points"),
            s.min_surface_points,
            6..=100_000,
            "needs 6 to 100000 surface points before the ICP",
        )
        & c.within(
            at.key("tracker_calibration_error_mm"),
            &s.tracker_calibration_error_mm,
            1e3,
            "mm",
        );
    for (k, t) in s.targets_mm.iter().enumerate() {
        c.within(at.key("targets_mm").index(k), &t.0, 1e4, "mm");
    }
    let Some(d) = nav.digitisers.iter().find(|d| d.id == s.digitiser) else {
        if !nav.rejected.iter().any(|r| r == &s.digitiser) {
            let known: Vec<&str> = nav.digitisers.iter().map(|d| d.id.as_str()).collect();
            c.problems.push(Problem::at(
                at.key("digitiser"),
                format!("\"{}\"", s.digitiser),
                format!(
                    "is not a [[digitise]] of the scene (digitisers: {})",
                    if known.is_empty() {
                        "none".into()
                    } else {
                        crate::text::backticked(&known)
                    }
                ),
            ));
        }
        return None;
    };
    if !ok {
        return None;
    }
    let body = nav.bodies.get(d.on)?;
    let ct = body.ct.as_ref()?;
    let StageKind::Digitise(stage) = &nav.stages.get(d.stage)?.kind else {
        return None;
    };
    let world_from_tracker = inputs.sensors[stage.tracker.index()]
        .kind
        .world_from_tracker()?;
    let e = s.tracker_calibration_error_mm;
    // Without swipes there is nothing to refine on.
    let surface = if s.icp && d.swipes {
        ct.surface().unwrap_or_default()
    } else {
        Arc::new(CtSurface::default())
    };
    Some(PointRegistration {
        digitiser: crate::ids::StageId::from_index(d.stage),
        tracker: stage.tracker,
        reference: stage.reference,
        landmarks: d.landmarks_m.clone(),
        surface,
        min_surface_points: s.min_surface_points,
        icp: IcpOptions {
            metric: Metric::PointToPlane,
            trim: 0.95,
            max_iterations: 100,
            rms_tolerance: 1e-9,
            ..IcpOptions::default()
        },
        world_from_tracker: Isometry3::from(Translation3::new(
            e[0] * 1e-3,
            e[1] * 1e-3,
            e[2] * 1e-3,
        )) * world_from_tracker,
        world_from_image_planned: body.planned_pose(nav.bodies),
        max_fre_m: s.max_fre_mm * 1e-3,
        pause_ticks: crate::clock::ticks_at(s.pause_s, inputs.physics_hz),
        on: crate::ids::BodyId::from_index(d.on),
        targets: s
            .targets_mm
            .iter()
            .map(|t| Point3::new(t.0[0], t.0[1], t.0[2]) * 1e-3)
            .collect(),
    })
}

/// The reference follower of a task's table at `at`.
pub(super) fn follow_reference(
    c: &mut Checker,
    at: &KeyPath,
    s: &FollowReferenceSection,
) -> Option<FollowReference> {
    c.positive_max(at.key("stop_mm"), s.stop_mm, 1e4, "mm")
        .then_some(FollowReference {
            stop_m: s.stop_mm * 1e-3,
        })
}
