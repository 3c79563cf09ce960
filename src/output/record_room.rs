//! The sensed room in the recording: the patient's markers and fiducials, each tracker's
//! body, working volume and lines of sight (green clear, red blocked), the markers it
//! measured, each x-ray acquisition's rays from both sources to the fiducials it
//! localised, and the pixel images of imagers that take them: each view a pinhole at its
//! source whose frustum is the beam reaching the detector, with the image on it, shown in
//! the 3-D room and in a 2-D view of its own. Logged per record sample, under
//! `world/patient`, `world/trackers/<id>` and `world/imagers/<id>` (views at
//! `world/imagers/<id>/view<k>/image`).

use std::collections::VecDeque;

use nalgebra::Point3;
use rerun::RecordingStream;

use crate::clock::Tick;
use crate::engine::Observation;
use crate::imaging::drr::Projection;
use crate::model::Model;
use crate::sensors::optical::patient_markers;
use crate::sensors::xray_image::XrayImage;
use crate::sensors::{Reading, SensorKind};
use crate::sources::patient::Role;

use crate::output::rerun_convert::p32;

type Result = rerun::RecordingStreamResult<()>;

const CLEAR: [u8; 4] = [60, 220, 90, 200];
const BEAM: [u8; 4] = [255, 200, 60, 255];

/// The views of an imager that takes pixel images, by entity (the 2-D views of the
/// blueprint): two for a stereo imager with `image`, one for a C-arm, none otherwise.
pub fn image_views(model: &Model) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for s in &model.sensors {
        let views = s.kind.capabilities().images.map_or(0, |i| i.views);
        for k in 0..views {
            out.push((
                if views > 1 {
                    format!("{} view {}", s.id, k + 1)
                } else {
                    s.id.clone()
                },
                view_entity(&s.id, k),
            ));
        }
    }
    for s in &model.sensors {
        if let SensorKind::CtSlice(ct) = &s.kind {
            for (k, z) in ct.offsets_mm.iter().enumerate() {
                out.push((
                    format!("{} slice at {} mm", s.id, crate::bounds::fmt_num(*z)),
                    format!("{}/slice{k}", ct_entity(&s.id)),
                ));
            }
        }
    }
    for task in &model.tasks {
        for c in &task.correctors {
            if let crate::control::stack::CorrectorKind::DrrRegistration(d) = c {
                let views = match &d.anchor {
                    Some(a) => a.shots,
                    None => d.prepared.inputs.views.len(),
                };
                for k in 0..views {
                    out.push((
                        format!("{} DRR view {}", task.id, k + 1),
                        format!("{}/view{k}", drr_entity(&task.id)),
                    ));
                }
            }
        }
    }
    out
}

fn view_entity(id: &str, k: usize) -> String {
    format!("world/imagers/{id}/view{k}/image")
}

/// The pinhole of a view and its pose, the source looking along the beam (rerun's camera
/// frame: x along the detector's columns, y along its rows, z from the source to the
/// detector). The image plane is drawn at the detector.
fn pinhole(proj: &Projection) -> (rerun::Transform3D, rerun::Pinhole) {
    let [cu, cv] = proj.axes;
    let forward = cu.cross(&cv);
    let m = nalgebra::Matrix3::from_columns(&[cu.into_inner(), cv.into_inner(), forward]);
    let q = nalgebra::UnitQuaternion::from_matrix(&m);
    let s = proj.source_mm.coords * 1e-3;
    let focal = proj.focal_mm();
    let [w, h] = proj.size_px;
    let pose = rerun::Transform3D::from_translation_rotation(
        [s.x as f32, s.y as f32, s.z as f32],
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    );
    // Pixel centres are at integer coordinates here, at half-integers in rerun.
    let camera = rerun::Pinhole::from_focal_length_and_resolution(
        [
            (focal / proj.pitch_mm[0]) as f32,
            (focal / proj.pitch_mm[1]) as f32,
        ],
        [w as f32, h as f32],
    )
    .with_principal_point([
        (proj.principal_px[0] + 0.5) as f32,
        (proj.principal_px[1] + 0.5) as f32,
    ])
    .with_image_plane_distance((focal * 1e-3) as f32)
    .with_color(BEAM);
    (pose, camera)
}

