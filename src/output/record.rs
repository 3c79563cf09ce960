//! Rerun recordings (`--record out.rrd`), written headless.
//!
//! Entity tree (shared/design.md §6): `world` (Z-up view coordinates), `world/floor`,
//! `world/robots/<id>/<link>` (pose per record tick) with its collision shapes as static
//! children `collision_<k>`, `world/robots/<id>/flange_path` (line strip), `world/bodies/<id>`
//! (pose; static bodies once) with child `shape`, `metrics/…` time series, and `events`
//! (text log). Timelines `sim_time` (s) and `step` (tick). Samples are buffered during the
//! run and sent as columns at the end, so recording costs the loop little; a run without
//! `--record` builds no recorder at all.

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial3DView, Tabs, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{RecordingStream, TimeColumn};

use crate::engine::Observation;
use crate::ids::{BodyId, RobotId};
use crate::model::{BodyKind, Model, TaskKind};
use crate::output::probes::{Probes, Simulated};
use crate::output::rerun_convert::log_static_pose;
use crate::sim::shape::{PlacedShape, Shape};

/// The recording could not be created or written.
#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordError {
    /// The .rrd path.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

#[derive(Default)]
struct PoseTrack {
    entity: String,
    translations: Vec<[f32; 3]>,
    rotations_xyzw: Vec<[f32; 4]>,
}

impl PoseTrack {
    fn clear(&mut self) {
        self.translations.clear();
        self.rotations_xyzw.clear();
    }

