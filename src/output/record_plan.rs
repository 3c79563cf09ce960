//! The recording of `medrob plan` (book Fig. 6.18, 6.20): the room at the planning
//! instant, the robot at each node of the route (timeline `node`), the kept nodes, the beams
//! coloured by weight, the dose on three slices through the target with the 50/80/100 %
//! isodose lines of the prescription, and each structure's cumulative DVH as a plot against
//! dose (timeline `dose_cgy`).

use std::path::Path;

use nalgebra::Isometry3;
use rerun::RecordingStream;

use crate::model::Model;
use crate::output::record::RecordError;
use crate::output::rerun_convert::p32;
use crate::treatment::evaluate::{BIN_CGY, Slice};
use crate::treatment::planner::PlanOutcome;

type Result = rerun::RecordingStreamResult<()>;

/// Isodose lines drawn on the slices (fractions of the prescription) and their colours.
const ISODOSES: [(f64, [u8; 3]); 3] = [
    (0.5, [80, 160, 255]),
    (0.8, [80, 255, 120]),
    (1.0, [255, 255, 255]),
];

/// Writes the recording of `outcome` to `path`.
pub fn record(
    model: &Model,
    outcome: &PlanOutcome,
    path: &Path,
) -> std::result::Result<(), RecordError> {
    let err = |e: &dyn std::fmt::Display| RecordError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file = crate::files::PendingFile::new(path, ".rrd");
    let rec = rerun::RecordingStreamBuilder::new("medrob")
        .recording_name(format!("plan: {} (seed {})", model.name, model.seed))
        .send_properties(true)
        .with_blueprint(blueprint())
        .set_sinks((rerun::sink::FileSink::with_options(
            file.path(),
            rerun::sink::FileSinkOptions { write_footer: true },
        )
        .map_err(|e| err(&e))?,))
        .map_err(|e| err(&e))?;
    rec.set_log_time_enabled(false);
    log_all(&rec, model, outcome).map_err(|e| err(&e))?;
    rec.flush_blocking().map_err(|e| err(&e))?;
    drop(rec);
    file.commit().map_err(|e| err(&e))
}

/// The room close up on the patient, the plan's nodes and beams and the robot; the three
/// dose slices; every structure's DVH in one plot (against the `dose_cgy` timeline).
fn blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{
        Blueprint, Horizontal, Spatial2DView, Spatial3DView, TimePanel, TimeSeriesView, Vertical,
    };
    let room = Spatial3DView::new("Plan in the room")
        .with_origin("world")
        .with_contents([
            "+ world/bodies/**",
            "+ world/patient/**",
            "+ world/plan/**",
            "+ world/robots/**",
        ]);
    let slices = ["xy", "xz", "yz"].map(|p| {
        Spatial2DView::new(format!(
            "dose {p} (isodoses 50/80/100 % of the prescription)"
        ))
        .with_origin(format!("plan/dose/{p}"))
        .into()
    });
    let dvh = TimeSeriesView::new("DVH (% volume against dose, cGy)").with_origin("plan/dvh");
    Blueprint::new(Horizontal::new([
        room.into(),
        Vertical::new([Horizontal::new(slices).into(), dvh.into()]).into(),
    ]))
    .with_time_panel(TimePanel::new().with_timeline("dose_cgy"))
}

