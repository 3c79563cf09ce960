//! `medrob register … --record FILE.rrd`: a registration as a person inspects it (spec
//! registration.md §11: every estimate logged beside what it registers). The 3-D view holds
//! the fixed points (grey), the moving points as given (orange) and as registered (green),
//! and for landmarks each residual as a red segment from the fixed landmark to its moved
//! partner; a plot holds the residual RMS per iteration (ICP, in its metric: point-to-plane
//! or point-to-point). Points keep the files' unit. A volume registration (MI) shows the
//! fixed volume and the moving one resampled on its grid before and after, on the three
//! middle slices.

use std::path::Path;

use nalgebra::Point3;
use rerun::blueprint::{Blueprint, Horizontal, Spatial3DView, TimeSeriesView};

/// What one registration shows.
pub struct RegistrationView<'a> {
    /// The recording's name (the command and the files).
    pub title: String,
    /// The fixed set.
    pub fixed: &'a [Point3<f64>],
    /// The moving set as given.
    pub before: &'a [Point3<f64>],
    /// The moving set registered.
    pub after: &'a [Point3<f64>],
    /// Landmark names when `fixed[i]` pairs with `after[i]` (None for surfaces): each
    /// residual is drawn and the fixed landmarks are labelled.
    pub names: Option<&'a [String]>,
    /// The residual RMS after each iteration, in the method's own metric (empty when there
    /// are none).
    pub rms_history: &'a [f64],
}

fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Writes `view` to `path` (checked by the caller: a file that can be created).
pub fn write(path: &Path, view: &RegistrationView<'_>) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| format!("--record {}: {e}", path.display());
    let pending = crate::files::PendingFile::new(path, ".rrd");
    let mut panels = vec![
        Spatial3DView::new("Registration")
            .with_origin("registration")
            .into(),
    ];
    if !view.rms_history.is_empty() {
        panels.push(
            TimeSeriesView::new("Residual RMS per iteration")
                .with_origin("metrics")
                .into(),
        );
    }
    let rec = rerun::RecordingStreamBuilder::new("medrob")
        .recording_name(view.title.clone())
        .send_properties(true)
        .with_blueprint(Blueprint::new(Horizontal::new(panels)))
        .save(pending.path())
        .map_err(|e| fail(&e))?;
    rec.set_log_time_enabled(false);
    let log = |entity: &str, points: &[Point3<f64>], color: [u8; 4], radius: f32| {
        rec.log_static(
            entity,
            &rerun::Points3D::new(points.iter().map(p32))
                .with_colors([color])
                .with_radii([radius]),
        )
    };
    // Point radii a small share of the set's extent, so millimetre and metre files both show.
    let extent = view
        .fixed
        .iter()
        .chain(view.before)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.coords.min()), hi.max(p.coords.max()))
        });
    // A few landmarks are drawn larger than a surface's many points.
    let share = if view.names.is_some() { 0.012 } else { 0.004 };
    let radius = if extent.1 > extent.0 {
        ((extent.1 - extent.0) * share) as f32
    } else {
        1.0
    };
    (|| -> rerun::RecordingStreamResult<()> {
        rec.log_static("registration", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        log(
            "registration/fixed",
            view.fixed,
            [170, 170, 180, 255],
            radius,
        )?;
        log(
            "registration/moving_given",
            view.before,
            [255, 150, 40, 255],
            radius,
        )?;
        log(
            "registration/moving_registered",
            view.after,
            [60, 220, 90, 255],
            radius,
        )?;
        if let Some(names) = view.names {
            rec.log_static(
                "registration/fixed",
                &rerun::Points3D::update_fields().with_labels(names.iter().map(String::as_str)),
            )?;
            let strips: Vec<Vec<[f32; 3]>> = view
                .fixed
                .iter()
                .zip(view.after)
                .map(|(a, b)| vec![p32(a), p32(b)])
                .collect();
            rec.log_static(
                "registration/residuals",
                &rerun::LineStrips3D::new(strips).with_colors([[235, 50, 40, 255]]),
            )?;
        }
        for (k, rms) in view.rms_history.iter().enumerate() {
            rec.set_time_sequence("iteration", k as i64);
            rec.log("metrics/residual_rms", &rerun::Scalars::new([*rms]))?;
        }
        Ok(())
    })()
    .map_err(|e| fail(&e))?;
    close(rec, pending, &fail)
}

