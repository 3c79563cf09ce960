//! The sensed room in the recording: the patient's markers and fiducials, each tracker's
//! body, working volume and lines of sight (green clear, red blocked), the markers it
//! measured, and each x-ray acquisition's rays from both sources to the fiducials it
//! localised. Logged per record sample, under `world/patient`, `world/trackers/<id>` and
//! `world/imagers/<id>`.

use nalgebra::Point3;
use rerun::RecordingStream;

use crate::clock::Tick;
use crate::engine::WorldView;
use crate::model::Model;
use crate::sensors::optical::{patient_markers, tool_pose};
use crate::sensors::{Reading, SensorKind};
use crate::sources::patient::Role;

type Result = rerun::RecordingStreamResult<()>;

fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

const CLEAR: [u8; 4] = [60, 220, 90, 200];
const BLOCKED: [u8; 4] = [235, 50, 40, 230];

/// The static parts: tracker bodies with their working volumes, x-ray sources and detectors.
pub fn log_static(rec: &RecordingStream, model: &Model) -> Result {
    for s in &model.sensors {
        match &s.kind {
            SensorKind::Optical(o) => {
                let e = format!("world/trackers/{}", s.id);
                crate::output::record::log_static_pose(rec, &e, &o.world_from_camera)?;
                let half = (o.eyes[1] - o.eyes[0]).norm() / 2.0 + 0.05;
                rec.log_static(
                    format!("{e}/body"),
                    &rerun::Boxes3D::from_half_sizes([[half as f32, 0.04, 0.05]])
                        .with_colors([[40, 40, 45, 255]])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?;
                let c = o.volume.corners().map(|p| p32(&p));
                let mut strips: Vec<Vec<[f32; 3]>> = vec![
                    vec![c[0], c[1], c[2], c[3], c[0]],
                    vec![c[4], c[5], c[6], c[7], c[4]],
                ];
                for k in 0..4 {
                    strips.push(vec![[0.0, 0.0, 0.0], c[k + 4]]);
                }
                rec.log_static(
                    format!("{e}/working_volume"),
                    &rerun::LineStrips3D::new(strips).with_colors([[120, 160, 255, 120]]),
                )?;
            }
            SensorKind::Xray(x) => {
                let e = format!("world/imagers/{}", s.id);
                let sources: Vec<[f32; 3]> = x.pairs.iter().map(|p| p32(&p.source)).collect();
                rec.log_static(
                    format!("{e}/sources"),
                    &rerun::Points3D::new(sources)
                        .with_radii([0.03])
                        .with_colors([[255, 200, 60, 255]]),
                )?;
                let detectors: Vec<Vec<[f32; 3]>> = x
                    .pairs
                    .iter()
                    .map(|p| {
                        let h = p.half_size_m;
                        [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
                            .iter()
                            .map(|&(u, v)| p32(&p.detector_point([u, v])))
                            .collect()
                    })
                    .collect();
                rec.log_static(
                    format!("{e}/detectors"),
                    &rerun::LineStrips3D::new(detectors).with_colors([[255, 200, 60, 255]]),
                )?;
            }
            SensorKind::Encoders(_) => {}
        }
    }
    Ok(())
}

/// What the room log remembers between samples.
#[derive(Default)]
pub struct RoomLog {
    last_xray: Vec<Option<Tick>>,
}

impl RoomLog {
    /// Logs one record sample (the caller has set the time lines).
    pub fn sample(&mut self, rec: &RecordingStream, view: &WorldView<'_>) -> Result {
        let model = view.model();
        if let Some(p) = &model.patient {
            let t = view.t_s();
            for (role, name, color, radius) in [
                (
                    Role::SkinMarker,
                    "skin_markers",
                    [240, 240, 255, 255],
                    0.006,
                ),
                (Role::Fiducial, "fiducials", [255, 215, 0, 255], 0.003),
            ] {
                let pts: Vec<[f32; 3]> =
                    p.of_role(role).map(|i| p32(&p.world_point(i, t))).collect();
                if !pts.is_empty() {
                    rec.log(
                        format!("world/patient/{name}"),
                        &rerun::Points3D::new(pts)
                            .with_radii([radius])
                            .with_colors([color]),
                    )?;
                }
            }
        }
        self.last_xray.resize(model.sensors.len(), None);
        for (k, s) in model.sensors.iter().enumerate() {
            let id = crate::ids::SensorId::from_index(k);
            match &s.kind {
                SensorKind::Optical(o) => {
                    let e = format!("world/trackers/{}", s.id);
                    let mut lines = Vec::new();
                    let mut colors = Vec::new();
                    let mut targets: Vec<(Point3<f64>, Option<crate::sim::Entity>)> =
                        patient_markers(o, view)
                            .into_iter()
                            .map(|w| (w.position, w.carrier))
                            .collect();
                    for &tool in &o.tools {
                        let (world_from_tool, carrier) = tool_pose(view, tool);
                        for m in &model.tools[tool.index()].markers_in_tool {
                            targets.push((world_from_tool * m, Some(carrier)));
                        }
                    }
                    for (p, carrier) in &targets {
                        for (eye, clear) in o.sight_lines(view, p, *carrier) {
                            lines.push(vec![p32(&eye), p32(p)]);
                            colors.push(if clear { CLEAR } else { BLOCKED });
                        }
                    }
                    rec.log(
                        format!("{e}/lines_of_sight"),
                        &rerun::LineStrips3D::new(lines).with_colors(colors),
                    )?;
                    if let Some(d) = view.delivered(id)
                        && let Reading::Optical(f) = &d.value
                    {
                        let mut pts: Vec<[f32; 3]> = f
                            .markers
                            .iter()
                            .flatten()
                            .map(|m| p32(&(o.world_from_camera * m)))
                            .collect();
                        pts.extend(
                            f.tools
                                .iter()
                                .flatten()
                                .map(|t| p32(&(o.world_from_camera * t.tip))),
                        );
                        rec.log(
                            format!("{e}/measured"),
                            &rerun::Points3D::new(pts)
                                .with_radii([0.004])
                                .with_colors([[0, 200, 255, 255]]),
                        )?;
                    }
                }
                SensorKind::Xray(x) => {
                    let Some(d) = view.delivered(id) else {
                        continue;
                    };
                    if self.last_xray[k] == Some(d.measured_at) {
                        continue;
                    }
                    self.last_xray[k] = Some(d.measured_at);
                    let Reading::Xray(shot) = &d.value else {
                        continue;
                    };
                    let mut rays = Vec::new();
                    for f in shot.fiducials.iter().flatten() {
                        for pair in &x.pairs {
                            rays.push(vec![p32(&pair.source), p32(f)]);
                        }
                    }
                    rec.log(
                        format!("world/imagers/{}/rays", s.id),
                        &rerun::LineStrips3D::new(rays).with_colors([[255, 230, 120, 160]]),
                    )?;
                }
                SensorKind::Encoders(_) => {}
            }
        }
        Ok(())
    }
}