/// One view's image, bone and metal bright, windowed over its own range of attenuation.
fn log_view(rec: &RecordingStream, entity: &str, view: &XrayImage, fixed: bool) -> Result {
    let (pose, camera) = pinhole(&view.projection);
    let parent = entity.trim_end_matches("/image");
    if !fixed {
        rec.log(parent, &pose)?;
        rec.log(entity, &camera)?;
    }
    let img = &view.attenuation;
    let (_, hi) = img.range();
    let grey = img.to_grey(Some((0.0, hi.max(1e-6))));
    rec.log(
        entity,
        &rerun::Image::from_elements(
            &grey,
            [img.width as u32, img.height as u32],
            rerun::ColorModel::L,
        ),
    )?;
    // The calibration disk's crosses where they were detected in this image.
    if !view.disk.is_empty() {
        let p = &view.projection;
        rec.log(
            format!("{entity}/disk"),
            &rerun::Points2D::new(view.disk.iter().map(|(_, d)| {
                [
                    (d.x / p.pitch_mm[0] + p.principal_px[0]) as f32,
                    (d.y / p.pitch_mm[1] + p.principal_px[1]) as f32,
                ]
            }))
            .with_radii([1.0])
            .with_colors([[80, 220, 255, 255]]),
        )?;
    }
    Ok(())
}
const BLOCKED: [u8; 4] = [235, 50, 40, 230];

/// The static parts: tracker bodies with their working volumes, x-ray sources and detectors,
/// and the sizes and colours of the points sent per sample.
pub fn log_static(rec: &RecordingStream, model: &Model) -> Result {
    if model.patient.is_some() {
        for (name, color, radius) in [
            ("skin_markers", [240, 240, 255, 255], 0.006),
            ("fiducials", [255, 215, 0, 255], 0.003),
        ] {
            rec.log_static(
                format!("world/patient/{name}"),
                &rerun::Points3D::update_fields()
                    .with_radii([radius])
                    .with_colors([color]),
            )?;
        }
    }
    for tool in &model.tools {
        log_tool(rec, model, tool)?;
    }
    for s in &model.sensors {
        match &s.kind {
            SensorKind::Optical(o) => {
                let e = format!("world/trackers/{}", s.id);
                crate::output::rerun_convert::log_static_pose(rec, &e, &o.world_from_camera)?;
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
                    format!("{e}/measured"),
                    &rerun::Points3D::update_fields()
                        .with_radii([0.004])
                        .with_colors([[0, 200, 255, 255]]),
                )?;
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
                    &rerun::LineStrips3D::new(detectors).with_colors([BEAM]),
                )?;
                if let Some(spec) = &x.image {
                    for (k, pair) in x.pairs.iter().enumerate() {
                        let (pose, camera) = pinhole(&pair.projection(spec.size_px));
                        let entity = view_entity(&s.id, k);
                        rec.log_static(entity.trim_end_matches("/image"), &pose)?;
                        rec.log_static(entity, &camera)?;
                    }
                }
            }
            SensorKind::Magnetic(m) => {
                let e = format!("world/trackers/{}", s.id);
                crate::output::rerun_convert::log_static_pose(rec, &e, &m.world_from_generator)?;
                rec.log_static(
                    format!("{e}/body"),
                    &rerun::Boxes3D::from_half_sizes([[0.05f32, 0.05, 0.03]])
                        .with_colors([[70, 60, 50, 255]])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?;
                let h = m.field.half_side as f32;
                rec.log_static(
                    format!("{e}/working_volume"),
                    &rerun::Boxes3D::from_half_sizes([[h, h, h]])
                        .with_colors([[255, 170, 80, 120]]),
                )?;
                rec.log_static(
                    format!("{e}/measured"),
                    &rerun::Points3D::update_fields()
                        .with_radii([0.003])
                        .with_colors([[255, 140, 0, 255]]),
                )?;
            }
            SensorKind::CtSlice(ct) => {
                // Each slice's square in the room, where the scanner images.
                let e = format!("world/imagers/{}", s.id);
                crate::output::rerun_convert::log_static_pose(rec, &e, &ct.world_from_scanner)?;
                let h = (ct.size_px as f64 * ct.pixel_mm / 2.0e3) as f32;
                let strips: Vec<Vec<[f32; 3]>> = ct
                    .offsets_mm
                    .iter()
                    .map(|z| {
                        let z = (*z * 1e-3) as f32;
                        vec![[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z], [-h, -h, z]]
                    })
                    .collect();
                rec.log_static(
                    format!("{e}/slices"),
                    &rerun::LineStrips3D::new(strips).with_colors([[120, 200, 255, 200]]),
                )?;
            }
            SensorKind::CArm(_)
            | SensorKind::Encoders(_)
            | SensorKind::FrameContact(_)
            | SensorKind::ForceTorque(_) => {}
        }
    }
    // A stereotaxic frame's localizer rods ride with the body they are screwed to.
    for b in &model.bodies {
        if let Some(frame) = &b.stereotaxic_frame {
            let rods: Vec<Vec<[f32; 3]>> = frame
                .rod_parts()
                .iter()
                .map(|p| {
                    let crate::imaging::phantom::Solid::Cylinder { half_length, .. } = p.solid
                    else {
                        return Vec::new();
                    };
                    [-half_length, half_length]
                        .map(|z| {
                            let q = p.pose * nalgebra::Point3::new(0.0, 0.0, z);
                            [
                                (q.x * 1e-3) as f32,
                                (q.y * 1e-3) as f32,
                                (q.z * 1e-3) as f32,
                            ]
                        })
                        .to_vec()
                })
                .collect();
            rec.log_static(
                format!("world/bodies/{}/stereotaxic_frame", b.id),
                &rerun::LineStrips3D::new(rods)
                    .with_radii([(frame.rod_radius_mm * 1e-3) as f32])
                    .with_colors([[200, 200, 215, 255]]),
            )?;
        }
    }
    Ok(())
}