/// What a volume registration shows: the fixed volume and the moving one resampled on the
/// fixed grid before and after, on the fixed grid's three middle slices.
pub struct VolumeView<'a> {
    /// The recording's name.
    pub title: String,
    /// The fixed volume.
    pub fixed: &'a crate::imaging::volume::Volume<f32>,
    /// The moving volume on the fixed grid at the start.
    pub before: &'a crate::imaging::volume::Volume<f32>,
    /// The moving volume on the fixed grid at the answer.
    pub after: &'a crate::imaging::volume::Volume<f32>,
}

/// A middle slice across `axis` (0: x, 1: y, 2: z) of `v`, as 8-bit grey over the finite
/// range of the whole volume (so slices of one volume compare).
fn middle_slice(v: &crate::imaging::volume::Volume<f32>, axis: usize) -> (Vec<u8>, [u32; 2]) {
    let [nx, ny, nz] = v.dims();
    let (lo, hi) = v.finite_range().unwrap_or((0.0, 1.0));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let grey = |x: Option<f32>| match x {
        Some(x) if x.is_finite() => ((x - lo) / span * 255.0).round().clamp(0.0, 255.0) as u8,
        _ => 0,
    };
    // Rows run down the image: the slice's second axis is flipped so up is up.
    let (w, h) = match axis {
        0 => (ny, nz),
        1 => (nx, nz),
        _ => (nx, ny),
    };
    let mut out = Vec::with_capacity(w * h);
    for row in 0..h {
        let r = h - 1 - row;
        for col in 0..w {
            out.push(grey(match axis {
                0 => v.get(nx / 2, col, r),
                1 => v.get(col, ny / 2, r),
                _ => v.get(col, r, nz / 2),
            }));
        }
    }
    (out, [w as u32, h as u32])
}

/// Writes `view` to `path`: for each middle slice (sagittal, coronal, axial) the fixed
/// slice, and the moving one before and after, each as its own 2-D view.
pub fn write_volumes(path: &Path, view: &VolumeView<'_>) -> Result<(), String> {
    use rerun::blueprint::{ContainerLike, Grid, Spatial2DView};
    let fail = |e: &dyn std::fmt::Display| format!("--record {}: {e}", path.display());
    let pending = crate::files::PendingFile::new(path, ".rrd");
    let planes = ["sagittal", "coronal", "axial"];
    let sets = ["fixed", "moving_before", "moving_after"];
    let views: Vec<ContainerLike> = planes
        .iter()
        .flat_map(|p| {
            sets.iter().map(move |s| {
                Spatial2DView::new(format!("{p}: {}", s.replace('_', " ")))
                    .with_origin(format!("slices/{p}/{s}"))
                    .into()
            })
        })
        .collect();
    let rec = rerun::RecordingStreamBuilder::new("medrob")
        .recording_name(view.title.clone())
        .send_properties(true)
        .with_blueprint(Blueprint::new(Grid::new(views).with_grid_columns(3)))
        .save(pending.path())
        .map_err(|e| fail(&e))?;
    rec.set_log_time_enabled(false);
    for (axis, plane) in planes.iter().enumerate() {
        for (set, v) in sets.iter().zip([view.fixed, view.before, view.after]) {
            let (pixels, size) = middle_slice(v, axis);
            rec.log_static(
                format!("slices/{plane}/{set}"),
                &rerun::Image::from_elements(&pixels, size, rerun::ColorModel::L),
            )
            .map_err(|e| fail(&e))?;
        }
    }
    close(rec, pending, &fail)
}

/// Flushes and closes the stream (its file writer writes the footer as it ends), then puts
/// the file in place.
fn close(
    rec: rerun::RecordingStream,
    pending: crate::files::PendingFile,
    fail: &dyn Fn(&dyn std::fmt::Display) -> String,
) -> Result<(), String> {
    rec.flush_blocking().map_err(|e| fail(&e))?;
    drop(rec);
    pending.commit().map_err(|e| fail(&e))
}
