//! `[[tracker]]` sections → optical tracking cameras ([`crate::sensors::optical`]): the
//! camera's geometry, working volume, noise model, and the markers and tools it watches.

use nalgebra::Point3;

use crate::bounds::fmt_num;
use crate::model::ToolModel;
use crate::registration::tracking::{CameraNoise, StereoRig, WorkingVolume};
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::sensors::optical::{MarkerNoise, OpticalTracker};
use crate::sensors::{SensorKind, SensorModel};
use crate::sources::patient::{PatientModel, Role};

use super::{Cadence, Timing, timing};
use crate::scene::check::Checker;
use crate::scene::compile_room::pick_structures;

/// `[[tracker]]` entries → optical sensors.
pub(in crate::scene) fn compile_trackers(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    patient: Option<&PatientModel>,
    tools: &[ToolModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    let mut out = Vec::new();
    for (i, t) in &file.tracker {
        let tp = KeyPath::root().key("tracker").index(*i);
        c.id(tp.key("id"), &t.id, ids);
        let world_from_camera = c.pose(tp.key("pose"), &t.pose);
        let timing = timing(
            c,
            &tp,
            &Timing {
                cadence: Cadence::Rate {
                    rate_hz: t.rate_hz,
                    max_hz: 4000.0,
                },
                latency_ms: t.latency_ms,
                max_latency_ms: 1e4,
                dropout: Some((t.dropout_probability, t.dropout_mean_samples)),
            },
            physics_hz,
            f64::INFINITY,
        );
        let mut ok = timing.is_some();
        ok &= c.positive_max(tp.key("baseline_m"), t.baseline_m, 10.0, "m");
        ok &= c.positive_max(tp.key("convergence_m"), t.convergence_m, 100.0, "m");
        let depths_ok = c.positive_max(tp.key("near_m"), t.near_m, 100.0, "m")
            & c.positive_max(tp.key("far_m"), t.far_m, 100.0, "m");
        ok &= depths_ok;
        if depths_ok && t.far_m <= t.near_m {
            c.problems.push(Problem::num(
                tp.key("far_m"),
                t.far_m,
                format!("must be beyond near_m = {}", fmt_num(t.near_m)),
            ));
            ok = false;
        }
        ok &= c.positive_max(tp.key("half_angle_deg"), t.half_angle_deg, 89.0, "deg");
        ok &= c.non_negative_max(tp.key("noise_lateral_mm"), t.noise_lateral_mm, 100.0, "mm");
        ok &= c.non_negative_max(tp.key("noise_depth_mm"), t.noise_depth_mm, 100.0, "mm");
        ok &= c.positive_max(tp.key("facing_max_deg"), t.facing_max_deg, 180.0, "deg");
        let markers = pick_structures(
            c,
            tp.key("markers"),
            patient,
            file.patient.is_some() || file.patient_rejected,
            Role::SkinMarker,
            t.markers.as_ref(),
        );
        let tool_ids = super::pick_tools(
            c,
            tp.key("tools"),
            tools,
            t.tools.as_ref(),
            rejected,
            |tool| {
                (tool.markers_in_tool.len() < 3)
                    .then_some("has no markers an optical tracker could see")
            },
        );
        let camera_ok = c.positive_max(tp.key("focal_px"), t.focal_px, 1e6, "px")
            & c.positive_max(tp.key("image_px"), t.image_px, 1e6, "px");
        if let Some(px) = t.pixel_noise_px {
            ok &= c.non_negative_max(tp.key("pixel_noise_px"), px, 1e3, "px");
            if t.noise_model != crate::scene::schema::NoiseModelSpec::Pixel {
                c.problems.push(Problem::missing(
                    tp.key("pixel_noise_px"),
                    "applies only with noise_model = \"pixel\"",
                ));
                ok = false;
            }
        }
        if !(ok && camera_ok) {
            rejected.push(t.id.clone());
            continue;
        }
        let rig = StereoRig::new(t.baseline_m, t.convergence_m, t.focal_px, [t.image_px; 2]);
        let camera_noise = CameraNoise {
            sigma_lateral: t.noise_lateral_mm * 1e-3,
            sigma_depth: t.noise_depth_mm * 1e-3,
        };
        let noise = match t.noise_model {
            crate::scene::schema::NoiseModelSpec::CameraFrame => {
                MarkerNoise::CameraFrame(camera_noise)
            }
            crate::scene::schema::NoiseModelSpec::Pixel => {
                let at = Point3::new(0.0, 0.0, t.convergence_m);
                let sigma_px = match t.pixel_noise_px {
                    Some(px) => px,
                    None => {
                        match rig.pixel_sigma_for_rms(&at, camera_noise.rms()) {
                            Ok(px) => px,
                            Err(e) => {
                                c.problems.push(Problem::missing(
                                tp.key("convergence_m"),
                                format!("the cameras cannot triangulate their convergence point: {e}"),
                            ));
                                continue;
                            }
                        }
                    }
                };
                MarkerNoise::Pixel { rig, sigma_px }
            }
        };
        let Some(timing) = timing else {
            continue;
        };
        out.push(timing.sensor(
            t.id.clone(),
            SensorKind::Optical(Box::new(OpticalTracker {
                world_from_camera,
                eyes: rig.cameras.map(|cam| cam.centre()),
                volume: WorkingVolume {
                    near: t.near_m,
                    far: t.far_m,
                    half_angle_rad: t.half_angle_deg.to_radians(),
                },
                noise,
                facing_max_rad: t.facing_max_deg.to_radians(),
                markers,
                tools: tool_ids,
            })),
        ));
    }
    out
}