/// The slices of a CT scan as 2-D images (`ct/<id>/slice<k>`, a window from −200 HU to
/// 2000 HU: brain, bone and the rods), each with the rod dots found in it above
/// `threshold_hu` (the frame registration's).
fn log_scan(
    rec: &RecordingStream,
    id: &str,
    scan: &crate::sensors::ct_slice::CtScan,
    threshold_hu: f32,
) -> Result {
    let n = scan.size_px;
    for (k, (_, hu)) in scan.slices.iter().enumerate() {
        let grey: Vec<u8> = hu
            .iter()
            .map(|v| (((v + 200.0) / 2200.0).clamp(0.0, 1.0) * 255.0) as u8)
            .collect();
        let entity = format!("{}/slice{k}", ct_entity(id));
        rec.log(
            format!("{entity}/image"),
            &rerun::Image::from_elements(&grey, [n as u32, n as u32], rerun::ColorModel::L),
        )?;
        let dots = crate::registration::nlocalizer::find_dots(hu, n, threshold_hu, 3);
        rec.log(
            format!("{entity}/dots"),
            &rerun::Points2D::new(dots.iter().map(|d| [d.centre.x as f32, d.centre.y as f32]))
                .with_radii([3.0])
                .with_colors([[255, 80, 60, 255]]),
        )?;
    }
    Ok(())
}

fn ct_entity(id: &str) -> String {
    format!("ct/{id}")
}

/// The entity of a tool: under its carrier's (a body's, or a robot's flange link), so that it
/// moves with it.
pub fn tool_entity(model: &Model, tool: &crate::model::ToolModel) -> String {
    match tool.carrier {
        crate::room::tool::Carrier::Body(b) => {
            format!(
                "world/bodies/{}/tools/{}",
                model.bodies[b.index()].id,
                tool.id
            )
        }
        crate::room::tool::Carrier::Flange(r) => {
            let robot = &model.robots[r.index()];
            let d = &robot.description;
            let flange = d.tree.links.get(d.flange).map_or("flange", String::as_str);
            format!("world/robots/{}/{flange}/tools/{}", robot.id, tool.id)
        }
    }
}

/// A tool as it is built: its marker spheres (silver), its tip (red) and the line from the
/// markers' centre to the tip, fixed on its carrier.
fn log_tool(rec: &RecordingStream, model: &Model, tool: &crate::model::ToolModel) -> Result {
    let e = tool_entity(model, tool);
    crate::output::rerun_convert::log_static_pose(rec, &e, &tool.carrier_from_tool)?;
    if !tool.markers_in_tool.is_empty() {
        rec.log_static(
            format!("{e}/markers"),
            &rerun::Points3D::new(tool.markers_in_tool.iter().map(p32))
                .with_radii([0.0055])
                .with_colors([[225, 225, 235, 255]]),
        )?;
    }
    let centre = if tool.markers_in_tool.is_empty() {
        Point3::origin()
    } else {
        Point3::from(
            tool.markers_in_tool
                .iter()
                .map(|m| m.coords)
                .sum::<nalgebra::Vector3<f64>>()
                / tool.markers_in_tool.len() as f64,
        )
    };
    rec.log_static(
        format!("{e}/shaft"),
        &rerun::LineStrips3D::new([[p32(&centre), p32(&tool.tip_in_tool)]])
            .with_colors([[200, 200, 210, 255]]),
    )?;
    rec.log_static(
        format!("{e}/tip"),
        &rerun::Points3D::new([p32(&tool.tip_in_tool)])
            .with_radii([0.002])
            .with_colors([[255, 60, 60, 255]]),
    )?;
    Ok(())
}

