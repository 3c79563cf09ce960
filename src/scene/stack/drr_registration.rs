//! `[task.drr_registration]` → the mode-2 corrector on DRRs
//! ([`crate::control::drr_registration`]): the stereo imager read, the body's CT made an
//! attenuation volume, and the library of its DRRs under the imager's two views, rendered
//! here, at compile time (spec registration.md §2.4 step 1, "offline"). Both are kept per
//! process, so a sweep or a fuzz loop that loads one scene many times renders them once.

use std::sync::{Arc, LazyLock, Mutex};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::bounds::fmt_num;
use crate::control::drr_registration::DrrRegistration;
use crate::imaging::attenuation::{attenuation, ct_of_labels};
use crate::imaging::drr::{DrrVolume, Projection};
use crate::imaging::phantom::{grid_about_origin, voxelise};
use crate::registration::drr_registration::DrrLibrary;
use crate::room::body::BodyModel;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::DrrRegistrationSection;
use crate::sensors::SensorKind;

use super::{Navigation, StackInputs, sensor_of};

/// The most DRR rays a library may cast at compile time (entries × views × pixels): about
/// a minute of this machine.
const MAX_LIBRARY_RAYS: f64 = 2e8;
/// Libraries kept per process (each tens of megabytes).
const CACHED_LIBRARIES: usize = 4;

type Prepared = (Arc<DrrLibrary>, Arc<DrrVolume>);
type Cache = Mutex<Vec<(String, Prepared)>>;
static LIBRARIES: LazyLock<Cache> = LazyLock::new(Default::default);

/// The CT volume and the library of `body`'s CT under `views` about its planned pose
/// `planned_mm` (world mm), its rotations about the target `target_mm` (the CT frame), from
/// the process's cache when it has them.
fn prepare(
    body: &BodyModel,
    views: &[Projection],
    planned_mm: &Isometry3<f64>,
    target_mm: &Point3<f64>,
    range_deg: f64,
    step_deg: f64,
) -> Result<Prepared, String> {
    let ct = body.ct.as_ref().ok_or("the body has no ct")?;
    // Every input's exact bits: the same key means the same library.
    let key = format!(
        "{}|{}|{:?}|{:?}|{:?}|{}|{}",
        ct.phantom,
        ct.spacing_mm.to_bits(),
        views,
        planned_mm,
        target_mm,
        range_deg.to_bits(),
        step_deg.to_bits()
    );
    if let Ok(cache) = LIBRARIES.lock()
        && let Some((_, p)) = cache.iter().find(|(k, _)| *k == key)
    {
        return Ok(p.clone());
    }
    let grid =
        grid_about_origin(Vector3::from(ct.extent_mm), ct.spacing_mm).map_err(|e| e.to_string())?;
    let mu = attenuation(
        &ct_of_labels(&voxelise(&ct.parts, grid)),
        crate::imaging::attenuation::MU_WATER_PER_MM,
    );
    let volume = Arc::new(DrrVolume::new(mu));
    let centre = *planned_mm * target_mm;
    let library = Arc::new(DrrLibrary::build(
        &volume,
        views,
        centre,
        *planned_mm,
        range_deg,
        step_deg,
    )?);
    let prepared = (library, volume);
    if let Ok(mut cache) = LIBRARIES.lock() {
        if cache.len() >= CACHED_LIBRARIES {
            cache.remove(0);
        }
        cache.push((key, prepared.clone()));
    }
    Ok(prepared)
}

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
        |k| matches!(k, SensorKind::Xray(_)),
        ("a", "stereo_xray imager"),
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
    let SensorKind::Xray(x) = &inputs.sensors[imager.index()].kind else {
        return None;
    };
    let imager_id = &inputs.sensors[imager.index()].id;
    let Some(spec) = x.image else {
        c.problems.push(Problem::at(
            at.key("imager"),
            format!("\"{imager_id}\""),
            "takes no images: give it image = { size_px = … } to register its x-rays to DRRs",
        ));
        return None;
    };
    if !ok {
        return None;
    }
    let views: Vec<Projection> = x.pairs.iter().map(|p| p.projection(spec.size_px)).collect();
    let entries = (2.0 * steps + 1.0).powi(3);
    let rays = entries * views.len() as f64 * (spec.size_px as f64).powi(2);
    if rays > MAX_LIBRARY_RAYS {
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
    let b = &nav.bodies[body];
    let planned = b.start_pose(nav.bodies);
    let planned_mm = Isometry3::from_parts(
        Translation3::from(planned.translation.vector * 1e3),
        planned.rotation,
    );
    let target_mm = Point3::from(s.target_mm);
    let (library, ct) = match prepare(
        b,
        &views,
        &planned_mm,
        &target_mm,
        s.library_range_deg,
        s.library_step_deg,
    ) {
        Ok(p) => p,
        Err(e) => {
            c.problems.push(Problem::at(
                at.key("on"),
                format!("\"{}\"", s.on),
                format!("its CT's DRR library cannot be made: {e}"),
            ));
            return None;
        }
    };
    let mm = |v: &[f64; 3]| Point3::new(v[0], v[1], v[2]) * 1e-3;
    Some(DrrRegistration {
        imager,
        library,
        ct,
        search_px: s.search_px,
        refine_renders: s.refine_renders,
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
    })
}
