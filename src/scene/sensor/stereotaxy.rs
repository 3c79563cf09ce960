//! The sensors of stereotaxy: a `ct_slice` `[[imager]]` (a CT scanner's slices of the room,
//! [`crate::sensors::ct_slice`]) and the frame-contact sensor of each body's
//! `stereotaxic_frame` ([`crate::sensors::frame_contact`], id `<body>.frame_contact`).

use crate::clock::{Schedule, ticks_at};
use crate::room::body::BodyModel;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::ImagerSection;
use crate::sensors::ct_slice::CtScanner;
use crate::sensors::frame_contact::FrameContactSensor;
use crate::sensors::xray_image::RadiopaqueBody;
use crate::sensors::{SensorKind, SensorModel};

use super::SensorTiming;

/// The most slices a scan may take.
const MAX_SLICES: usize = 64;
/// The largest slice side (px).
const MAX_SLICE_PX: usize = 1024;
/// The most pixels a scan may have (each 27 samples of the room): 64 slices of 512².
const MAX_SCAN_PX: usize = 64 * 512 * 512;

/// A `ct_slice` imager at `xp`, imaging `bodies`; None after reporting its problems.
pub(super) fn ct_slice_imager(
    c: &mut Checker,
    xp: &KeyPath,
    x: &ImagerSection,
    physics_hz: f64,
    duration_s: f64,
    bodies: Vec<RadiopaqueBody>,
) -> Option<SensorModel> {
    let before = c.problems.len();
    for (key, given) in [
        ("robot", x.robot.is_some()),
        ("isocenter_m", x.isocenter_m.is_some()),
        ("period_s", x.period_s.is_some()),
        ("on_request", x.on_request),
        ("source_distance_m", x.source_distance_m.is_some()),
        ("detector_distance_m", x.detector_distance_m.is_some()),
        ("sid_m", x.sid_m.is_some()),
        ("sid_nominal_m", x.sid_nominal_m.is_some()),
        ("beam_angle_deg", x.beam_angle_deg.is_some()),
        ("detector_size_m", x.detector_size_m.is_some()),
        ("noise_mm", x.noise_mm.is_some()),
        ("four_d_ct", x.four_d_ct.is_some()),
        ("image", x.image.is_some()),
        ("distortion", x.distortion.is_some()),
    ] {
        if given {
            c.problems.push(Problem::missing(
                xp.key(key),
                "does not apply to a ct_slice imager (it scans once, at the start; its slices are set in `slices`)",
            ));
        }
    }
    let Some(s) = &x.slices else {
        c.problems.push(Problem::missing(
            xp.key("slices"),
            "a ct_slice imager needs its slices: slices = { pose = {…}, offsets_mm = [...] }",
        ));
        return None;
    };
    let sp = xp.key("slices");
    let world_from_scanner = c.pose(sp.key("pose"), &s.pose);
    c.count_within(
        sp.key("offsets_mm"),
        s.offsets_mm.len(),
        1..=MAX_SLICES,
        format!("must list from 1 to {MAX_SLICES} slices"),
    );
    c.within(sp.key("offsets_mm"), &s.offsets_mm, 1e3, "mm");
    for (k, z) in s.offsets_mm.iter().enumerate() {
        if s.offsets_mm[..k].contains(z) {
            c.problems.push(Problem::num(
                sp.key("offsets_mm").index(k),
                *z,
                "is listed twice",
            ));
        }
    }
    c.positive_max(sp.key("pixel_mm"), s.pixel_mm, 10.0, "mm");
    let px_ok = c.count_within(
        sp.key("size_px"),
        s.size_px,
        8..=MAX_SLICE_PX,
        format!("must be from 8 to {MAX_SLICE_PX} pixels"),
    );
    c.positive_max(sp.key("thickness_mm"), s.thickness_mm, 20.0, "mm");
    c.non_negative_max(sp.key("noise_hu"), s.noise_hu, 1e4, "HU");
    if px_ok && s.offsets_mm.len() * s.size_px * s.size_px > MAX_SCAN_PX {
        c.problems.push(Problem::num(
            sp.key("size_px"),
            s.size_px as f64,
            format!(
                "with {} slices is {} pixels: at most {MAX_SCAN_PX} (fewer slices, or smaller ones)",
                s.offsets_mm.len(),
                s.offsets_mm.len() * s.size_px * s.size_px
            ),
        ));
    }
    c.non_negative_max(xp.key("latency_ms"), x.latency_ms, 1e5, "ms");
    if bodies.is_empty() {
        c.problems.push(Problem::missing(
            xp.clone(),
            "a CT scanner images radiopaque bodies: the scene needs a [[body]] with a ct, radiopaque or a stereotaxic_frame",
        ));
    }
    if c.problems.len() > before {
        return None;
    }
    let timing = SensorTiming {
        // One scan, at tick 0: the next would be after the run.
        schedule: Schedule::new(1.0 / (duration_s.max(0.0) + 1.0), physics_hz),
        latency_ticks: ticks_at(x.latency_ms * 1e-3, physics_hz),
        dropout: None,
        on_request: false,
    };
    Some(timing.sensor(
        x.id.clone(),
        SensorKind::CtSlice(Box::new(CtScanner {
            world_from_scanner,
            offsets_mm: s.offsets_mm.clone(),
            pixel_mm: s.pixel_mm,
            size_px: s.size_px,
            thickness_mm: s.thickness_mm,
            noise_hu: s.noise_hu,
            bodies,
        })),
    ))
}

/// The frame-contact sensor of every body with a stereotaxic frame (its rate checked with
/// the frame), clamped where the body starts.
pub(in crate::scene) fn frame_contacts(bodies: &[BodyModel], physics_hz: f64) -> Vec<SensorModel> {
    bodies
        .iter()
        .enumerate()
        .filter_map(|(k, b)| {
            let f = b.stereotaxic_frame.as_ref()?;
            let timing = SensorTiming {
                schedule: Schedule::new(f.contact_rate_hz.min(physics_hz), physics_hz),
                latency_ticks: 0,
                dropout: None,
                on_request: false,
            };
            Some(timing.sensor(
                format!("{}.frame_contact", b.id),
                SensorKind::FrameContact(Box::new(FrameContactSensor {
                    body: crate::ids::BodyId::from_index(k),
                    body_from_frame: f.body_from_frame,
                    world_from_clamped: b.world_from_body * f.body_from_frame,
                    points_m: f.clamp_points_m(),
                    noise_m: f.contact_noise_m,
                })),
            ))
        })
        .collect()
}