/// Points of one entity, one row (of any number of points) per record sample.
#[derive(Default)]
struct PointColumn {
    entity: String,
    points: Vec<[f32; 3]>,
    lengths: Vec<usize>,
}

/// Line strips of one entity with a colour each, one row per record sample.
#[derive(Default)]
struct StripColumn {
    entity: String,
    strips: Vec<Vec<[f32; 3]>>,
    colors: Vec<[u8; 4]>,
    lengths: Vec<usize>,
}

/// The buffer of `entity` in `list`, created on first use (a handful per scene).
fn column<'a, T: Default>(
    list: &'a mut Vec<T>,
    entity: &str,
    name: fn(&T) -> &str,
    set: fn(&mut T, String),
) -> &'a mut T {
    match list.iter().position(|c| name(c) == entity) {
        Some(i) => &mut list[i],
        None => {
            let mut c = T::default();
            set(&mut c, entity.to_string());
            list.push(c);
            list.last_mut().expect("just pushed")
        }
    }
}

/// What the room log remembers between samples: the per-sample rows, buffered and sent as
/// columns with the recorder's chunks (one row per record sample, as the poses are), and
/// the x-ray acquisitions already drawn.
#[derive(Default)]
pub struct RoomLog {
    last_xray: Vec<Option<Tick>>,
    calibrations_drawn: Vec<bool>,
    /// Per task, the registration last drawn (its tick).
    registrations_drawn: Vec<Option<Tick>>,
    /// Per task, when its last drawn commanded target started (s of plan time).
    targets_drawn: Vec<Option<f64>>,
    points: Vec<PointColumn>,
    strips: Vec<StripColumn>,
    /// Per body with a removable bone: which voxels are drawn as removed, and the current
    /// chunk (its second and its points, body frame m).
    bones: Vec<Option<BoneDrawn>>,
    /// Per replication task: the tool's and the commanded positions over the last
    /// [`TRAIL_S`] (world, m), drawn as trails.
    trails: Vec<Trails>,
}

/// A replicator's tool and commanded positions, newest last (world, m).
type Trails = (VecDeque<[f32; 3]>, VecDeque<[f32; 3]>);

/// How far back a replicator's trails reach (s): one revolution of a 0.5-Hz circle.
const TRAIL_S: f64 = 2.0;

/// What the recording shows of one body's removed bone. The removed voxels are drawn in
/// chunks of one second (`…/removed/<second>`), each growing over its second: the pocket
/// grows as the time cursor moves, without every sample repeating every voxel.
#[derive(Default)]
struct BoneDrawn {
    drawn: Vec<bool>,
    chunk: Option<u64>,
    points: Vec<[f32; 3]>,
}

impl RoomLog {
    /// The voxels removed since the last sample, drawn into the current second's chunk.
    fn sample_bones(&mut self, rec: &RecordingStream, view: &Observation<'_>) -> Result {
        let model = view.model();
        self.bones.resize_with(model.bodies.len(), || None);
        for (b, body) in model.bodies.iter().enumerate() {
            let Some(voxels) = view.bone(crate::ids::BodyId::from_index(b)) else {
                continue;
            };
            let d = voxels.dims();
            let drawn = self.bones[b].get_or_insert_with(|| BoneDrawn {
                drawn: vec![false; d[0] * d[1] * d[2]],
                ..BoneDrawn::default()
            });
            let second = view.t_s().floor() as u64;
            if drawn.chunk != Some(second) {
                drawn.chunk = Some(second);
                drawn.points.clear();
            }
            let before = drawn.points.len();
            if voxels.removed_count() > drawn.drawn.iter().filter(|x| **x).count() {
                for k in 0..d[2] {
                    for j in 0..d[1] {
                        for i in 0..d[0] {
                            let idx = i + d[0] * (j + d[1] * k);
                            if !drawn.drawn[idx] && voxels.is_removed(i, j, k) {
                                drawn.drawn[idx] = true;
                                let c = voxels.centre(i, j, k) * 1e-3;
                                drawn.points.push([c.x as f32, c.y as f32, c.z as f32]);
                            }
                        }
                    }
                }
            }
            if drawn.points.len() > before {
                rec.log(
                    format!("world/bodies/{}/removed/{second:04}", body.id),
                    &rerun::Points3D::new(drawn.points.iter().copied())
                        .with_radii([(voxels.spacing() * 0.3e-3) as f32])
                        .with_colors([[255, 200, 40, 255]]),
                )?;
            }
        }
        Ok(())
    }

