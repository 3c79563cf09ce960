//! `medrob nlocalizer`: a stereotaxic CT/MR slice registered to the frame by its
//! N-localizer dots (book §1.1.3, Fig. 1.14; spec registration.md §9.3), on a researcher's
//! numbers. The dots file lists each N's three dots in pixels, in the order rod 1, diagonal,
//! rod 3, one N after another (the order of the box); the box is the Leksell-like default of
//! spec §9.2 or a file of one N per row. The answer is JSON: the map M from pixels to frame
//! millimetres, each N's ratio and diagonal point, the parallel-rod check, and the frame
//! points of the targets asked.

use std::path::Path;

use nalgebra::Vector2;
use serde_json::{Value, json};

use crate::registration::nlocalizer::{NDots, NLocalizer, leksell_box, register_slice};

use super::parse_numbers;
use super::register::read_points;

/// Box files may be this large.
const MAX_BOX_FILE_BYTES: u64 = 1 << 20;

/// Parses a box file: one N per row, `rod1_x rod1_y rod3_x rod3_y z0 length` (mm), fields
/// split at commas, semicolons, tabs or spaces, `#` comments, a first row of words a header.
pub fn parse_box(text: &str) -> Result<Vec<NLocalizer>, (usize, String)> {
    let mut out = Vec::new();
    for (line, v) in crate::registration::io::numeric_rows(text, 1e4)? {
        if v.len() != 6 {
            return Err((
                line,
                format!(
                    "{} fields; an N is `rod1_x rod1_y rod3_x rod3_y z0 length` (6, mm)",
                    v.len()
                ),
            ));
        }
        if !(v[5] > 0.0) {
            return Err((line, format!("the length {} mm must be positive", v[5])));
        }
        if (v[0] - v[2]).hypot(v[1] - v[3]) < 1e-6 * v[5] {
            return Err((
                line,
                format!(
                    "rod 1 and rod 3 are at the same place ({}, {}) mm: an N needs two distinct rods (its diagonal would be vertical)",
                    v[0], v[1]
                ),
            ));
        }
        out.push(NLocalizer {
            rod1: Vector2::new(v[0], v[1]),
            rod3: Vector2::new(v[2], v[3]),
            z0: v[4],
            length: v[5],
        });
    }
    Ok(out)
}

/// A stereotaxic slice registered to the frame by its N-localizer dots (book §1.1.3):
/// the pixel → frame map, the check on the parallel rods, and the targets' frame
/// coordinates, as JSON. Exit 1 when the parallel-rod check fails (a detection error or
/// a swapped rod).
#[derive(clap::Args)]
pub struct Args {
    /// The dots in pixels (CSV or PLY, `u v`): per N, rod 1, the diagonal, rod 3, one N
    /// after another in the box's order.
    #[arg(long, value_name = "FILE")]
    dots: std::path::PathBuf,
    /// The box: one N per row, `rod1_x rod1_y rod3_x rod3_y z0 length` (mm); default
    /// the Leksell-like box of spec §9.2 (left, right, front).
    #[arg(long = "box", value_name = "FILE")]
    frame_box: Option<std::path::PathBuf>,
    /// The pixel size "su sv" (mm).
    #[arg(long, default_value = "1 1")]
    pixel_mm: String,
    /// A target's pixel "u v" in the slice (repeatable).
    #[arg(long = "target", allow_hyphen_values = true)]
    targets: Vec<String>,
    /// The parallel-rod check: each rod dot, mapped, within this of its rod (mm).
    #[arg(long, default_value_t = 0.5)]
    tolerance_mm: f64,
}

/// Runs `medrob nlocalizer`.
pub fn main(a: Args) -> std::process::ExitCode {
    super::answer::gated_answer(
        run(&NLocalizerRequest {
            dots: &a.dots,
            frame_box: a.frame_box.as_deref(),
            pixel_mm: &a.pixel_mm,
            targets: &a.targets,
            tolerance_mm: a.tolerance_mm,
        }),
        "the parallel-rod check fails: a dot is misdetected or a rod swapped",
    )
}

