//! `medrob register icp`: iterative closest points (book §5.2.1) of digitised points onto a
//! surface, point-to-plane or point-to-point, with the k-d tree and the spec's stop rule.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use serde_json::{Value, json};

use crate::registration::icp::{Direction, IcpOptions, Matcher, Metric, icp};
use crate::registration::point_io::{write_csv, write_ply};

use super::{parse_init, read_points, transform_json};

/// The ICP residuals a flag names.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum IcpMetric {
    /// ‖R b + t − a‖ (the book).
    PointToPoint,
    /// n·(R b + t − a).
    PointToPlane,
}

impl From<IcpMetric> for Metric {
    fn from(m: IcpMetric) -> Self {
        match m {
            IcpMetric::PointToPoint => Metric::PointToPoint,
            IcpMetric::PointToPlane => Metric::PointToPlane,
        }
    }
}

/// The flags of `register icp`.
#[derive(clap::Args)]
pub struct Args {
    /// The fixed surface (PLY with faces or normals, or CSV/PLY points).
    #[arg(long, value_name = "FILE")]
    fixed: PathBuf,
    /// The moving (digitised) points, CSV or PLY.
    #[arg(long, value_name = "FILE")]
    moving: PathBuf,
    /// The initial transform moving → fixed: "tx ty tz rz ry rx" (the translation in the
    /// point files' unit, the angles in degrees, R = Rz·Ry·Rx), a row-major 4 × 4 matrix,
    /// or the JSON of `register landmark`.
    #[arg(long, allow_hyphen_values = true)]
    init: Option<String>,
    /// The residual.
    #[arg(long, value_enum, default_value = "point-to-plane")]
    metric: IcpMetric,
    /// Keep only the closest fraction of the pairs (trimmed ICP), (0, 1].
    #[arg(long, default_value_t = 1.0)]
    trim: f64,
    /// Match each fixed point to its nearest moving point (the book's direction).
    #[arg(long)]
    book_direction: bool,
    /// The most iterations.
    #[arg(long, default_value_t = 200)]
    max_iterations: usize,
    /// Write the registered moving points here (.ply or .csv).
    #[arg(long, value_name = "FILE")]
    moved_out: Option<PathBuf>,
    /// Write the surfaces before and after, and the RMS per iteration, as a rerun
    /// recording.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
}

/// Runs `medrob register icp`.
pub fn main(a: Args) -> ExitCode {
    let outputs = crate::files::given(&[
        ("--moved-out", a.moved_out.as_deref()),
        ("--record", a.record.as_deref()),
    ]);
    if let Err(m) =
        crate::files::check_outputs(&[("--fixed", &a.fixed), ("--moving", &a.moving)], &outputs)
    {
        return super::super::answer::bad_input(m);
    }
    super::super::answer::json_answer(run_icp(&IcpRequest {
        fixed: &a.fixed,
        moving: &a.moving,
        init: a.init.as_deref(),
        metric: a.metric.into(),
        trim: a.trim,
        book_direction: a.book_direction,
        max_iterations: a.max_iterations,
        moved_out: a.moved_out.as_deref(),
        record: a.record.as_deref(),
    }))
}

/// An `icp` request.
#[derive(Clone, Debug)]
pub struct IcpRequest<'a> {
    /// `--fixed` (the surface: PLY or CSV, with normals if it has them).
    pub fixed: &'a Path,
    /// `--moving` (the digitised points).
    pub moving: &'a Path,
    /// `--init`.
    pub init: Option<&'a str>,
    /// `--metric`.
    pub metric: Metric,
    /// `--trim`.
    pub trim: f64,
    /// `--book-direction`: for each fixed point, the nearest moving one.
    pub book_direction: bool,
    /// `--max-iterations`.
    pub max_iterations: usize,
    /// `--moved-out`: the moving set after registration (.ply or .csv).
    pub moved_out: Option<&'a Path>,
    /// `--record`: the registration as a rerun recording.
    pub record: Option<&'a Path>,
}

/// `medrob register icp`.
pub fn run_icp(req: &IcpRequest<'_>) -> Result<Value, String> {
    let init = match req.init {
        Some(s) => parse_init(s)?,
        None => Isometry3::identity(),
    };
    let fixed = read_points("--fixed", req.fixed)?;
    let moving = read_points("--moving", req.moving)?;
    let opts = IcpOptions {
        metric: req.metric,
        direction: if req.book_direction {
            Direction::FixedToFloating
        } else {
            Direction::FloatingToFixed
        },
        trim: req.trim,
        max_iterations: req.max_iterations,
        matcher: Matcher::KdTree,
        ..IcpOptions::default()
    };
    let start = Instant::now();
    let res = icp(
        &fixed.points,
        fixed.normals.as_deref(),
        &moving.points,
        &init,
        &opts,
    )
    .map_err(|e| format!("icp: {e}"))?;
    let secs = start.elapsed().as_secs_f64();
    let moved: Vec<Point3<f64>> = moving
        .points
        .iter()
        .map(|p| res.rotation * p + res.translation)
        .collect();
    if let Some(path) = req.record {
        super::record::write(
            path,
            &super::record::RegistrationView {
                title: format!(
                    "register icp {} ← {}",
                    req.fixed.display(),
                    req.moving.display()
                ),
                fixed: &fixed.points,
                before: &moving.points,
                after: &moved,
                names: None,
                rms_history: &res.history,
            },
        )?;
    }
    if let Some(out) = req.moved_out {
        let text = if out
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ply"))
        {
            write_ply(&moved, None)
        } else {
            write_csv(&moved)
        };
        crate::files::write(out, text).map_err(|e| format!("--moved-out {e}"))?;
    }
    Ok(json!({
        "metric": req.metric,
        "direction": opts.direction,
        "fixed_points": fixed.points.len(),
        "moving_points": moving.points.len(),
        "fixed_normals": if fixed.normals.is_some() { "from the file" } else if req.metric == Metric::PointToPlane { "PCA of 12 neighbours" } else { "unused" },
        "transform": transform_json(&res.rotation, &res.translation),
        "rms": res.rms,
        "plane_rms": res.plane_rms,
        "iterations": res.iterations,
        "stop": res.stop,
        "pairs": res.pairs,
        "rms_history": res.history,
        "seconds": secs,
    }))
}