    fn point_column(&mut self, entity: &str) -> &mut PointColumn {
        column(
            &mut self.points,
            entity,
            |c| c.entity.as_str(),
            |c, e| c.entity = e,
        )
    }

    /// Sends the buffered rows as columns on the recorder's time lines (one entry per
    /// buffered sample) and empties the buffers.
    pub fn flush(&mut self, rec: &RecordingStream, timelines: &[rerun::TimeColumn; 2]) -> Result {
        for c in &mut self.points {
            if c.lengths.is_empty() {
                continue;
            }
            let cols = rerun::Points3D::update_fields()
                .with_positions(std::mem::take(&mut c.points))
                .columns(std::mem::take(&mut c.lengths))?;
            rec.send_columns(c.entity.as_str(), timelines.clone(), cols)?;
        }
        for c in &mut self.strips {
            if c.lengths.is_empty() {
                continue;
            }
            let lengths = std::mem::take(&mut c.lengths);
            let cols = rerun::LineStrips3D::update_fields()
                .with_strips(std::mem::take(&mut c.strips))
                .with_colors(std::mem::take(&mut c.colors))
                .columns(lengths)?;
            rec.send_columns(c.entity.as_str(), timelines.clone(), cols)?;
        }
        Ok(())
    }

    /// A replicator's tool and commanded positions over the last seconds, as two trails
    /// (`world/replication/<task>/tool`, `…/commanded`): a scaled circle is too small to
    /// see in the room, and a tool riding a heart draws the heart's loop.
    fn sample_trails(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let keep = (TRAIL_S * model.record_hz.max(1.0)).ceil() as usize + 1;
        self.trails.resize_with(model.tasks.len(), Default::default);
        for (k, t) in model.tasks.iter().enumerate() {
            let crate::control::TaskKind::Replication(_) = t.kind else {
                continue;
            };
            let tool = view.world_from_tool(t.device).translation.vector;
            let commanded = match view.task_state(crate::ids::TaskId::from_index(k)) {
                crate::control::TaskState::Replication(s) => {
                    s.last_target.map(|p| p.translation.vector)
                }
                _ => None,
            };
            let (tools, asked) = &mut self.trails[k];
            for (trail, p) in [(&mut *tools, Some(tool)), (&mut *asked, commanded)] {
                if let Some(p) = p {
                    trail.push_back(p32(&Point3::from(p)));
                }
                while trail.len() > keep {
                    trail.pop_front();
                }
            }
            for (name, trail, color) in [
                ("tool", &*tools, [255, 200, 60, 255]),
                ("commanded", &*asked, [90, 200, 255, 255]),
            ] {
                let col = column(
                    &mut self.strips,
                    &format!("world/replication/{}/{name}", t.id),
                    |c| c.entity.as_str(),
                    |c, e| c.entity = e,
                );
                let strip: Vec<[f32; 3]> = trail.iter().copied().collect();
                col.lengths.push(usize::from(!strip.is_empty()));
                if !strip.is_empty() {
                    col.strips.push(strip);
                    col.colors.push(color);
                }
            }
        }
    }