fn log_all(rec: &RecordingStream, model: &Model, o: &PlanOutcome) -> Result {
    rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    crate::output::record_room::log_static(rec, model)?;
    let plan = model.plan.as_ref().map(|p| p.robot).unwrap_or(0);
    let m = |p: &nalgebra::Point3<f64>| p32(&(p * 1e-3));
    rec.log_static(
        "world/plan/nodes",
        &rerun::Points3D::new(o.node_sources_mm.iter().map(m))
            .with_radii([0.003])
            .with_colors([[120, 200, 255, 200]]),
    )?;
    let top = o.beams.iter().map(|(_, w)| *w).fold(1e-12, f64::max);
    let lines: Vec<Vec<[f32; 3]>> = o
        .beams
        .iter()
        .map(|(b, _)| {
            let beyond = b.aim_mm + (b.aim_mm - b.source_mm).normalize() * 60.0;
            vec![m(&b.source_mm), m(&beyond)]
        })
        .collect();
    let colors: Vec<[u8; 4]> = o
        .beams
        .iter()
        .map(|(_, w)| {
            let f = (w / top).clamp(0.0, 1.0);
            [
                (60.0 + 195.0 * f) as u8,
                (200.0 - 150.0 * f) as u8,
                (255.0 - 200.0 * f) as u8,
                220,
            ]
        })
        .collect();
    rec.log_static(
        "world/plan/beams",
        &rerun::LineStrips3D::new(lines)
            .with_colors(colors)
            .with_radii(o.beams.iter().map(|(b, _)| (b.radius_mm * 1e-4) as f32))
            .with_labels(
                o.beams
                    .iter()
                    .map(|(b, w)| format!("{w:.0} cGy, {} mm", b.radius_mm)),
            ),
    )?;
    // The robot at each node of the route.
    if let Some(r) = model.robots.get(plan) {
        let d = &r.description;
        for (li, name) in d.tree.links.iter().enumerate() {
            for (k, ps) in d.link_shapes[li].iter().enumerate() {
                crate::output::record::log_shape(
                    rec,
                    &format!("world/robots/{}/{}/collision_{k}", r.id, name),
                    ps,
                    [200, 200, 210, 255],
                )?;
            }
        }
        let mut poses = Vec::new();
        for (k, node) in o.file.nodes.iter().enumerate() {
            rec.set_time_sequence("node", k as i64);
            if d.tree.link_poses_into(&node.q_rad, &mut poses).is_err() {
                continue;
            }
            for (li, name) in d.tree.links.iter().enumerate() {
                let p: Isometry3<f64> = r.world_from_base * poses[li];
                let (t, q) = (p.translation.vector, p.rotation.quaternion());
                rec.log(
                    format!("world/robots/{}/{}", r.id, name),
                    &rerun::Transform3D::from_translation_rotation(
                        [t.x as f32, t.y as f32, t.z as f32],
                        rerun::Quaternion::from_xyzw([
                            q.i as f32, q.j as f32, q.k as f32, q.w as f32,
                        ]),
                    ),
                )?;
            }
        }
        rec.reset_time();
    }
    for s in &o.evaluation.slices {
        log_slice(rec, s, o.evaluation.presc_cgy)?;
    }
    for st in &o.evaluation.structures {
        for (k, v) in st.dvh_pct.iter().enumerate() {
            rec.set_time_sequence("dose_cgy", (k as f64 * BIN_CGY) as i64);
            rec.log(format!("plan/dvh/{}", st.id), &rerun::Scalars::new([*v]))?;
        }
    }
    rec.reset_time();
    Ok(())
}

/// A slice as an RGB image: dose in a dark-to-hot ramp up to 1.2 × the prescription, the
/// isodose lines where a pixel's level differs from a neighbour's.
fn log_slice(rec: &RecordingStream, s: &Slice, presc: f64) -> Result {
    let [w, h] = s.size;
    let mut rgb = vec![0u8; w * h * 3];
    let level = |d: f64| ISODOSES.iter().filter(|(f, _)| d >= f * presc).count();
    for row in 0..h {
        for col in 0..w {
            let k = row * w + col;
            let d = s.dose_cgy[k];
            let f = (d / (1.2 * presc)).clamp(0.0, 1.0);
            let mut px = [
                (255.0 * f.sqrt()) as u8,
                (255.0 * f * f) as u8,
                (90.0 * (1.0 - f) * f.sqrt()) as u8,
            ];
            let l = level(d);
            let edge = [(1i64, 0i64), (0, 1)].iter().any(|(dc, dr)| {
                let (c2, r2) = (col as i64 + dc, row as i64 + dr);
                c2 < w as i64
                    && r2 < h as i64
                    && level(s.dose_cgy[r2 as usize * w + c2 as usize]) != l
            });
            if edge {
                let hi = l.max(level(s.dose_cgy[row * w + (col + 1).min(w - 1)]));
                if let Some((_, c)) = ISODOSES.get(hi.max(1) - 1) {
                    px = *c;
                }
            }
            // Rows run along the second axis upwards: the image's first row is the top.
            let out = ((h - 1 - row) * w + col) * 3;
            rgb[out..out + 3].copy_from_slice(&px);
        }
    }
    rec.log_static(
        format!("plan/dose/{}", s.plane),
        &rerun::Image::from_elements(&rgb, [w as u32, h as u32], rerun::ColorModel::RGB),
    )
}
