//! `[[imager]]` sections → x-ray imagers: the stereo pair ([`crate::sensors::xray`],
//! fiducials or a 4D CT's phases) and the C-arm's imager ([`crate::sensors::carm`]), with
//! their pixel images.

use nalgebra::Point3;

use crate::bounds::{self, fmt_num};
use crate::ids::RobotId;
use crate::model::RobotModel;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::FourDctSection;
use crate::sensors::four_d_ct::FourDct;
use crate::sensors::xray::StereoXray;
use crate::sensors::xray_image::RadiopaqueBody;
use crate::sensors::{SensorKind, SensorModel};
use crate::sources::patient::{Driver, PatientModel, Role};

use super::{Cadence, Timing, timing};
use crate::scene::check::Checker;

/// The largest detector side an imager may image at (px).
const MAX_IMAGE_PX: usize = 2048;
/// The most pixels a periodic imager may render in a run (each a ray through the patient,
/// and a byte in the recording): about ten minutes of this machine, a gigabyte of images.
const MAX_IMAGE_RAYS: f64 = 1e9;

/// `[[imager]]` entries → x-ray sensors: stereo imagers localising fiducials (and imaging
/// when asked), C-arm imagers imaging along a C-arm robot's beam.
#[allow(clippy::too_many_arguments)]
pub(in crate::scene) fn compile_imagers(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    duration_s: f64,
    patient: Option<&PatientModel>,
    robots: &[RobotModel],
    bodies: &[crate::room::body::BodyModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    use crate::scene::schema::{self as sch, ImagerKindSpec};
    let mut out = Vec::new();
    // Each body x-rays see: its solids, or its CT volume (HU); then the robots' instruments.
    use crate::room::tool::Carrier;
    let radiopaque: Vec<(
        Carrier,
        Vec<crate::imaging::phantom::Part>,
        Option<HuVolume>,
    )> = bodies
        .iter()
        .enumerate()
        .map(|(k, b)| {
            (
                Carrier::Body(crate::ids::BodyId::from_index(k)),
                b.xray_parts(),
                b.ct.as_ref().and_then(|ct| ct.volume.clone()),
            )
        })
        .chain(robots.iter().enumerate().filter_map(|(k, r)| {
            let i = r.instrument.as_ref()?;
            Some((
                Carrier::Flange(crate::ids::RobotId::from_index(k)),
                i.xray_parts(),
                None,
            ))
        }))
        .filter(|(_, parts, volume)| !parts.is_empty() || volume.is_some())
        .collect();
    for (i, x) in &file.imager {
        let xp = KeyPath::root().key("imager").index(*i);
        c.id(xp.key("id"), &x.id, ids);
        if x.kind == ImagerKindSpec::CtSlice {
            let list = radiopaque
                .iter()
                .map(|(carrier, parts, _)| RadiopaqueBody {
                    carrier: *carrier,
                    parts: parts.clone(),
                    volume: None,
                })
                .filter(|b| !b.parts.is_empty())
                .collect();
            match super::stereotaxy::ct_slice_imager(c, &xp, x, physics_hz, duration_s, list) {
                Some(s) => out.push(s),
                None => rejected.push(x.id.clone()),
            }
            continue;
        }
        let timing = timing(
            c,
            &xp,
            &Timing {
                cadence: Cadence::Period {
                    period_s: x.period_s,
                    default_s: sch::DEFAULT_XRAY_PERIOD_S,
                    on_request: x.on_request,
                },
                latency_ms: x.latency_ms,
                max_latency_ms: 1e5,
                dropout: None,
            },
            physics_hz,
            duration_s,
        );
        let mut ok = timing.is_some();
        let period_s = x.period_s.unwrap_or(sch::DEFAULT_XRAY_PERIOD_S);
        // Keys of the other kind would be silently ignored.
        let (kind_name, foreign): (&str, Vec<(&str, bool)>) = match x.kind {
            ImagerKindSpec::StereoXray => (
                "stereo_xray",
                vec![
                    ("robot", x.robot.is_some()),
                    ("sid_m", x.sid_m.is_some()),
                    ("sid_nominal_m", x.sid_nominal_m.is_some()),
                    ("slices", x.slices.is_some()),
                    ("distortion", x.distortion.is_some()),
                ],
            ),
            ImagerKindSpec::CArm => (
                "c_arm",
                vec![
                    ("isocenter_m", x.isocenter_m.is_some()),
                    ("source_distance_m", x.source_distance_m.is_some()),
                    ("detector_distance_m", x.detector_distance_m.is_some()),
                    ("beam_angle_deg", x.beam_angle_deg.is_some()),
                    ("noise_mm", x.noise_mm.is_some()),
                    ("four_d_ct", x.four_d_ct.is_some()),
                    ("slices", x.slices.is_some()),
                ],
            ),
            // Compiled above.
            ImagerKindSpec::CtSlice => continue,
        };
        for (key, given) in foreign {
            if given {
                c.problems.push(Problem::missing(
                    xp.key(key),
                    format!("does not apply to a {kind_name} imager"),
                ));
                ok = false;
            }
        }
        let image = match (&x.image, x.kind) {
            (Some(img), _) => image_spec(c, &xp.key("image"), img),
            (None, ImagerKindSpec::CArm) => image_spec(c, &xp.key("image"), &Default::default()),
            (None, ImagerKindSpec::StereoXray | ImagerKindSpec::CtSlice) => None,
        };
        ok &= x.image.is_none() || image.is_some();
        if let Some(spec) = &image
            && ok
            && !x.on_request
        {
            let views = if x.kind == ImagerKindSpec::StereoXray {
                2.0
            } else {
                1.0
            };
            let rays =
                ((duration_s / period_s).floor() + 1.0) * views * (spec.size_px as f64).powi(2);
            if rays > MAX_IMAGE_RAYS {
                c.problems.push(Problem::num(
                    xp.key("period_s"),
                    period_s,
                    format!(
                        "images {} pixels over the run at image.size_px = {}: at most {} (lengthen the period, shrink the image, or image on request)",
                        fmt_num(rays),
                        spec.size_px,
                        fmt_num(MAX_IMAGE_RAYS)
                    ),
                ));
                ok = false;
            }
        }
        let default_detector = match x.kind {
            ImagerKindSpec::StereoXray => sch::DEFAULT_STEREO_DETECTOR_M,
            ImagerKindSpec::CArm | ImagerKindSpec::CtSlice => sch::DEFAULT_CARM_DETECTOR_M,
        };
        let detector_size_m = x.detector_size_m.unwrap_or(default_detector);
        ok &= c.positive_max(xp.key("detector_size_m"), detector_size_m, 10.0, "m");
        // Both kinds image (or localise in) the patient, or the room's radiopaque bodies.
        if patient.is_none() && radiopaque.is_empty() {
            // The patient's and the bodies' own problems are reported; what follows from
            // them is not.
            let body_rejected = file.body.iter().any(|(_, b)| rejected.contains(&b.id));
            if !(file.patient.is_some() || file.patient_rejected || body_rejected) {
                c.problems.push(Problem::missing(
                    xp.clone(),
                    "an imager images the patient or radiopaque bodies: the scene needs a [patient], or a [[body]] with a ct or radiopaque",
                ));
            }
            rejected.push(x.id.clone());
            continue;
        }
        let kind = match x.kind {
            ImagerKindSpec::StereoXray => {
                stereo_imager(c, &xp, x, detector_size_m, image, patient, &mut ok)
            }
            ImagerKindSpec::CArm => {
                carm_imager(c, &xp, x, detector_size_m, image, robots, rejected, &mut ok)
            }
            ImagerKindSpec::CtSlice => None,
        }
        .map(|kind| with_bodies(kind, &radiopaque));
        let (Some(kind), Some(timing)) = (kind.filter(|_| ok), timing) else {
            rejected.push(x.id.clone());
            continue;
        };
        out.push(timing.sensor(x.id.clone(), kind));
    }
    out
}

/// A body's CT volume in HU.
type HuVolume = std::sync::Arc<crate::imaging::volume::Volume<f32>>;

/// `kind` imaging the room's radiopaque bodies too (a CT volume as the attenuation its
/// water's μ gives).
fn with_bodies(
    mut kind: SensorKind,
    bodies: &[(
        crate::room::tool::Carrier,
        Vec<crate::imaging::phantom::Part>,
        Option<HuVolume>,
    )],
) -> SensorKind {
    let mu_water = kind
        .capabilities()
        .images
        .map_or(crate::imaging::attenuation::MU_WATER_PER_MM, |i| {
            i.spec.mu_water_per_mm
        });
    let list: Vec<RadiopaqueBody> = bodies
        .iter()
        .map(|(carrier, parts, volume)| RadiopaqueBody {
            carrier: *carrier,
            parts: parts.clone(),
            volume: volume.as_ref().map(|v| {
                std::sync::Arc::new(crate::imaging::drr::DrrVolume::new(
                    crate::imaging::attenuation::attenuation(v, mu_water),
                ))
            }),
        })
        .collect();
    match &mut kind {
        SensorKind::Xray(x) => x.bodies = list,
        SensorKind::CArm(x) => x.bodies = list,
        _ => {}
    }
    kind
}

/// An imager's `image` table, checked.
fn image_spec(
    c: &mut Checker,
    at: &KeyPath,
    img: &crate::scene::schema::ImageSection,
) -> Option<crate::sensors::xray_image::ImageSpec> {
    let mut ok = c.count_within(
        at.key("size_px"),
        img.size_px,
        1..=MAX_IMAGE_PX,
        format!("must be from 1 to {MAX_IMAGE_PX} pixels"),
    );
    ok &= c.non_negative_max(
        at.key("photons_per_px"),
        img.photons_per_px,
        crate::imaging::exposure::MAX_PHOTONS_PER_PX,
        "photons",
    );
    ok &= c.non_negative_max(at.key("blur_px"), img.blur_px, 100.0, "px");
    ok &= c.positive_max(
        at.key("mu_water_per_mm"),
        img.mu_water_per_mm,
        10.0,
        "per mm",
    );
    ok.then_some(crate::sensors::xray_image::ImageSpec {
        size_px: img.size_px,
        photons_per_px: img.photons_per_px,
        blur_px: img.blur_px,
        mu_water_per_mm: img.mu_water_per_mm,
    })
}

/// A `stereo_xray` imager's pairs, fiducials and 4D CT.
fn stereo_imager(
    c: &mut Checker,
    xp: &KeyPath,
    x: &crate::scene::schema::ImagerSection,
    detector_size_m: f64,
    image: Option<crate::sensors::xray_image::ImageSpec>,
    patient: Option<&PatientModel>,
    ok: &mut bool,
) -> Option<SensorKind> {
    use crate::scene::schema as sch;
    let Some(isocenter) = x.isocenter_m else {
        c.problems.push(Problem::missing(
            xp.key("isocenter_m"),
            "a stereo_xray imager needs the point its beams cross: isocenter_m = [x, y, z]",
        ));
        *ok = false;
        return None;
    };
    *ok &= c.within(xp.key("isocenter_m"), &isocenter, bounds::MAX_LENGTH_M, "m");
    let source_distance_m = x
        .source_distance_m
        .unwrap_or(sch::DEFAULT_SOURCE_DISTANCE_M);
    let detector_distance_m = x
        .detector_distance_m
        .unwrap_or(sch::DEFAULT_DETECTOR_DISTANCE_M);
    let beam_angle_deg = x.beam_angle_deg.unwrap_or(sch::DEFAULT_BEAM_ANGLE_DEG);
    let noise_mm = x.noise_mm.unwrap_or(sch::DEFAULT_XRAY_NOISE_MM);
    *ok &= c.positive_max(xp.key("source_distance_m"), source_distance_m, 100.0, "m");
    *ok &= c.positive_max(
        xp.key("detector_distance_m"),
        detector_distance_m,
        100.0,
        "m",
    );
    let angle_ok = c.non_negative_max(xp.key("beam_angle_deg"), beam_angle_deg, 80.0, "deg");
    *ok &= angle_ok;
    *ok &= c.non_negative_max(xp.key("noise_mm"), noise_mm, 100.0, "mm");
    if angle_ok && beam_angle_deg < 5.0 {
        c.problems.push(Problem::num(
            xp.key("beam_angle_deg"),
            beam_angle_deg,
            "must be at least 5°: two nearly parallel beams cannot triangulate",
        ));
        *ok = false;
    }
    let fiducials: Vec<usize> = match (patient, &x.four_d_ct) {
        (Some(p), None) => p.of_role(Role::Fiducial).collect(),
        _ => Vec::new(),
    };
    let four_d_ct = match (&x.four_d_ct, patient) {
        (Some(spec), Some(p)) => {
            let ct = four_d_ct(c, &xp.key("four_d_ct"), spec, p);
            *ok &= ct.is_some();
            ct
        }
        (Some(_), None) => {
            c.problems.push(Problem::missing(
                xp.key("four_d_ct"),
                "a 4D CT is of the breathing patient: the scene needs a [patient]",
            ));
            *ok = false;
            None
        }
        (None, _) => None,
    };
    Some(SensorKind::Xray(Box::new(StereoXray {
        pairs: StereoXray::pairs_about(
            Point3::from(isocenter),
            beam_angle_deg.to_radians(),
            source_distance_m,
            detector_distance_m,
            detector_size_m,
        ),
        noise_m: noise_mm * 1e-3,
        fiducials,
        four_d_ct,
        image,
        bodies: Vec::new(),
    })))
}

/// A `c_arm` imager: the C-arm robot it rides on and its source–detector distance.
#[allow(clippy::too_many_arguments)]
fn carm_imager(
    c: &mut Checker,
    xp: &KeyPath,
    x: &crate::scene::schema::ImagerSection,
    detector_size_m: f64,
    image: Option<crate::sensors::xray_image::ImageSpec>,
    robots: &[RobotModel],
    rejected: &[String],
    ok: &mut bool,
) -> Option<SensorKind> {
    use crate::sim::urdf::AnalyticKind;
    let sid_m = x.sid_m.unwrap_or(crate::scene::schema::DEFAULT_CARM_SID_M);
    *ok &= c.positive_max(xp.key("sid_m"), sid_m, 100.0, "m");
    let sid_nominal_m = x.sid_nominal_m.unwrap_or(sid_m);
    if x.sid_nominal_m.is_some() {
        *ok &= c.positive_max(xp.key("sid_nominal_m"), sid_nominal_m, 100.0, "m");
    }
    let carms: Vec<&str> = robots
        .iter()
        .filter(|r| {
            matches!(
                r.description.analytic.map(|a| a.kind),
                Some(AnalyticKind::CArm(_))
            )
        })
        .map(|r| r.id.as_str())
        .collect();
    let listed = if carms.is_empty() {
        "none".to_string()
    } else {
        carms.join(", ")
    };
    let Some(name) = &x.robot else {
        c.problems.push(Problem::missing(
            xp.key("robot"),
            format!("a c_arm imager rides on a C-arm robot: name it (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    };
    if rejected.iter().any(|r| r == name) {
        *ok = false;
        return None;
    }
    let Some(k) = robots.iter().position(|r| &r.id == name) else {
        c.problems.push(Problem::at(
            xp.key("robot"),
            format!("\"{name}\""),
            format!("is not a robot of this scene (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    };
    if !carms.contains(&name.as_str()) {
        c.problems.push(Problem::at(
            xp.key("robot"),
            format!("\"{name}\""),
            format!("is not a C-arm: its URDF declares no C-arm model (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    }
    let distortion = match &x.distortion {
        Some(d) => {
            let dp = xp.key("distortion");
            let good = c.non_negative_max(dp.key("k1_per_mm2"), d.k1_per_mm2, 1e-5, "per mm²")
                & c.non_negative_max(dp.key("s_max"), d.s_max, 0.1, "")
                & c.non_negative_max(dp.key("disk_noise_px"), d.disk_noise_px, 5.0, "px");
            if !good {
                *ok = false;
                return None;
            }
            Some(crate::sensors::carm::IntensifierDistortion {
                k1_per_mm2: d.k1_per_mm2,
                s_max: d.s_max,
                disk_noise_px: d.disk_noise_px,
            })
        }
        None => None,
    };
    Some(SensorKind::CArm(Box::new(
        crate::sensors::carm::CArmImager {
            robot: RobotId::from_index(k),
            sid_m,
            sid_nominal_m,
            detector_m: detector_size_m,
            image: image?,
            bodies: Vec::new(),
            distortion,
        },
    )))
}

/// An imager's `four_d_ct`: the cycle imaged (by default the generated breathing's second
/// cycle, its period and pause) in K phases.
fn four_d_ct(
    c: &mut Checker,
    at: &KeyPath,
    spec: &FourDctSection,
    patient: &PatientModel,
) -> Option<FourDct> {
    let mut ok = c.count_within(
        at.key("phases"),
        spec.phases,
        2..=100,
        "must be from 2 to 100",
    );
    if let Some(v) = spec.start_s {
        ok &= c.non_negative_max(at.key("start_s"), v, bounds::MAX_TIME_S, "s");
    }
    if let Some(v) = spec.period_s {
        ok &= c.positive_max(at.key("period_s"), v, 60.0, "s");
    }
    let generated = match &patient.driver {
        Driver::Generator(b) => match b.cycles() {
            [] => Some((0.0, b.params().period_s)),
            cycles => {
                let k = cycles.get(1).unwrap_or(&cycles[0]);
                Some((k.start_s, k.period_s + k.pause_s))
            }
        },
        _ => None,
    };
    let (start_s, period_s) = match (spec.start_s, spec.period_s, generated) {
        (Some(s), Some(p), _) => (s, p),
        (s, p, Some((gs, gp))) => (s.unwrap_or(gs), p.unwrap_or(gp)),
        (s, _, None) => {
            c.problems.push(Problem::missing(
                at.key(if s.is_none() { "start_s" } else { "period_s" }),
                "the patient's breathing is a trace or a hold, not generated: give the cycle the 4D CT images (start_s and period_s)",
            ));
            return None;
        }
    };
    if let Driver::Generator(b) = &patient.driver
        && let Some(last) = b.cycles().last()
    {
        let end = last.start_s + last.period_s + last.pause_s;
        if ok && start_s + period_s > end {
            c.problems.push(Problem::num(
                at.key("start_s"),
                start_s,
                format!(
                    "with period_s = {} lies beyond the generated breathing, which ends at {} s",
                    fmt_num(period_s),
                    fmt_num(end)
                ),
            ));
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    match FourDct::acquire(patient, start_s, period_s, spec.phases) {
        Ok(ct) => Some(ct),
        Err(why) => {
            c.problems.push(Problem::missing(at.clone(), why));
            None
        }
    }
}