    /// Logs one record sample (the caller has set the time lines).
    pub fn sample(&mut self, rec: &RecordingStream, view: &Observation<'_>) -> Result {
        self.sample_bones(rec, view)?;
        self.sample_trails(view);
        let model = view.model();
        if let Some(p) = &model.patient {
            let t = view.t_s();
            for (role, name) in [
                (Role::SkinMarker, "skin_markers"),
                (Role::Fiducial, "fiducials"),
            ] {
                let col = self.point_column(&format!("world/patient/{name}"));
                let before = col.points.len();
                col.points
                    .extend(p.of_role(role).map(|i| p32(&p.world_point(i, t))));
                col.lengths.push(col.points.len() - before);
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
                        let (world_from_tool, carrier) = view.tool_pose(tool);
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
                    let col = column(
                        &mut self.strips,
                        &format!("{e}/lines_of_sight"),
                        |c| c.entity.as_str(),
                        |c, e| c.entity = e,
                    );
                    col.lengths.push(lines.len());
                    col.strips.extend(lines);
                    col.colors.extend(colors);
                    let col = self.point_column(&format!("{e}/measured"));
                    let before = col.points.len();
                    if let Some(d) = view.delivered(id)
                        && let Reading::Tracked(f) = &d.value
                    {
                        col.points.extend(
                            f.markers
                                .iter()
                                .flatten()
                                .map(|m| p32(&(o.world_from_camera * m))),
                        );
                        col.points.extend(
                            f.tools
                                .iter()
                                .flatten()
                                .map(|t| p32(&(o.world_from_camera * t.tip))),
                        );
                    }
                    col.lengths.push(col.points.len() - before);
                }
                SensorKind::Xray(_) | SensorKind::CArm(_) => {
                    // Each acquisition is drawn once, when it is delivered.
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
                    let fixed_views = match &s.kind {
                        SensorKind::Xray(x) => {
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
                            true
                        }
                        // A C-arm's views move with it.
                        _ => false,
                    };
                    for (v, image) in shot.images.iter().enumerate() {
                        log_view(rec, &view_entity(&s.id, v), image, fixed_views)?;
                    }
                }
                SensorKind::Magnetic(m) => {
                    let col = self.point_column(&format!("world/trackers/{}/measured", s.id));
                    let before = col.points.len();
                    if let Some(d) = view.delivered(id)
                        && let Reading::Tracked(f) = &d.value
                    {
                        col.points.extend(
                            f.tools
                                .iter()
                                .flatten()
                                .map(|t| p32(&(m.world_from_generator * t.tip))),
                        );
                    }
                    col.lengths.push(col.points.len() - before);
                }
                SensorKind::CtSlice(_) => {
                    let Some(d) = view.delivered(id) else {
                        continue;
                    };
                    if self.last_xray[k] == Some(d.measured_at) {
                        continue;
                    }
                    self.last_xray[k] = Some(d.measured_at);
                    if let Reading::CtScan(scan) = &d.value {
                        // The dots as the registration reading this scanner finds them.
                        let threshold = model
                            .tasks
                            .iter()
                            .flat_map(|t| &t.correctors)
                            .find_map(|c| match c {
                                crate::control::stack::CorrectorKind::FrameRegistration(f)
                                    if f.imager == id =>
                                {
                                    Some(f.threshold_hu)
                                }
                                _ => None,
                            })
                            .unwrap_or(1500.0);
                        log_scan(rec, &s.id, scan, threshold)?;
                    }
                }
                SensorKind::Encoders(_)
                | SensorKind::FrameContact(_)
                | SensorKind::ForceTorque(_) => {}
            }
        }
        self.calibrations_drawn.resize(model.stages.len(), false);
        for (k, stage) in model.stages.iter().enumerate() {
            if !self.calibrations_drawn[k] {
                self.calibrations_drawn[k] =
                    draw_calibration(rec, view, crate::ids::StageId::from_index(k), stage)?;
            }
        }
        self.registrations_drawn.resize(model.tasks.len(), None);
        self.targets_drawn.resize(model.tasks.len(), None);
        for (t, task) in model.tasks.iter().enumerate() {
            let id = crate::ids::TaskId::from_index(t);
            // A commanded target where the task's correction puts it when it arrives.
            if let crate::control::TaskState::Cartesian(st) = view.task_state(id)
                && let Some(transit) = &st.transit
                && self.targets_drawn[t] != Some(transit.start_s)
            {
                self.targets_drawn[t] = Some(transit.start_s);
                let at = (view.correction(id).world_from_plan * transit.to)
                    .translation
                    .vector
                    .map(|v| v as f32);
                rec.log(
                    format!(
                        "world/robots/{}/commanded_target",
                        model.robots[task.device.index()].id
                    ),
                    &rerun::Points3D::new([[at.x, at.y, at.z]])
                        .with_radii([0.002f32])
                        .with_colors([[255, 140, 0]]),
                )?;
            }
            for (c, st) in task.correctors.iter().zip(view.correctors(id)) {
                if let (
                    crate::control::stack::CorrectorKind::PointRegistration(p),
                    crate::control::stack::CorrectorState::PointRegistration(s),
                ) = (c, st)
                    && let Some(reg) = &s.registered
                    && self.registrations_drawn[t] != Some(reg.last_at)
                    && !view.correction(id).awaiting
                {
                    self.registrations_drawn[t] = Some(reg.last_at);
                    draw_registration(rec, view, &task.id, id, p, reg)?;
                }
                if let (
                    crate::control::stack::CorrectorKind::DrrRegistration(d),
                    crate::control::stack::CorrectorState::DrrRegistration(s),
                ) = (c, st)
                    && let Some(r) = s.results.last()
                    && self.registrations_drawn[t] != Some(r.measured_at)
                {
                    self.registrations_drawn[t] = Some(r.measured_at);
                    draw_drr_registration(rec, view, &task.id, d, r)?;
                }
                // A plan on CT slices has a place in the room once registered: its path
                // then, mapped by the registration (the robot's start as it was).
                if let (
                    crate::control::stack::CorrectorKind::FrameRegistration(_),
                    crate::control::stack::CorrectorState::FrameRegistration(s),
                    crate::control::TaskKind::Cartesian(plan),
                ) = (c, st, &task.kind)
                    && s.frame_from_image.is_some()
                    && let Some(at) = s.measured_at
                    && self.registrations_drawn[t] != Some(at)
                {
                    self.registrations_drawn[t] = Some(at);
                    let world_from_plan = view.correction(id).world_from_plan;
                    let n = 400;
                    let end = plan.end_s();
                    let pts: Vec<[f32; 3]> = (0..=n)
                        .map(|k| {
                            let p = plan
                                .target_at(&world_from_plan, end * k as f64 / n as f64)
                                .translation
                                .vector;
                            [p.x as f32, p.y as f32, p.z as f32]
                        })
                        .collect();
                    rec.log(
                        format!(
                            "world/robots/{}/tool_reference",
                            model.robots[task.device.index()].id
                        ),
                        &rerun::LineStrips3D::new([pts]).with_colors([[255, 255, 255, 160]]),
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// The most CT surface points drawn for a registration.
const DRAWN_SURFACE_POINTS: usize = 6000;

/// Draws a registration when it is made: the CT's surface (blue) where the registration puts
/// it in the room, and the digitised landmarks (gold) and surface points (green) mapped
/// into the room by the same transform, so they lie on that surface as far as the
/// registration is good; beside the true head, the offset is the registration's error.
fn draw_registration(
    rec: &RecordingStream,
    view: &Observation<'_>,
    task_id: &str,
    task: crate::ids::TaskId,
    p: &crate::control::point_registration::PointRegistration,
    reg: &crate::control::point_registration::Registered,
) -> Result {
    let world_from_image = view.correction(task).world_from_plan * p.world_from_image_planned;
    let e = format!("world/registration/{task_id}");
    let step = p.surface.points.len().div_ceil(DRAWN_SURFACE_POINTS).max(1);
    let ct: Vec<[f32; 3]> = p
        .surface
        .points
        .iter()
        .step_by(step)
        .map(|q| p32(&(world_from_image * q)))
        .collect();
    if !ct.is_empty() {
        rec.log(
            format!("{e}/ct_surface"),
            &rerun::Points3D::new(ct)
                .with_radii([0.0004])
                .with_colors([[90, 140, 255, 120]]),
        )?;
    }
    let image_from_reference = reg.reference_from_image.inverse();
    if let Some(d) = view.stage(p.digitiser).digitised() {
        let to_world =
            |q: &nalgebra::Point3<f64>| p32(&(world_from_image * (image_from_reference * q)));
        let landmarks: Vec<[f32; 3]> = d.landmarks_done().map(|(_, q)| to_world(&q.at)).collect();
        rec.log(
            format!("{e}/landmarks"),
            &rerun::Points3D::new(landmarks)
                .with_radii([0.002])
                .with_colors([[255, 200, 0, 255]]),
        )?;
        let surface: Vec<[f32; 3]> = d.surface.iter().map(|q| to_world(&q.at)).collect();
        rec.log(
            format!("{e}/digitised"),
            &rerun::Points3D::new(surface)
                .with_radii([0.0008])
                .with_colors([[60, 220, 90, 255]]),
        )?;
    }
    Ok(())
}

/// Draws a DRR registration when it is made: the CT's outer surface (blue) where it puts the
/// CT in the room, beside the true head (the offset is the registration's error), and the
/// DRR of each view at that pose (`drr/<task>/view<k>`), to compare with the live image the
/// imager's view shows.
fn draw_drr_registration(
    rec: &RecordingStream,
    view: &Observation<'_>,
    task_id: &str,
    d: &crate::control::drr_registration::DrrRegistration,
    r: &crate::control::drr_registration::DrrResult,
) -> Result {
    let model = view.model();
    if let Some(surface) = model.bodies[d.on.index()]
        .ct
        .as_ref()
        .and_then(|ct| ct.surface())
    {
        let step = surface.points.len().div_ceil(DRAWN_SURFACE_POINTS).max(1);
        let ct: Vec<[f32; 3]> = surface
            .points
            .iter()
            .step_by(step)
            .map(|q| p32(&(r.world_from_image * q)))
            .collect();
        rec.log(
            format!("world/registration/{task_id}/ct_surface"),
            &rerun::Points3D::new(ct)
                .with_radii([0.0006])
                .with_colors([[90, 140, 255, 120]]),
        )?;
    }
    let world_from_ct_mm = crate::math::isometry_mm(&r.world_from_image);
    let Ok((_, volume)) = d.prepared.get() else {
        return Ok(());
    };
    let drrs =
        crate::registration::drr_registration::render_views(volume, &r.views, &world_from_ct_mm);
    // A view that cannot be rendered is left out of the recording (the registration used it).
    for (k, img) in drrs.iter().flatten().enumerate() {
        let (_, hi) = img.range();
        let grey = img.to_grey(Some((0.0, hi.max(1e-6))));
        rec.log(
            format!("{}/view{k}", drr_entity(task_id)),
            &rerun::Image::from_elements(
                &grey,
                [img.width as u32, img.height as u32],
                rerun::ColorModel::L,
            ),
        )?;
    }
    Ok(())
}

/// Where a DRR registration's DRRs are logged.
fn drr_entity(task_id: &str) -> String {
    format!("drr/{task_id}")
}

/// Draws a calibration stage's result once it is solved: the pivot it found (gold) and the
/// tip of every pose it used as the solved offset puts it (a tight cloud about the pivot
/// when the calibration is good), in the room as the tracker (or the reference base, where
/// it is now) places them. Returns whether it drew.
fn draw_calibration(
    rec: &RecordingStream,
    view: &Observation<'_>,
    id: crate::ids::StageId,
    stage: &crate::navigation::StageModel,
) -> std::result::Result<bool, rerun::RecordingStreamError> {
    if let (crate::navigation::StageKind::HandEye(h), crate::navigation::StageState::HandEye(st)) =
        (&stage.kind, view.stage(id))
    {
        return draw_handeye(rec, view, &stage.id, h, st);
    }
    let (crate::navigation::StageKind::Pivot(p), crate::navigation::StageState::Pivot(st)) =
        (&stage.kind, view.stage(id))
    else {
        return Ok(true);
    };
    let Some(outcome) = &st.outcome else {
        return Ok(false);
    };
    let Ok(solved) = outcome else {
        return Ok(true);
    };
    let model = view.model();
    let sensor = &model.sensors[p.tracker.index()].kind;
    let world_from_frame = match p.reference.and_then(|r| sensor.watched_tools().get(r)) {
        Some(&reference) => view.tool_pose(reference).0,
        None => sensor.world_from_tracker().unwrap_or_default(),
    };
    let e = format!("world/calibrations/{}", stage.id);
    rec.log(
        format!("{e}/pivot"),
        &rerun::Points3D::new([p32(&(world_from_frame * solved.pivot_in_world))])
            .with_radii([0.004])
            .with_colors([[255, 200, 0, 255]]),
    )?;
    let tips: Vec<[f32; 3]> = st
        .poses
        .iter()
        .map(|pose| p32(&(world_from_frame * (pose * solved.tip_in_tool))))
        .collect();
    rec.log(
        format!("{e}/tips"),
        &rerun::Points3D::new(tips)
            .with_radii([0.0008])
            .with_colors([[255, 120, 200, 200]]),
    )?;
    Ok(true)
}

/// Draws a hand-eye calibration once solved: the tracker where each solution's Y puts it
/// from the arm's base (gold: the direct one; pink: the book's), beside the tracker the
/// scene placed, and the plate where the direct X puts it on the flange at each rest pose
/// (as A_i X). Returns whether it drew.
fn draw_handeye(
    rec: &RecordingStream,
    view: &Observation<'_>,
    id: &str,
    h: &crate::navigation::handeye::HandEyeStage,
    st: &crate::navigation::state::HandEyeState,
) -> std::result::Result<bool, rerun::RecordingStreamError> {
    if st.solved_at.is_none() {
        return Ok(false);
    }
    let Some((x, y)) = &st.robust else {
        return Ok(true);
    };
    let world_from_base = view.model().robots[h.robot.index()].world_from_base;
    let e = format!("world/calibrations/{id}");
    let origin = nalgebra::Point3::origin();
    rec.log(
        format!("{e}/tracker_direct"),
        &rerun::Points3D::new([p32(&(world_from_base * y * origin))])
            .with_radii([0.01])
            .with_colors([[255, 200, 0, 255]]),
    )?;
    if let Some((_, yb)) = &st.book {
        rec.log(
            format!("{e}/tracker_book"),
            &rerun::Points3D::new([p32(&(world_from_base * yb * origin))])
                .with_radii([0.01])
                .with_colors([[255, 120, 200, 255]]),
        )?;
    }
    let plates: Vec<[f32; 3]> = st
        .base_from_flange
        .iter()
        .map(|a| p32(&(world_from_base * a * x * origin)))
        .collect();
    rec.log(
        format!("{e}/plates"),
        &rerun::Points3D::new(plates)
            .with_radii([0.003])
            .with_colors([[255, 200, 0, 255]]),
    )?;
    Ok(true)
}
