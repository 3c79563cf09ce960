//! `[[tracker]]` sections of `kind = "magnetic"` → magnetic trackers
//! ([`crate::sensors::magnetic`]): the field generator's pose, its cubic working volume,
//! its noise, the tools it follows and the metal bodies of the room that distort it.

use crate::ids::BodyId;
use crate::model::{BodyModel, ToolModel};
use crate::registration::magnetic::MagneticField;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::sensors::magnetic::{MagneticTracker, MetalBody};
use crate::sensors::{SensorKind, SensorModel};

use super::{Cadence, Timing, timing};
use crate::scene::check::Checker;

/// Magnetic `[[tracker]]` entries → sensors.
pub(in crate::scene) fn compile_magnetic(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    tools: &[ToolModel],
    bodies: &[BodyModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    let mut out = Vec::new();
    for (i, t) in &file.magnetic {
        let tp = KeyPath::root().key("tracker").index(*i);
        c.id(tp.key("id"), &t.id, ids);
        let world_from_generator = c.pose(tp.key("pose"), &t.pose);
        let timing = timing(
            c,
            &tp,
            &Timing {
                cadence: Cadence::Rate {
                    rate_hz: t.rate_hz,
                    max_hz: 1000.0,
                },
                latency_ms: t.latency_ms,
                max_latency_ms: 1e4,
                dropout: Some((t.dropout_probability, t.dropout_mean_samples)),
            },
            physics_hz,
            f64::INFINITY,
        );
        let mut ok = c.positive_max(tp.key("volume_side_mm"), t.volume_side_mm, 1e4, "mm");
        ok &= c.non_negative_max(
            tp.key("noise_position_mm"),
            t.noise_position_mm,
            100.0,
            "mm",
        );
        ok &= c.non_negative_max(
            tp.key("noise_orientation_deg"),
            t.noise_orientation_deg,
            90.0,
            "deg",
        );
        let tool_ids = super::pick_tools(
            c,
            tp.key("tools"),
            tools,
            t.tools.as_ref(),
            rejected,
            |_| None,
        );
        let (Some(timing), true) = (timing, ok) else {
            rejected.push(t.id.clone());
            continue;
        };
        let metals = bodies
            .iter()
            .enumerate()
            .filter_map(|(k, b)| {
                b.metal.map(|m| MetalBody {
                    body: BodyId::from_index(k),
                    strength_m: m.strength_m,
                    reach_m: m.reach_m,
                })
            })
            .collect();
        out.push(timing.sensor(
            t.id.clone(),
            SensorKind::Magnetic(Box::new(MagneticTracker {
                world_from_generator,
                field: MagneticField {
                    half_side: t.volume_side_mm * 0.5e-3,
                    sigma_position: t.noise_position_mm * 1e-3,
                    sigma_orientation: t.noise_orientation_deg.to_radians(),
                },
                metals,
                tools: tool_ids,
            })),
        ));
    }
    out
}