    fn push(&mut self, p: &Isometry3<f64>) {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        self.translations.push([t.x as f32, t.y as f32, t.z as f32]);
        self.rotations_xyzw
            .push([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
    }
}

/// A buffered beam axis: (sample index, source, detector).
/// A beam axis at one sample: (sample index, source, end, colour).
type BeamSample = (usize, [f32; 3], [f32; 3], [u8; 4]);

/// A LINAC beam's colours: on, and off (dimmed).
const BEAM_ON_COLOR: [u8; 4] = [255, 70, 40, 255];
const BEAM_OFF_COLOR: [u8; 4] = [140, 140, 150, 110];

struct Series {
    entity: String,
    /// Values per sample.
    width: usize,
    values: Vec<f64>,
}

/// Half the drawn beam length (m): source and detector of the shipped C-arm are 0.5 m from O5.
const BEAM_HALF_LENGTH_M: f64 = 0.5;

/// The drawn length of a LINAC beam from its source (m): past the target at the usual
/// source-axis distances.
const LINAC_BEAM_LENGTH_M: f64 = 1.2;

/// Samples buffered before they are handed to rerun: rerun encodes and writes on its own
/// threads, so handing over a few seconds at a time lets that work overlap the simulation
/// (on a 2-core machine) instead of piling up at the end.
const SAMPLES_PER_CHUNK: usize = 250;

/// Buffers a run's samples and writes them to an `.rrd` file.
pub struct Recorder {
    rec: RecordingStream,
    path: PathBuf,
    /// The file being written, renamed onto `path` when the recording is complete.
    file: crate::files::PendingFile,
    steps: Vec<i64>,
    times_s: Vec<f64>,
    links: Vec<Vec<(usize, PoseTrack)>>,
    bodies: Vec<Option<PoseTrack>>,
    flange_paths: Vec<Vec<[f32; 3]>>,
    /// The probes' scalar series, in the probes' order.
    series: Vec<Series>,
    /// Scratch for one sample of every series.
    values: Vec<f64>,
    /// Per robot: the tool path (Cartesian tasks).
    tool_paths: Vec<Vec<[f32; 3]>>,
    /// Per robot: buffered beam axes (source, detector) with their sample index (aim tasks).
    beams: Vec<Vec<BeamSample>>,
    /// `world/robots/<id>` per robot.
    robot_entities: Vec<String>,
    /// The sensed room (markers, sight lines, x-ray rays), logged per sample.
    room: crate::output::record_room::RoomLog,
}

const ROBOT_COLOR: [u8; 4] = [230, 140, 40, 255];
/// The length of a needle's tool drawn at its tip (m).
const NEEDLE_WINDOW_M: f64 = 0.01;
const STATIC_COLOR: [u8; 4] = [150, 150, 160, 255];
const KINEMATIC_COLOR: [u8; 4] = [200, 60, 60, 255];
/// Metal that distorts a magnetic tracker: bluish steel.
const METAL_COLOR: [u8; 4] = [120, 150, 190, 255];
const DYNAMIC_COLOR: [u8; 4] = [60, 120, 210, 255];

/// A patient structure's colour by role: translucent skin, white bone, pink lungs, a red
/// tumour, a grey couch.
fn patient_color(model: &Model, structure: usize) -> [u8; 4] {
    use crate::sources::patient::Role;
    match model
        .patient
        .as_ref()
        .and_then(|p| p.structures.get(structure))
        .map(|s| s.role)
    {
        Some(Role::Skin) => [235, 190, 170, 70],
        Some(Role::Bone) => [240, 240, 230, 255],
        Some(Role::Organ) => [240, 140, 160, 150],
        Some(Role::Target) => [220, 30, 30, 255],
        Some(Role::Couch) => [110, 110, 120, 255],
        _ => [235, 190, 170, 140],
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn blueprint(model: &Model, probes: &Probes) -> Blueprint {
    // One panel per kind of probe series in the scene (task errors, contacts). A
    // motion-compensated beam's target and error plots lead, full height; the rest then
    // share one tab container.
    let (lead, rest): (Vec<_>, Vec<_>) = probes
        .panels()
        .into_iter()
        .partition(|(_, origin)| origin.starts_with("metrics/motion"));
    let view = |(title, origin): (&str, &str)| -> ContainerLike {
        TimeSeriesView::new(title).with_origin(origin).into()
    };
    let joints: Vec<ContainerLike> = model
        .robots
        .iter()
        .map(|r| {
            TimeSeriesView::new(format!("{} joints (rad)", r.id))
                .with_origin(format!("metrics/joints/{}", r.id))
                .into()
        })
        .collect();
    let mut plots: Vec<ContainerLike>;
    if lead.is_empty() {
        plots = rest.into_iter().map(view).collect();
        if !joints.is_empty() {
            plots.push(Tabs::new(joints).into());
        }
    } else {
        plots = lead.into_iter().map(view).collect();
        let mut tabs: Vec<ContainerLike> = rest.into_iter().map(view).collect();
        tabs.extend(joints);
        if !tabs.is_empty() {
            plots.push(Tabs::new(tabs).into());
        }
    }
    let room: ContainerLike = Spatial3DView::new("Operating room")
        .with_origin("world")
        .into();
    // The x-ray images under the room, a 2-D view each.
    let images: Vec<ContainerLike> = crate::output::record_room::image_views(model)
        .into_iter()
        .map(|(title, origin)| {
            rerun::blueprint::Spatial2DView::new(title)
                .with_origin(origin)
                .into()
        })
        .collect();
    // Navigation scenes: a close-up of the tracked tools beside the room (the view frames
    // what it shows, and the tools are small in a room seen whole).
    let room = match close_up(model) {
        Some(close) => Horizontal::new([room, close]).into(),
        None => room,
    };
    let room = if images.is_empty() {
        room
    } else {
        Vertical::new([room, Horizontal::new(images).into()])
            .with_row_shares([1.0, 1.0])
            .into()
    };
    Blueprint::new(Horizontal::new([room, Vertical::new(plots).into()]))
        // A finished run opens at its end (every image and plot complete); play replays it.
        .with_time_panel(
            TimePanel::new()
                .with_timeline("sim_time")
                .with_play_state(rerun::blueprint::components::PlayState::Following),
        )
}

/// A 3-D view of the tools' carriers, the calibrations' results and what the trackers
/// measured, for scenes that calibrate a tool or follow one with a magnetic tracker.
fn close_up(model: &Model) -> Option<ContainerLike> {
    // Registered on DRRs: the body with its CT, where the registration puts the CT, and the
    // arms that act on it (the x-ray sources, metres away, would make it small in the room).
    let drr_bodies: Vec<String> = model
        .tasks
        .iter()
        .flat_map(|t| &t.correctors)
        .filter_map(|c| match c {
            crate::control::stack::CorrectorKind::DrrRegistration(d) => Some(format!(
                "+ world/bodies/{}/**",
                model.bodies[d.on.index()].id
            )),
            _ => None,
        })
        .collect();
    // Stereotaxy: the head with its frame, the slices' squares and the needle mechanism.
    let framed: Vec<String> = model
        .tasks
        .iter()
        .flat_map(|t| &t.correctors)
        .filter_map(|c| match c {
            crate::control::stack::CorrectorKind::FrameRegistration(f) => Some(format!(
                "+ world/bodies/{}/**",
                model.bodies[f.body.index()].id
            )),
            _ => None,
        })
        .collect();
    // A virtual wall: the bone with its planned cut and the removed voxels, and the bur.
    let walls: Vec<String> = model
        .tasks
        .iter()
        .filter_map(|t| match &t.kind {
            TaskKind::VirtualWall(w) => model.bodies.get(w.bone.index()).map(|b| b.id.clone()),
            _ => None,
        })
        .collect();
    if !walls.is_empty() {
        let mut contents: Vec<String> = walls
            .iter()
            .flat_map(|b| {
                [
                    format!("+ world/bodies/{b}/planned_cut"),
                    format!("+ world/bodies/{b}/removed/**"),
                ]
            })
            .collect();
        for t in &model.tasks {
            if let TaskKind::VirtualWall(_) = t.kind {
                let r = &model.robots[t.device.index()];
                let flange = &r.description.tree.links[r.description.flange];
                contents.push(format!("+ world/robots/{}/{flange}/tip", r.id));
            }
        }
        return Some(
            Spatial3DView::new("Pocket: planned (green), removed (yellow), bur")
                .with_origin("world")
                .with_contents(contents)
                .into(),
        );
    }
    // A replicator: its tool's trail against its commands, and the target it rides.
    let replicators: Vec<&str> = model
        .tasks
        .iter()
        .filter(|t| matches!(t.kind, TaskKind::Replication(_)))
        .map(|t| t.id.as_str())
        .collect();
    if !replicators.is_empty() {
        let mut contents: Vec<String> = replicators
            .iter()
            .map(|id| format!("+ world/replication/{id}/**"))
            .collect();
        if let Some(p) = &model.patient {
            contents.extend(
                p.of_role(crate::sources::patient::Role::Target)
                    .filter_map(|i| p.structures[i].body)
                    .filter_map(|b| model.bodies.get(b.index()))
                    .map(|b| format!("+ world/bodies/{}/**", b.id)),
            );
        }
        return Some(
            Spatial3DView::new("Replicator tool: its last 2 s (orange), commanded (blue)")
                .with_origin("world")
                .with_contents(contents)
                .into(),
        );
    }
    if !framed.is_empty() {
        let mut contents = framed;
        contents.push("+ world/imagers/**".into());
        contents.push("+ world/robots/**".into());
        contents.push("+ world/targets/**".into());
        return Some(
            Spatial3DView::new("Stereotaxic frame")
                .with_origin("world")
                .with_contents(contents)
                .into(),
        );
    }
    if !drr_bodies.is_empty() {
        let mut contents = drr_bodies;
        contents.push("+ world/registration/**".into());
        contents.push("+ world/robots/**".into());
        return Some(
            Spatial3DView::new("Registered CT")
                .with_origin("world")
                .with_contents(contents)
                .into(),
        );
    }
    let navigated = !model.stages.is_empty()
        || model
            .sensors
            .iter()
            .any(|s| matches!(s.kind, crate::sensors::SensorKind::Magnetic(_)));
    if !navigated || model.tools.is_empty() {
        return None;
    }
    let mut contents: Vec<String> = model
        .tools
        .iter()
        .map(|t| {
            let e = crate::output::record_room::tool_entity(model, t);
            let carrier = e.split("/tools/").next().unwrap_or(&e).to_string();
            format!("+ {carrier}/**")
        })
        .collect();
    contents.extend(
        model
            .bodies
            .iter()
            .filter(|b| b.metal.is_some())
            .map(|b| format!("+ world/bodies/{}/**", b.id)),
    );
    contents.push("+ world/calibrations/**".into());
    contents.push("+ world/registration/**".into());
    contents.push("+ world/trackers/*/measured".into());
    Some(
        Spatial3DView::new("Tracked tools")
            .with_origin("world")
            .with_contents(contents)
            .into(),
    )
}

/// The most points of a body's CT surface drawn.
const CT_POINTS_DRAWN: usize = 8000;

pub(crate) fn log_shape(
    rec: &RecordingStream,
    entity: &str,
    ps: &PlacedShape,
    color: [u8; 4],
) -> rerun::RecordingStreamResult<()> {
    log_static_pose(rec, entity, &ps.body_from_shape)?;
    match ps.shape {
        Shape::Box { half_extents_m: h } => rec.log_static(
            entity,
            &rerun::Boxes3D::from_half_sizes([[h[0] as f32, h[1] as f32, h[2] as f32]])
                .with_colors([color])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Sphere { radius_m } => rec.log_static(
            entity,
            &rerun::Ellipsoids3D::from_radii([radius_m as f32])
                .with_colors([color])
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Capsule {
            half_length_m,
            radius_m,
        } => rec.log_static(
            entity,
            &rerun::Capsules3D::from_lengths_and_radii(
                [2.0 * half_length_m as f32],
                [radius_m as f32],
            )
            .with_translations([[0.0, 0.0, -(half_length_m as f32)]])
            .with_colors([color])
            .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Cylinder {
            half_length_m,
            radius_m,
        } => rec.log_static(
            entity,
            &rerun::Cylinders3D::from_lengths_and_radii(
                [2.0 * half_length_m as f32],
                [radius_m as f32],
            )
            .with_colors([color])
            .with_fill_mode(rerun::FillMode::Solid),
        ),
    }
}

impl Recorder {
    /// Opens `path` and logs the static parts: view coordinates, blueprint, geometry.
    pub fn create(model: &Model, probes: &Probes, path: &Path) -> Result<Self, RecordError> {
        let file = crate::files::PendingFile::new(path, ".rrd");
        let rec = rerun::RecordingStreamBuilder::new("medrob")
            .recording_name(format!("{} (seed {})", model.name, model.seed))
            .recording_id(format!(
                "{}-{:016x}-seed{}",
                model.name.replace(' ', "_"),
                model.scene_hash,
                model.seed
            ))
            // An explicit recording id turns the properties chunk off, and with it the name
            // the viewer lists (it showed "<unknown>").
            .send_properties(true)
            .with_blueprint(blueprint(model, probes))
            // Chunks go to the file writer as they come (its thread encodes them on the other
            // core while the run goes on). The file ends with rerun's footer and manifest
            // (the per-chunk index `rerun rrd verify`, random access and the lazy store
            // need), written when the stream closes.
            .batcher_config(rerun::log::ChunkBatcherConfig::LOW_LATENCY)
            .set_sinks((rerun::sink::FileSink::with_options(
                file.path(),
                rerun::sink::FileSinkOptions { write_footer: true },
            )
            .map_err(|e| err(path, e))?,))
            .map_err(|e| err(path, e))?;
        rec.set_log_time_enabled(false);
        let e = |x| err(path, x);
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(e)?;
        if model.floor {
            let floor = PlacedShape {
                body_from_shape: Isometry3::translation(0.0, 0.0, -0.005),
                shape: Shape::Box {
                    half_extents_m: [2.5, 2.5, 0.005],
                },
            };
            log_shape(&rec, "world/floor", &floor, [90, 90, 95, 255]).map_err(e)?;
        }
        crate::output::record_room::log_static(&rec, model).map_err(e)?;
        let mut links = Vec::new();
        let mut flange_paths = Vec::new();
        for r in &model.robots {
            let d = &r.description;
            let mut tracks = Vec::new();
            for (li, name) in d.tree.links.iter().enumerate() {
                let entity = format!("world/robots/{}/{}", r.id, name);
                for (k, ps) in d.link_shapes[li].iter().enumerate() {
                    log_shape(&rec, &format!("{entity}/collision_{k}"), ps, ROBOT_COLOR)
                        .map_err(e)?;
                }
                if let Some(visuals) = d.link_visuals.get(li) {
                    for (k, ps) in visuals.iter().enumerate() {
                        log_shape(&rec, &format!("{entity}/visual_{k}"), ps, ROBOT_COLOR)
                            .map_err(e)?;
                    }
                }
                if li == d.flange
                    && let Some(i) = &r.instrument
                {
                    let ps = PlacedShape {
                        body_from_shape: i.flange_from_instrument,
                        shape: i.shape,
                    };
                    log_shape(&rec, &format!("{entity}/instrument"), &ps, METAL_COLOR)
                        .map_err(e)?;
                }
                // A bur or a probe: its tip sphere at the tool point, with a shaft to it.
                if li == d.flange
                    && let Some(eff) = r.effector
                {
                    let tip = PlacedShape {
                        body_from_shape: r.flange_from_tool,
                        shape: Shape::Sphere {
                            radius_m: eff.radius_m(),
                        },
                    };
                    log_shape(&rec, &format!("{entity}/tip"), &tip, [255, 255, 255, 255])
                        .map_err(e)?;
                    let t = r.flange_from_tool.translation.vector;
                    rec.log_static(
                        format!("{entity}/shaft"),
                        &rerun::LineStrips3D::new([[
                            [0.0f32, 0.0, 0.0],
                            [t.x as f32, t.y as f32, t.z as f32],
                        ]])
                        .with_radii([(eff.radius_m() * 0.4) as f32])
                        .with_colors([METAL_COLOR]),
                    )
                    .map_err(e)?;
                }
                tracks.push((
                    li,
                    PoseTrack {
                        entity,
                        ..PoseTrack::default()
                    },
                ));
            }
            links.push(tracks);
            flange_paths.push(Vec::new());
        }
        let mut series = Vec::new();
        for spec in probes.series(model) {
            if spec.points {
                rec.log_static(
                    spec.entity.as_str(),
                    &rerun::SeriesPoints::new()
                        .with_names(spec.names.iter().map(String::as_str))
                        .with_marker_sizes(std::iter::repeat_n(4.0f32, spec.width())),
                )
                .map_err(e)?;
            } else if !spec.names.is_empty() {
                rec.log_static(
                    spec.entity.as_str(),
                    &rerun::SeriesLines::new().with_names(spec.names.iter().map(String::as_str)),
                )
                .map_err(e)?;
            }
            series.push(Series {
                width: spec.width(),
                entity: spec.entity,
                values: Vec::new(),
            });
        }
        for task in &model.tasks {
            let r = &model.robots[task.device.index()];
            match &task.kind {
                // A plan on CT slices is drawn when its registration places it.
                TaskKind::Cartesian(_)
                    if task.correctors.iter().any(|c| {
                        matches!(
                            c,
                            crate::control::stack::CorrectorKind::FrameRegistration(_)
                        )
                    }) => {}
                TaskKind::Cartesian(plan) => {
                    let n = 400;
                    let end = plan.end_s();
                    let pts: Vec<[f32; 3]> = (0..=n)
                        .map(|k| {
                            let p = plan.pose_at(end * k as f64 / n as f64).translation.vector;
                            [p.x as f32, p.y as f32, p.z as f32]
                        })
                        .collect();
                    rec.log_static(
                        format!("world/robots/{}/tool_reference", r.id),
                        &rerun::LineStrips3D::new([pts]).with_colors([[255, 255, 255, 160]]),
                    )
                    .map_err(e)?;
                }
                TaskKind::Aim(plan) => {
                    let pts: Vec<[f32; 3]> = plan
                        .targets
                        .iter()
                        .map(|a| [a.point.x as f32, a.point.y as f32, a.point.z as f32])
                        .collect();
                    let dirs: Vec<[f32; 3]> = plan
                        .targets
                        .iter()
                        .map(|a| (a.direction.into_inner() * 0.15).map(|v| v as f32).into())
                        .collect();
                    let labels: Vec<String> =
                        (0..plan.targets.len()).map(|k| format!("aim{k}")).collect();
                    rec.log_static(
                        format!("world/targets/{}", r.id),
                        &rerun::Arrows3D::from_vectors(dirs)
                            .with_origins(pts)
                            .with_labels(labels)
                            .with_colors([[255, 60, 200, 255]]),
                    )
                    .map_err(e)?;
                }
                TaskKind::VirtualWall(plan) => {
                    // The planned cut's surface, sampled on the bone's voxel grid, in the
                    // bone's frame.
                    if let Some(bone) = model.bodies.get(plan.bone.index())
                        && let Some(voxels) = bone.removable.as_deref()
                    {
                        let pts = plan_surface(plan, voxels);
                        rec.log_static(
                            format!("world/bodies/{}/planned_cut", bone.id),
                            &rerun::Points3D::new(pts)
                                .with_radii([0.0002])
                                .with_colors([[80, 255, 120, 120]]),
                        )
                        .map_err(e)?;
                    }
                }
                TaskKind::Joint(_) | TaskKind::Console(_) | TaskKind::Replication(_) => {}
            }
        }
        let mut bodies = Vec::new();
        for b in &model.bodies {
            let entity = format!("world/bodies/{}", b.id);
            let color = match b.kind {
                _ if b.metal.is_some() => METAL_COLOR,
                BodyKind::Static => STATIC_COLOR,
                BodyKind::Kinematic(_) => KINEMATIC_COLOR,
                BodyKind::Patient { structure } => patient_color(model, structure),
                BodyKind::Dynamic { .. } => DYNAMIC_COLOR,
            };
            let shape = PlacedShape {
                body_from_shape: Isometry3::identity(),
                shape: b.shape,
            };
            // A body with a CT shows its CT's outer surface; its collider, faint, inside.
            let color = if b.ct.is_some() {
                [color[0], color[1], color[2], 50]
            } else {
                color
            };
            log_shape(&rec, &format!("{entity}/shape"), &shape, color).map_err(e)?;
            if !b.xray_spheres.is_empty() {
                // A calibration phantom's metal spheres (mm in the body's frame).
                rec.log_static(
                    format!("{entity}/xray_spheres"),
                    &rerun::Ellipsoids3D::from_centers_and_radii(
                        b.xray_spheres
                            .iter()
                            .map(|(c, _)| crate::output::rerun_convert::p32(&(c * 1e-3))),
                        b.xray_spheres.iter().map(|(_, r)| (*r * 1e-3) as f32),
                    )
                    .with_colors([METAL_COLOR])
                    .with_fill_mode(rerun::FillMode::Solid),
                )
                .map_err(e)?;
            }
            if let Some(surface) = b.ct.as_ref().and_then(|ct| ct.surface()) {
                let step = surface.points.len().div_ceil(CT_POINTS_DRAWN).max(1);
                let points: Vec<[f32; 3]> = surface
                    .points
                    .iter()
                    .step_by(step)
                    .map(crate::output::rerun_convert::p32)
                    .collect();
                rec.log_static(
                    format!("{entity}/ct_surface"),
                    &rerun::Points3D::new(points)
                        .with_radii([0.0005])
                        .with_colors([[230, 190, 160, 255]]),
                )
                .map_err(e)?;
            }
            if matches!(b.kind, BodyKind::Static) {
                log_static_pose(&rec, &entity, &b.world_from_body).map_err(e)?;
                bodies.push(None);
            } else {
                bodies.push(Some(PoseTrack {
                    entity,
                    ..PoseTrack::default()
                }));
            }
        }
        Ok(Self {
            rec,
            path: path.to_path_buf(),
            file,
            steps: Vec::new(),
            times_s: Vec::new(),
            links,
            bodies,
            flange_paths,
            series,
            values: Vec::new(),
            tool_paths: vec![Vec::new(); model.robots.len()],
            beams: vec![Vec::new(); model.robots.len()],
            room: Default::default(),
            robot_entities: model
                .robots
                .iter()
                .map(|r| format!("world/robots/{}", r.id))
                .collect(),
        })
    }

    /// Buffers one sample of the room and of the probes' series (called at the record
    /// rate), handing full buffers to rerun.
    pub fn observe(&mut self, view: &Observation<'_>, probes: &Probes) -> Result<(), RecordError> {
        let model = view.model();
        self.steps.push(view.tick() as i64);
        self.times_s.push(view.t_s());
        let sample = self.steps.len() - 1;
        for (i, r) in model.robots.iter().enumerate() {
            let robot = RobotId::from_index(i);
            let poses = view.link_poses(robot);
            for (li, track) in &mut self.links[i] {
                track.push(&poses[*li]);
            }
            let flange = poses[r.description.flange];
            let f = flange.translation.vector;
            self.flange_paths[i].push([f.x as f32, f.y as f32, f.z as f32]);
        }
        for (k, task) in model.tasks.iter().enumerate() {
            let i = task.device.index();
            let flange = view.world_from_flange(task.device);
            match task.kind {
                TaskKind::Cartesian(_) => {
                    let tool = view.world_from_tool(task.device);
                    let t = tool.translation.vector;
                    self.tool_paths[i].push([t.x as f32, t.y as f32, t.z as f32]);
                    // A LINAC's beam: along the tool's z axis, through and past the target.
                    if let Some(on) = view.beam_on(crate::ids::TaskId::from_index(k)) {
                        let at = |z: f64| {
                            let p = tool * nalgebra::Point3::new(0.0, 0.0, z);
                            [p.x as f32, p.y as f32, p.z as f32]
                        };
                        let color = if on { BEAM_ON_COLOR } else { BEAM_OFF_COLOR };
                        // A needle's tool works at its tip (a biopsy's window), not ahead.
                        let needle = model.robots[i]
                            .description
                            .analytic
                            .is_some_and(|a| a.kind.axis_only());
                        let (from, to) = if needle {
                            (at(-NEEDLE_WINDOW_M), at(0.0))
                        } else {
                            (at(0.0), at(LINAC_BEAM_LENGTH_M))
                        };
                        self.beams[i].push((sample, from, to, color));
                    }
                }
                TaskKind::Aim(_) => {
                    let at = |z: f64| {
                        let p = flange * nalgebra::Point3::new(0.0, 0.0, z);
                        [p.x as f32, p.y as f32, p.z as f32]
                    };
                    self.beams[i].push((
                        sample,
                        at(-BEAM_HALF_LENGTH_M),
                        at(BEAM_HALF_LENGTH_M),
                        [120, 220, 255, 255],
                    ));
                }
                TaskKind::VirtualWall(_) | TaskKind::Console(_) | TaskKind::Replication(_) => {
                    let tool = view.world_from_tool(task.device);
                    let t = tool.translation.vector;
                    self.tool_paths[i].push([t.x as f32, t.y as f32, t.z as f32]);
                }
                TaskKind::Joint(_) => {}
            }
        }
        for (i, track) in self.bodies.iter_mut().enumerate() {
            if let Some(t) = track {
                t.push(&view.body_pose(BodyId::from_index(i)));
            }
        }
        self.rec.set_time_sequence("step", view.tick() as i64);
        self.rec.set_duration_secs("sim_time", view.t_s());
        self.room
            .sample(&self.rec, view)
            .map_err(|x| err(&self.path, x))?;
        probes.sample_into(view, &mut self.values);
        let mut at = 0;
        for s in &mut self.series {
            let end = (at + s.width).min(self.values.len());
            s.values.extend_from_slice(&self.values[at..end]);
            at = end;
        }
        if self.steps.len() >= SAMPLES_PER_CHUNK {
            self.send_buffered()?;
        }
        Ok(())
    }

    /// Hands every buffered sample to rerun as columns and empties the buffers.
    fn send_buffered(&mut self) -> Result<(), RecordError> {
        if self.steps.is_empty() {
            return Ok(());
        }
        for (_, t) in self.links.iter().flatten() {
            self.send_track(t)?;
        }
        for t in self.bodies.iter().flatten() {
            self.send_track(t)?;
        }
        for s in &self.series {
            self.send_series(s)?;
        }
        for (beams, robot_entity) in self.beams.iter().zip(&self.robot_entities) {
            for (k, src, det, color) in beams {
                self.rec.set_time_sequence("step", self.steps[*k]);
                self.rec.set_duration_secs("sim_time", self.times_s[*k]);
                self.rec
                    .log(
                        format!("{robot_entity}/beam_axis"),
                        &rerun::LineStrips3D::new([[*src, *det]])
                            .with_colors([*color])
                            .with_radii([0.002]),
                    )
                    .map_err(|x| err(&self.path, x))?;
            }
        }
        for b in &mut self.beams {
            b.clear();
        }
        self.room
            .flush(&self.rec, &self.timelines())
            .map_err(|x| err(&self.path, x))?;
        self.steps.clear();
        self.times_s.clear();
        for (_, t) in self.links.iter_mut().flatten() {
            t.clear();
        }
        for t in self.bodies.iter_mut().flatten() {
            t.clear();
        }
        for s in &mut self.series {
            s.values.clear();
        }
        Ok(())
    }

    fn timelines(&self) -> [TimeColumn; 2] {
        [
            TimeColumn::new_sequence("step", self.steps.iter().copied()),
            TimeColumn::new_duration_secs("sim_time", self.times_s.iter().copied()),
        ]
    }

    /// Sends the buffered samples, the flange paths, the events and the final metrics, and
    /// flushes the file.
    pub fn finish(mut self, simulated: &Simulated) -> Result<(), RecordError> {
        self.send_buffered()?;
        let e = |x: rerun::RecordingStreamError| err(&self.path, x);
        for (path, robot_entity) in self.flange_paths.iter().zip(&self.robot_entities) {
            self.rec
                .log_static(
                    format!("{robot_entity}/flange_path"),
                    &rerun::LineStrips3D::new([path.clone()]).with_colors([[255, 220, 0, 255]]),
                )
                .map_err(e)?;
        }
        for (path, robot_entity) in self.tool_paths.iter().zip(&self.robot_entities) {
            if path.is_empty() {
                continue;
            }
            self.rec
                .log_static(
                    format!("{robot_entity}/tool_path"),
                    &rerun::LineStrips3D::new([path.clone()]).with_colors([[80, 255, 120, 255]]),
                )
                .map_err(e)?;
        }
        for ev in &simulated.events {
            self.rec.set_time_sequence("step", ev.tick as i64);
            self.rec.set_duration_secs("sim_time", ev.t_s);
            self.rec
                .log(
                    "events",
                    &rerun::TextLog::new(format!("{}: {}", ev.kind, ev.message))
                        .with_level(rerun::TextLogLevel::WARN),
                )
                .map_err(e)?;
        }
        let summary: Vec<String> = simulated
            .metrics
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        self.rec
            .log_static("report", &rerun::TextDocument::new(summary.join("\n")))
            .map_err(e)?;
        self.rec.flush_blocking().map_err(|x| err(&self.path, x))?;
        // Closing the stream joins the file writer, which writes the footer; only then is
        // the file complete and put in place.
        let Self {
            rec, path, file, ..
        } = self;
        drop(rec);
        file.commit().map_err(|m| err(&path, m))
    }

    fn send_track(&self, t: &PoseTrack) -> Result<(), RecordError> {
        let cols = rerun::Transform3D::default()
            .with_many_translation(t.translations.iter().copied())
            .with_many_quaternion(
                t.rotations_xyzw
                    .iter()
                    .map(|q| rerun::Quaternion::from_xyzw(*q)),
            )
            .columns_of_unit_batches()
            .map_err(|x| err(&self.path, x))?;
        self.rec
            .send_columns(t.entity.as_str(), self.timelines(), cols)
            .map_err(|x| err(&self.path, x))
    }

    fn send_series(&self, s: &Series) -> Result<(), RecordError> {
        let cols = rerun::Scalars::new(s.values.iter().copied())
            .columns(std::iter::repeat_n(s.width, s.values.len() / s.width))
            .map_err(|x| err(&self.path, x))?;
        self.rec
            .send_columns(s.entity.as_str(), self.timelines(), cols)
            .map_err(|x| err(&self.path, x))
    }
}

/// Points on the surface of a wall's planned cut (not eroded): the bone-grid voxel centres
/// within half a voxel of it, in the bone's frame (m).
fn plan_surface(
    plan: &crate::control::virtual_wall::WallPlan,
    voxels: &crate::imaging::removal::BoneVoxels,
) -> Vec<[f32; 3]> {
    let mut planned = plan.region.clone();
    planned.erosion = 0.0;
    let d = voxels.dims();
    let half = voxels.spacing() * 0.5e-3;
    let mut out = Vec::new();
    for k in 0..d[2] {
        for j in 0..d[1] {
            for i in 0..d[0] {
                let p = voxels.centre(i, j, k) * 1e-3;
                if planned.distance(&p).abs() <= half {
                    out.push([p.x as f32, p.y as f32, p.z as f32]);
                }
            }
        }
    }
    out
}