/// An `nlocalizer` request, as given on the command line.
#[derive(Clone, Debug)]
pub struct NLocalizerRequest<'a> {
    /// `--dots FILE` (CSV/PLY of u v pixel coordinates, three per N).
    pub dots: &'a Path,
    /// `--box FILE`, or None for the Leksell-like default.
    pub frame_box: Option<&'a Path>,
    /// `--pixel-mm "su sv"`.
    pub pixel_mm: &'a str,
    /// `--target "u v"`, any number.
    pub targets: &'a [String],
    /// `--tolerance-mm`: the parallel-rod check.
    pub tolerance_mm: f64,
}

/// Runs `nlocalizer`: the JSON answer, and whether the parallel-rod check holds.
pub fn run(req: &NLocalizerRequest<'_>) -> Result<(Value, bool), String> {
    if !(req.tolerance_mm > 0.0 && req.tolerance_mm <= 1e3) {
        return Err(format!(
            "--tolerance-mm {}: must be a positive number up to 1000",
            crate::bounds::fmt_num(req.tolerance_mm)
        ));
    }
    let px = parse_numbers("--pixel-mm", req.pixel_mm, 2, 1e3, "pixel sizes (mm)")?;
    if !px.iter().all(|p| *p > 0.0 && *p <= 1e3) {
        return Err(format!(
            "--pixel-mm \"{}\": each pixel size must be positive, up to 1000 mm",
            req.pixel_mm
        ));
    }
    let localizers = match req.frame_box {
        None => leksell_box().to_vec(),
        Some(path) => {
            let shown = path.display();
            let bytes = crate::assets::read_data_file(path, MAX_BOX_FILE_BYTES)
                .map_err(|e| format!("--box {shown}: {e}"))?;
            let text = String::from_utf8(bytes)
                .map_err(|_| format!("--box {shown}: is not UTF-8 text"))?;
            parse_box(&text).map_err(|(line, why)| format!("--box {shown}:{line}: {why}"))?
        }
    };
    let set = read_points("--dots", req.dots)?;
    if set.dim != 2 {
        return Err(format!(
            "--dots {}: {}-D points; give the dots as pixel coordinates `u v`",
            req.dots.display(),
            set.dim
        ));
    }
    if set.points.len() != 3 * localizers.len() {
        return Err(format!(
            "--dots {}: {} dots for {} N-localizers; give 3 per N (rod 1, diagonal, rod 3), in the box's order",
            req.dots.display(),
            set.points.len(),
            localizers.len()
        ));
    }
    let dots: Vec<NDots> = set
        .points
        .chunks(3)
        .map(|c| NDots {
            rod1: c[0].xy().coords,
            diagonal: c[1].xy().coords,
            rod3: c[2].xy().coords,
        })
        .collect();
    let slice = register_slice(&localizers, &dots, (px[0], px[1]), req.tolerance_mm)
        .map_err(|e| format!("--dots {}: {e}", req.dots.display()))?;
    let mut targets = Vec::new();
    for t in req.targets {
        let uv = parse_numbers("--target", t, 2, 1e6, "pixel coordinates")?;
        let f = slice.frame_point(uv[0], uv[1]);
        targets.push(json!({"pixel": [uv[0], uv[1]], "frame_mm": [f.x, f.y, f.z]}));
    }
    let m = slice.frame_from_pixel;
    Ok((
        json!({
            "frame_from_pixel": (0..3).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]).collect::<Vec<_>>(),
            "what": "frame point (mm) = M · (u, v, 1), u and v in pixels (spec §9.3)",
            "localizers": localizers.len(),
            "box": if req.frame_box.is_some() { "from the file" } else { "Leksell-like default (spec §9.2)" },
            "ratios": slice.ratios,
            "diagonal_points_mm": slice.diagonal_points.iter().map(|f| [f.x, f.y, f.z]).collect::<Vec<_>>(),
            "rod_residual_mm": slice.rod_residual_mm,
            "tolerance_mm": req.tolerance_mm,
            "consistent": slice.consistent,
            "targets": targets,
        }),
        slice.consistent,
    ))
}
