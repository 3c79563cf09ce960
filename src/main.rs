//! The `medrob` command line. Exit codes: 0 all expectations met, 1 an expectation failed
//! (or the run stopped early), 2 bad input (scene, flags, assets).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::{Parser, Subcommand};

use medrob::model::Model;
use medrob::run::{RunOptions, run};
use medrob::scene;

#[derive(Parser)]
#[command(
    name = "medrob",
    version,
    about = "Physics-simulated surgical robotics testbed: run scene files headless, check expectations, record to rerun"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene: print a summary, check its expectations (exit 0/1), optionally record.
    Run {
        /// The scene file (TOML), or `shipped:NAME` for a shipped scene (`medrob list`).
        scene: PathBuf,
        /// Write a rerun recording (.rrd) here.
        #[arg(long, value_name = "FILE")]
        record: Option<PathBuf>,
        /// Write the JSON report here.
        #[arg(long, value_name = "FILE")]
        report: Option<PathBuf>,
        /// Override a scene value, e.g. --set scene.seed=8 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress bar and no summary (the exit code and --report still tell).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Check a scene without running it.
    Validate {
        /// The scene file (TOML), or `shipped:NAME` for a shipped scene.
        scene: PathBuf,
        /// Override a scene value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the effective scene (after --set) too.
        #[arg(long)]
        print_resolved: bool,
    },
    /// List the shipped scenes and robot models (carried in the binary), or the scenes and
    /// URDFs of folders.
    List {
        /// A folder of scenes to list instead of the shipped ones.
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// A folder of robot models to list instead of the shipped ones.
        #[arg(long)]
        robots: Option<PathBuf>,
    },
    /// Forward and inverse kinematics of a robot, as JSON.
    Kin {
        #[command(subcommand)]
        which: KinCommand,
    },
    /// Run a motion predictor (book ch. 8) on a trace: the predicted series as CSV, the
    /// measures (RMS, relative RMS, max error, jitter) as JSON.
    Predict {
        /// The trace: CSV of time (s) plus 1–3 axes, equidistant samples.
        #[arg(long, value_name = "FILE")]
        trace: PathBuf,
        /// The predictor.
        #[arg(long, value_enum, default_value = "wlms")]
        method: medrob::cli::predict::Method,
        /// The horizon (ms): the latency to predict over (rounded to whole samples).
        #[arg(long, default_value_t = 100.0)]
        horizon_ms: f64,
        /// Evaluate the measures from this time (s after the first sample) on, and after the
        /// predictor's warm-up; a common start makes methods comparable.
        #[arg(long, default_value_t = 0.0)]
        eval_from_s: f64,
        /// A predictor parameter, e.g. --param order=1 (repeatable): order, step, mu, taps,
        /// alpha, levels, rows, lambda.
        #[arg(long = "param", value_name = "KEY=VALUE")]
        param: Vec<String>,
        /// Write the predicted series (CSV) here instead of stdout.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// Write the measures (JSON) here instead of stderr.
        #[arg(long, value_name = "FILE")]
        measures: Option<PathBuf>,
    },
    /// Generate a breathing trace from generator G (spec motion §2.2) as CSV on stdout: a
    /// preset with any of its parameters changed (irregular breathing on demand).
    Trace {
        /// R0 (sine), R1 (realistic) or H1 (unit driver).
        #[arg(long, default_value = "R1")]
        preset: String,
        /// Length (s).
        #[arg(long, default_value_t = 120.0)]
        duration_s: f64,
        /// Sample rate (Hz).
        #[arg(long, default_value_t = 20.0)]
        rate_hz: f64,
        /// The seed of the cycle draws and the noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A generator parameter, e.g. --param pause_max_s=2.5 (repeatable): period_s,
        /// period_jitter, amplitude_mm, amplitude_jitter, shape_n, pause_max_s,
        /// inhale_fraction, drift_mm_per_min, cardiac_mm, noise_mm.
        #[arg(long = "param", value_name = "KEY=VALUE")]
        param: Vec<String>,
    },
    /// The DRR a C-arm at joint values q takes of a CT (NIfTI in HU, or a phantom): a PNG,
    /// and a JSON summary on stdout.
    Drr {
        /// The CT: a NIfTI file (.nii, .nii.gz) in Hounsfield units.
        #[arg(long, value_name = "FILE")]
        ct: Option<PathBuf>,
        /// A procedural phantom instead of a file.
        #[arg(long, value_enum)]
        phantom: Option<medrob::cli::drr::PhantomKind>,
        /// The phantom's voxel spacing (mm).
        #[arg(long, default_value_t = 1.0)]
        spacing_mm: f64,
        /// The C-arm: `carm` (shipped) or a URDF file that declares the C-arm model.
        #[arg(long, default_value = "carm")]
        carm: String,
        /// Joint values d1 θ2 d3 θ4 θ5 (m, deg), e.g. "0.8 0 0.6 20 0".
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Where the CT's centre goes: "x y z" (m, the C-arm's root frame); default the
        /// beam's midpoint O5.
        #[arg(long, allow_hyphen_values = true)]
        ct_at: Option<String>,
        /// Source–detector distance f (mm).
        #[arg(long, default_value_t = 1000.0)]
        sid_mm: f64,
        /// Detector side (pixels).
        #[arg(long, default_value_t = 256)]
        size_px: usize,
        /// Pixel pitch (mm): 256 px at 1.2 mm is a 30-cm detector.
        #[arg(long, default_value_t = 1.2)]
        pitch_mm: f64,
        /// μ of water (per mm).
        #[arg(long, default_value_t = medrob::imaging::attenuation::MU_WATER_PER_MM)]
        mu_water: f64,
        /// The PNG written.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// A stereotaxic slice registered to the frame by its N-localizer dots (book §1.1.3):
    /// the pixel → frame map, the check on the parallel rods, and the targets' frame
    /// coordinates, as JSON. Exit 1 when the parallel-rod check fails (a detection error or
    /// a swapped rod).
    Nlocalizer {
        /// The dots in pixels (CSV or PLY, `u v`): per N, rod 1, the diagonal, rod 3, one N
        /// after another in the box's order.
        #[arg(long, value_name = "FILE")]
        dots: PathBuf,
        /// The box: one N per row, `rod1_x rod1_y rod3_x rod3_y z0 length` (mm); default
        /// the Leksell-like box of spec §9.2 (left, right, front).
        #[arg(long = "box", value_name = "FILE")]
        frame_box: Option<PathBuf>,
        /// The pixel size "su sv" (mm).
        #[arg(long, default_value = "1 1")]
        pixel_mm: String,
        /// A target's pixel "u v" in the slice (repeatable).
        #[arg(long = "target", allow_hyphen_values = true)]
        targets: Vec<String>,
        /// The parallel-rod check: each rod dot, mapped, within this of its rod (mm).
        #[arg(long, default_value_t = 0.5)]
        tolerance_mm: f64,
    },
    /// Write a procedural CT phantom (head, femur) as NIfTI: the CT in HU, optionally its
    /// labels and its MR-like twin.
    Phantom {
        /// Which phantom.
        #[arg(long, value_enum)]
        kind: medrob::cli::drr::PhantomKind,
        /// Voxel spacing (mm).
        #[arg(long, default_value_t = 1.0)]
        spacing_mm: f64,
        /// The CT file (.nii or .nii.gz).
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// The label volume (tissue classes 0–9).
        #[arg(long, value_name = "FILE")]
        labels_out: Option<PathBuf>,
        /// The MR-like twin (noise σ 5).
        #[arg(long, value_name = "FILE")]
        mr_out: Option<PathBuf>,
        /// Seed of the MR twin's noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Registration on files: point sets (CSV, PLY) and volumes (NIfTI); JSON on stdout.
    Register {
        #[command(subcommand)]
        which: RegisterCommand,
    },
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

#[derive(Subcommand)]
enum RegisterCommand {
    /// Landmarks with known correspondence (book §5.2): the transform moving → fixed, the
    /// FRE and each landmark's residual. Pairs by order, or by a name column in both files.
    /// Exit 1 when --max-fre is exceeded.
    Landmark {
        /// The fixed landmarks (CSV or PLY; 2-D or 3-D).
        #[arg(long, value_name = "FILE")]
        fixed: PathBuf,
        /// The moving landmarks, same count and order (or names).
        #[arg(long, value_name = "FILE")]
        moving: PathBuf,
        /// The solver.
        #[arg(long, value_enum, default_value = "svd")]
        method: medrob::cli::register::LandmarkMethod,
        /// Gauss–Newton solves of the linearised method (1 = the book's one-shot answer).
        #[arg(long, default_value_t = 100)]
        iterations: usize,
        /// Fail (exit 1) when the FRE exceeds this (the points' unit).
        #[arg(long)]
        max_fre: Option<f64>,
        /// Write the landmarks, moved and not, and their residuals as a rerun recording.
        #[arg(long, value_name = "FILE.rrd")]
        record: Option<PathBuf>,
    },
    /// Iterative closest points (book §5.2.1): the moving points onto the fixed surface.
    Icp {
        /// The fixed surface (PLY with faces or normals, or CSV/PLY points).
        #[arg(long, value_name = "FILE")]
        fixed: PathBuf,
        /// The moving (digitised) points, CSV or PLY.
        #[arg(long, value_name = "FILE")]
        moving: PathBuf,
        /// The initial transform: "tx ty tz rz ry rx" (deg, R = Rz·Ry·Rx), a row-major 4×4
        /// matrix, or the JSON of `register landmark`.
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
    },
    /// Hand-eye calibration A X = Y B (book §5.6): from flange poses (robot_from_flange) and
    /// the tracker's marker poses (camera_from_marker), X = flange_from_marker and
    /// Y = robot_from_camera. Rows pair by order; a tracker file of points (x y z) gives the
    /// position-only calibration (Y and X's translation).
    Handeye {
        /// Flange poses, one per row: `x y z qw qx qy qz`, or a row-major 3 × 4 / 4 × 4 matrix.
        #[arg(long, value_name = "FILE")]
        robot: PathBuf,
        /// Tracker poses (same forms) or points `x y z`, one per robot row.
        #[arg(long, value_name = "FILE")]
        tracker: PathBuf,
        /// The linear system: the spec's direct A X − Y B = 0, or the book's A X B⁻¹ = Y.
        #[arg(long, value_enum, default_value = "direct")]
        form: HandEyeForm,
        /// Solve by the book's ART (Kaczmarz) with this many sweeps, instead of least squares.
        #[arg(long)]
        art_sweeps: Option<usize>,
        /// How the linear rotations are made rotations.
        #[arg(long, value_enum, default_value = "svd")]
        orthonormalise: Orthonormalise,
        /// The rotation rows' weight as a length in the files' unit (default: 1/1000 of the
        /// RMS translation).
        #[arg(long, allow_hyphen_values = true)]
        rotation_weight: Option<f64>,
        /// Fail (exit 1) when the RMS position residual exceeds this (the files' unit).
        #[arg(long, allow_hyphen_values = true)]
        max_rms: Option<f64>,
    },
    /// Rigid registration of two volumes by mutual information (book §5.4): the moving
    /// volume (e.g. an MR) onto the fixed one (e.g. a CT), both NIfTI.
    Mi {
        /// The fixed volume (.nii, .nii.gz).
        #[arg(long, value_name = "FILE")]
        fixed: PathBuf,
        /// The moving volume (.nii, .nii.gz).
        #[arg(long, value_name = "FILE")]
        moving: PathBuf,
        /// The start: "tx ty tz rz ry rx" (mm, deg), a 4 × 4 matrix, or a JSON answer; else
        /// the volumes' centres aligned.
        #[arg(long, allow_hyphen_values = true)]
        init: Option<String>,
        /// How the fixed volume is read at a moving voxel.
        #[arg(long, value_enum, default_value = "trilinear")]
        interpolation: MiInterpolation,
        /// What is maximised.
        #[arg(long, value_enum, default_value = "mi")]
        criterion: MiCriterion,
        /// Gray-level bins of the fixed volume (default 64 in 3-D, 32 in 2-D).
        #[arg(long)]
        bins: Option<usize>,
        /// Bins of the moving volume (default: as the fixed).
        #[arg(long)]
        bins_moving: Option<usize>,
        /// The fixed volume's gray window "low high" (default: its range).
        #[arg(long, allow_hyphen_values = true)]
        fixed_window: Option<String>,
        /// The moving volume's gray window "low high".
        #[arg(long, allow_hyphen_values = true)]
        moving_window: Option<String>,
        /// Pyramid levels (1 = full resolution only).
        #[arg(long, default_value_t = 3)]
        levels: usize,
        /// Write the moving volume resampled on the fixed grid (NIfTI) here.
        #[arg(long, value_name = "FILE")]
        moved_out: Option<PathBuf>,
        /// Write the three middle slices of the fixed volume and of the moving one before
        /// and after, as a rerun recording.
        #[arg(long, value_name = "FILE.rrd")]
        record: Option<PathBuf>,
    },
    /// A 2-D deformation from landmark pairs (book §5.5): a thin-plate spline or the book's
    /// cubic taking the moving (measured) points onto the fixed (true) ones, e.g. a C-arm's
    /// distortion correction from a calibration grid (Example 5.7). JSON: the residuals, the
    /// leave-one-out error, and the warped `--apply` points.
    Warp {
        /// The true positions (CSV or PLY, `x,y`).
        #[arg(long, value_name = "FILE")]
        fixed: PathBuf,
        /// The measured positions, same count and order (or names).
        #[arg(long, value_name = "FILE")]
        moving: PathBuf,
        /// The map.
        #[arg(long, value_enum, default_value = "tps")]
        model: medrob::cli::register_warp::WarpModel,
        /// The TPS's smoothing λ (0 interpolates the landmarks).
        #[arg(long, default_value_t = 0.0)]
        smoothing: f64,
        /// More measured points to correct (CSV or PLY, `x,y`).
        #[arg(long, value_name = "FILE")]
        apply: Option<PathBuf>,
        /// Write the corrected `--apply` points here (CSV) instead of into the JSON.
        #[arg(long, value_name = "FILE")]
        moved_out: Option<PathBuf>,
    },
    /// Write a worked example to try these commands on: a head-like surface (PLY),
    /// digitised points and named landmarks in an offset frame (CSV), and the truth (JSON).
    Example {
        /// The folder written (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The seed of the samples and the noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MiInterpolation {
    /// Nearest neighbour.
    Nearest,
    /// The level of the trilinearly interpolated value (TI).
    Trilinear,
    /// Trilinear partial volume (PV).
    PartialVolume,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MiCriterion {
    /// Mutual information (eq. 5.11).
    Mi,
    /// Normalised mutual information (H(A) + H(B)) / H(A, B).
    Nmi,
    /// χ² (eq. 5.42).
    ChiSquare,
}

fn parse_window(flag: &str, text: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| format!("{flag} \"{text}\": `{s}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [lo, hi] if lo.is_finite() && hi.is_finite() && lo < hi => Ok((lo, hi)),
        _ => Err(format!(
            "{flag} \"{text}\": give two finite numbers, low < high"
        )),
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum HandEyeForm {
    /// A_i X − Y B_i = 0 (spec §8.4).
    Direct,
    /// A_i X B_i⁻¹ = Y (book eq. 5.38).
    Book,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Orthonormalise {
    /// The nearest rotation (SVD polar projection).
    Svd,
    /// Gram–Schmidt on the columns (the book's baseline).
    GramSchmidt,
    /// The median over the 12 Euler conventions (book Ex. 5.11).
    EulerMedian,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum IcpMetric {
    /// ‖R b + t − a‖ (the book).
    PointToPoint,
    /// n·(R b + t − a).
    PointToPlane,
}

#[derive(Subcommand)]
enum KinCommand {
    /// Flange pose (and beam, for the C-arm) for joint values.
    Fk {
        /// lbr7, elbow6, carm, or a URDF file that declares its closed-form model.
        #[arg(long)]
        robot: String,
        /// Joint values, deg (m for prismatic joints), e.g. "0 30 0 -60 0 45 0".
        #[arg(long, allow_hyphen_values = true)]
        q: String,
    },
    /// Every closed-form IK solution.
    Ik {
        /// lbr7, elbow6, carm, or a URDF file that declares its closed-form model.
        #[arg(long)]
        robot: String,
        /// Flange pose in the robot's root frame: "x y z roll pitch yaw" (m, deg). Arms only.
        #[arg(long, allow_hyphen_values = true)]
        pose: Option<String>,
        /// Redundancy parameter Δ of the seven-joint arm (book §3.3: offset of joint 1 from
        /// the wrist-centre azimuth), deg; default 0. Seven-joint arms only.
        #[arg(long = "elbow-deg", allow_hyphen_values = true)]
        elbow_deg: Option<f64>,
        /// C-arm: beam target point "x y z" (m, root frame).
        #[arg(long, allow_hyphen_values = true)]
        target: Option<String>,
        /// C-arm: beam direction "x y z" (root frame).
        #[arg(long, allow_hyphen_values = true)]
        direction: Option<String>,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Core loop speed with recording off and on.
    Core {
        /// Scene to run (default: scenes/arm_trajectory.toml).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Runs per variant; the fastest is reported (1–1000).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=1000))]
        repeats: u16,
    },
    /// Every predictor on the R1 breathing preset at a 115 ms horizon: relative RMS, jitter
    /// and µs per sample.
    Prediction {
        /// Seeds (1–100).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100))]
        seeds: u64,
        /// Seconds of breathing per seed (60–3600).
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(60..=3600))]
        duration_s: u64,
    },
    /// Imaging and registration: DRRs per second (Siddon against a fixed-step marcher).
    Registration {
        /// Renders per method; the fastest counts (1–100).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=100))]
        repeats: u16,
        /// Small sizes (ICP 2k/20k points, MI 64³): the code paths, not the figures.
        #[arg(long)]
        quick: bool,
    },
    /// Closed-form IK against FK and against rapier's numerical multibody IK.
    Kinematics {
        /// Random poses per robot (10–1000000).
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(10..=1_000_000))]
        poses: u32,
    },
}

fn bad_input(msg: impl std::fmt::Display) -> ExitCode {
    say_err(&format!("error: {msg}"));
    ExitCode::from(2)
}

/// A JSON answer with a gate: printed, then exit 0 when it passed, 1 saying `failed`
/// otherwise; bad input is exit 2.
fn gated_answer(answer: Result<(serde_json::Value, bool), String>, failed: &str) -> ExitCode {
    match answer {
        Ok((j, passed)) => {
            say(&json_text(&j));
            if passed {
                ExitCode::SUCCESS
            } else {
                say_err(failed);
                ExitCode::from(1)
            }
        }
        Err(e) => bad_input(e),
    }
}

/// Writes to stdout. A closed pipe (`medrob … | head -1`) is not an error: the reader has
/// what it wanted, so the rest is dropped quietly (println! would panic).
fn say(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

/// Writes a line to stderr, with every line escaped for the terminal; never panics.
fn say_err(text: &str) {
    let _ = writeln!(
        std::io::stderr().lock(),
        "{}",
        medrob::text::escape_lines(text)
    );
}

fn json_text(v: &impl serde::Serialize) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

/// SIGINT and SIGTERM set the flag the run loop polls, so an interrupted run still writes
/// its report and a recording that opens; a second SIGINT ends the process at once.
fn stop_on_signals() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop));
        let _ = signal_hook::flag::register(sig, Arc::clone(&stop));
    }
    stop
}

fn describe(model: &Model) -> String {
    let mut s = format!(
        "{}: \"{}\", {} ticks at {} Hz ({} s), seed {}, record {} Hz",
        model.file.display(),
        model.name,
        model.n_ticks,
        model.sim.physics_hz,
        model.duration_s,
        model.seed,
        model.record_hz
    );
    for t in &model.tasks {
        s.push_str(&format!(
            "\n  task {}: {} Hz (every {:.2} ticks)",
            t.id,
            t.rate_hz,
            t.schedule.period_ticks()
        ));
    }
    for r in &model.robots {
        s.push_str(&format!(
            "\n  robot {}: {} ({} joints), servo ω = {:.1} rad/s, latency {} ticks",
            r.id,
            r.description.file.display(),
            r.description.dof(),
            r.servo.omega_rad_s,
            r.servo.latency_ticks
        ));
    }
    for b in &model.bodies {
        let kind = match &b.kind {
            medrob::model::BodyKind::Patient { structure } => format!(
                "kinematic, the patient's `{}`",
                model
                    .patient
                    .as_ref()
                    .and_then(|p| p.structures.get(*structure))
                    .map_or("?", |s| s.id.as_str())
            ),
            k => format!("{k:?}").replace("Kinematic(", "kinematic ("),
        };
        s.push_str(&format!("\n  body {}: {kind}", b.id));
    }
    s.push_str(&format!("\n  {} expectation(s)", model.expectations.len()));
    let w = model.work();
    s.push_str(&format!(
        "\n  work: {} physics steps; with --record, {} samples at {} Hz, about {}",
        w.ticks,
        w.record_samples,
        model.record_hz,
        human_bytes(w.record_bytes)
    ));
    s
}

fn human_bytes(b: f64) -> String {
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", (b / 1e3).ceil())
    }
}

fn check_output_path(p: &Path) -> Result<(), String> {
    let parent = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(format!(
            "{}: the folder {} does not exist",
            p.display(),
            parent.display()
        ));
    }
    if p.is_dir() {
        return Err(format!("{}: is a folder; give a file name", p.display()));
    }
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(p) {
        use std::os::unix::fs::FileTypeExt;
        let t = m.file_type();
        // A FIFO would block the end of the run until someone reads it; /dev/null and
        // /dev/stdout (character devices) are fine.
        if t.is_fifo() || t.is_socket() || t.is_block_device() {
            return Err(format!(
                "{}: is a FIFO, socket or block device; give a file name",
                p.display()
            ));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Run {
            scene,
            record,
            report,
            set,
            quiet,
        } => {
            for p in record.iter().chain(report.iter()) {
                if let Err(m) = check_output_path(p) {
                    return bad_input(m);
                }
            }
            let model = match scene::load(&scene, &set) {
                Ok(m) => m,
                Err(e) => return bad_input(e),
            };
            let result = match run(
                &model,
                &RunOptions {
                    record,
                    progress: !quiet,
                    stop: Some(stop_on_signals()),
                    profile: false,
                },
            ) {
                Ok(r) => r,
                Err(e) => return bad_input(e),
            };
            if !quiet {
                say(&result.summary());
            }
            if let Some(path) = report
                && let Err(e) = std::fs::write(&path, result.to_json())
            {
                return bad_input(format!("{}: cannot write the report: {e}", path.display()));
            }
            ExitCode::from(result.exit_code())
        }
        Command::Validate {
            scene,
            set,
            print_resolved,
        } => match scene::load(&scene, &set) {
            Ok(model) => {
                say(&medrob::text::escape_lines(&format!(
                    "ok: {}\n",
                    describe(&model)
                )));
                if print_resolved {
                    say(&format!("\n{}\n", model.effective_toml));
                }
                ExitCode::SUCCESS
            }
            Err(e) => bad_input(e),
        },
        Command::List { scenes, robots } => list(scenes.as_deref(), robots.as_deref()),
        Command::Trace {
            preset,
            duration_s,
            rate_hz,
            seed,
            param,
        } => {
            let preset = match preset.as_str() {
                "R0" | "r0" => medrob::motion::Preset::R0,
                "R1" | "r1" => medrob::motion::Preset::R1,
                "H1" | "h1" => medrob::motion::Preset::H1,
                other => return bad_input(format!("--preset {other}: one of R0, R1, H1")),
            };
            match medrob::cli::trace::run(preset, duration_s, rate_hz, seed, &param) {
                Ok(csv) => {
                    say(&csv);
                    ExitCode::SUCCESS
                }
                Err(e) => bad_input(e),
            }
        }
        Command::Predict {
            trace,
            method,
            horizon_ms,
            eval_from_s,
            param,
            out,
            measures,
        } => {
            for p in out.iter().chain(measures.iter()) {
                if let Err(m) = check_output_path(p) {
                    return bad_input(m);
                }
            }
            let (csv, m) =
                match medrob::cli::predict::run(&trace, method, horizon_ms, eval_from_s, &param) {
                    Ok(r) => r,
                    Err(e) => return bad_input(e),
                };
            let json = serde_json::to_string_pretty(&m).unwrap_or_default();
            let written = match &out {
                Some(path) => std::fs::write(path, csv)
                    .map_err(|e| format!("{}: cannot write: {e}", path.display())),
                None => {
                    say(&csv);
                    Ok(())
                }
            }
            .and_then(|()| match &measures {
                Some(path) => std::fs::write(path, &json)
                    .map_err(|e| format!("{}: cannot write: {e}", path.display())),
                None => {
                    say_err(&json);
                    Ok(())
                }
            });
            match written {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => bad_input(e),
            }
        }
        Command::Nlocalizer {
            dots,
            frame_box,
            pixel_mm,
            targets,
            tolerance_mm,
        } => gated_answer(
            medrob::cli::nlocalizer::run(&medrob::cli::nlocalizer::NLocalizerRequest {
                dots: &dots,
                frame_box: frame_box.as_deref(),
                pixel_mm: &pixel_mm,
                targets: &targets,
                tolerance_mm,
            }),
            "the parallel-rod check fails: a dot is misdetected or a rod swapped",
        ),
        Command::Drr {
            ct,
            phantom,
            spacing_mm,
            carm,
            q,
            ct_at,
            sid_mm,
            size_px,
            pitch_mm,
            mu_water,
            out,
        } => {
            if let Err(m) = check_output_path(&out) {
                return bad_input(m);
            }
            match medrob::cli::drr::drr(&medrob::cli::drr::DrrRequest {
                ct: ct.as_deref(),
                phantom,
                spacing_mm,
                carm: &carm,
                q: &q,
                ct_at: ct_at.as_deref(),
                sid_mm,
                size_px,
                pitch_mm,
                mu_water_per_mm: mu_water,
                out: &out,
            }) {
                Ok(j) => {
                    say(&json_text(&j));
                    ExitCode::SUCCESS
                }
                Err(e) => bad_input(e),
            }
        }
        Command::Phantom {
            kind,
            spacing_mm,
            out,
            labels_out,
            mr_out,
            seed,
        } => {
            for p in std::iter::once(&out)
                .chain(labels_out.iter())
                .chain(mr_out.iter())
            {
                if let Err(m) = check_output_path(p) {
                    return bad_input(m);
                }
            }
            match medrob::cli::drr::phantom(
                kind,
                spacing_mm,
                &out,
                labels_out.as_deref(),
                mr_out.as_deref(),
                seed,
            ) {
                Ok(j) => {
                    say(&json_text(&j));
                    ExitCode::SUCCESS
                }
                Err(e) => bad_input(e),
            }
        }
        Command::Kin { which } => {
            let result = match which {
                KinCommand::Fk { robot, q } => medrob::cli::kin::fk(&robot, &q),
                KinCommand::Ik {
                    robot,
                    pose,
                    elbow_deg,
                    target,
                    direction,
                } => medrob::cli::kin::ik(&medrob::cli::kin::IkRequest {
                    robot: &robot,
                    pose: pose.as_deref(),
                    elbow_deg,
                    target: target.as_deref(),
                    direction: direction.as_deref(),
                }),
            };
            match result {
                Ok(a) => {
                    say(&json_text(&a.json));
                    if let Some(m) = &a.message {
                        say_err(m);
                    }
                    ExitCode::from(a.exit_code)
                }
                Err(e) => bad_input(e),
            }
        }
        Command::Register { which } => match which {
            RegisterCommand::Example { out, seed } => {
                match medrob::cli::register::example(&out, seed) {
                    Ok(j) => {
                        say(&json_text(&j));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            RegisterCommand::Mi {
                fixed,
                moving,
                init,
                interpolation,
                criterion,
                bins,
                bins_moving,
                fixed_window,
                moving_window,
                levels,
                moved_out,
                record,
            } => {
                use medrob::registration::mutual_information as mi;
                for (flag, b) in [("--bins", bins), ("--bins-moving", bins_moving)] {
                    if let Some(b) = b
                        && !(2..=4096).contains(&b)
                    {
                        return bad_input(format!("{flag} {b}: must be 2..=4096"));
                    }
                }
                if !(1..=6).contains(&levels) {
                    return bad_input(format!("--levels {levels}: must be 1..=6"));
                }
                for p in moved_out.iter().chain(&record) {
                    if let Err(m) = check_output_path(p) {
                        return bad_input(m);
                    }
                }
                let window = |flag: &str, w: &Option<String>| {
                    w.as_deref().map(|t| parse_window(flag, t)).transpose()
                };
                let (window_fixed, window_floating) = match (
                    window("--fixed-window", &fixed_window),
                    window("--moving-window", &moving_window),
                ) {
                    (Ok(a), Ok(b)) => (a, b),
                    (Err(e), _) | (_, Err(e)) => return bad_input(e),
                };
                let options = mi::MiOptions {
                    interpolation: match interpolation {
                        MiInterpolation::Nearest => mi::Interpolation::Nearest,
                        MiInterpolation::Trilinear => mi::Interpolation::Trilinear,
                        MiInterpolation::PartialVolume => mi::Interpolation::PartialVolume,
                    },
                    criterion: match criterion {
                        MiCriterion::Mi => mi::Criterion::MutualInformation,
                        MiCriterion::Nmi => mi::Criterion::NormalisedMutualInformation,
                        MiCriterion::ChiSquare => mi::Criterion::ChiSquare,
                    },
                    bins_fixed: bins,
                    bins_floating: bins_moving,
                    window_fixed,
                    window_floating,
                    levels,
                    ..Default::default()
                };
                match medrob::cli::register::run_mi(&medrob::cli::register::MiRequest {
                    fixed: &fixed,
                    moving: &moving,
                    init: init.as_deref(),
                    options,
                    moved_out: moved_out.as_deref(),
                    record: record.as_deref(),
                }) {
                    Ok(j) => {
                        say(&json_text(&j));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            RegisterCommand::Handeye {
                robot,
                tracker,
                form,
                art_sweeps,
                orthonormalise,
                rotation_weight,
                max_rms,
            } => {
                use medrob::registration::handeye as he;
                if let Some(w) = rotation_weight
                    && !(w.is_finite() && w > 0.0)
                {
                    return bad_input(format!("--rotation-weight {w}: must be a positive length"));
                }
                if let Some(m) = max_rms
                    && !(m.is_finite() && m > 0.0)
                {
                    return bad_input(format!("--max-rms {m}: must be a positive length"));
                }
                if let Some(s) = art_sweeps
                    && !(1..=1_000_000).contains(&s)
                {
                    return bad_input(format!("--art-sweeps {s}: must be 1..=1000000"));
                }
                let options = he::HandEyeOptions {
                    formulation: match form {
                        HandEyeForm::Direct => he::Formulation::Direct,
                        HandEyeForm::Book => he::Formulation::Book,
                    },
                    solver: match art_sweeps {
                        Some(sweeps) => he::Solver::Art { sweeps, seed: 1 },
                        None => he::Solver::LeastSquares,
                    },
                    orthonormalisation: match orthonormalise {
                        Orthonormalise::Svd => he::Orthonormalisation::Svd,
                        Orthonormalise::GramSchmidt => he::Orthonormalisation::GramSchmidt,
                        Orthonormalise::EulerMedian => he::Orthonormalisation::EulerMedian,
                    },
                    rotation_weight,
                };
                match medrob::cli::register::run_hand_eye(&medrob::cli::register::HandEyeRequest {
                    robot: &robot,
                    tracker: &tracker,
                    options,
                }) {
                    Ok(mut j) => {
                        let rms = j["rms_position"].as_f64().unwrap_or(f64::INFINITY);
                        let ok = max_rms.is_none_or(|m| rms <= m);
                        if let Some(m) = max_rms {
                            j["max_rms"] = serde_json::json!(m);
                        }
                        gated_answer(Ok((j, ok)), "the RMS position residual exceeds --max-rms")
                    }
                    Err(e) => bad_input(e),
                }
            }
            RegisterCommand::Warp {
                fixed,
                moving,
                model,
                smoothing,
                apply,
                moved_out,
            } => {
                if let Some(p) = &moved_out {
                    if apply.is_none() {
                        return bad_input("--moved-out writes the --apply points: give --apply");
                    }
                    if let Err(m) = check_output_path(p) {
                        return bad_input(m);
                    }
                }
                match medrob::cli::register_warp::run(&medrob::cli::register_warp::WarpRequest {
                    fixed: &fixed,
                    moving: &moving,
                    model,
                    smoothing,
                    apply: apply.as_deref(),
                    moved_out: moved_out.as_deref(),
                }) {
                    Ok(j) => {
                        say(&json_text(&j));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            RegisterCommand::Landmark {
                fixed,
                moving,
                method,
                iterations,
                max_fre,
                record,
            } => {
                if let Some(p) = &record
                    && let Err(m) = check_output_path(p)
                {
                    return bad_input(m);
                }
                gated_answer(
                    medrob::cli::register::landmark(
                        &fixed,
                        &moving,
                        method,
                        iterations,
                        max_fre,
                        record.as_deref(),
                    ),
                    "the FRE exceeds --max-fre",
                )
            }
            RegisterCommand::Icp {
                fixed,
                moving,
                init,
                metric,
                trim,
                book_direction,
                max_iterations,
                moved_out,
                record,
            } => {
                for p in moved_out.iter().chain(&record) {
                    if let Err(m) = check_output_path(p) {
                        return bad_input(m);
                    }
                }
                match medrob::cli::register::run_icp(&medrob::cli::register::IcpRequest {
                    fixed: &fixed,
                    moving: &moving,
                    init: init.as_deref(),
                    metric: match metric {
                        IcpMetric::PointToPoint => medrob::registration::icp::Metric::PointToPoint,
                        IcpMetric::PointToPlane => medrob::registration::icp::Metric::PointToPlane,
                    },
                    trim,
                    book_direction,
                    max_iterations,
                    moved_out: moved_out.as_deref(),
                    record: record.as_deref(),
                }) {
                    Ok(j) => {
                        say(&json_text(&j));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
        },
        Command::Bench { which } => match which {
            BenchCommand::Prediction { seeds, duration_s } => {
                match medrob::cli::bench_prediction::run(seeds, duration_s as f64) {
                    Ok(b) => {
                        say(&json_text(&b));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            BenchCommand::Core { scene, repeats } => {
                let scene = scene.unwrap_or_else(medrob::cli::bench::default_core_scene);
                match medrob::cli::bench::core(&scene, usize::from(repeats)) {
                    Ok(b) => {
                        say(&json_text(&b));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            BenchCommand::Registration { repeats, quick } => {
                match medrob::cli::bench_registration::run(usize::from(repeats), quick) {
                    Ok(b) => {
                        say(&json_text(&b));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            BenchCommand::Kinematics { poses } => {
                match medrob::cli::bench_kin::kinematics(poses as usize) {
                    Ok(b) => {
                        say(&json_text(&b));
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
        },
    }
}

fn sorted_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    v.sort();
    Ok(v)
}

fn list(scenes: Option<&Path>, robots: Option<&Path>) -> ExitCode {
    use medrob::assets::{self, PREFIX, Source};
    let scene_list: Vec<PathBuf> = match scenes {
        Some(dir) => match sorted_files(dir, "toml") {
            Ok(v) => v,
            Err(e) => return bad_input(e),
        },
        None => assets::SCENES
            .iter()
            .map(|s| PathBuf::from(format!("{PREFIX}{}", s.name)))
            .collect(),
    };
    let robot_list: Vec<Source> = match robots {
        Some(dir) => match sorted_files(dir, "urdf") {
            Ok(v) => v.into_iter().map(Source::File).collect(),
            Err(e) => return bad_input(e),
        },
        None => assets::ROBOTS.iter().map(Source::Shipped).collect(),
    };
    let mut text = format!(
        "scenes ({}):\n",
        scenes.map_or(
            "shipped; run one with `medrob run shipped:NAME`".into(),
            |d| d.display().to_string()
        )
    );
    let mut any_bad = false;
    for f in scene_list {
        match scene::load(&f, &[]) {
            Ok(m) => {
                let robots: Vec<&str> = m.robots.iter().map(|r| r.id.as_str()).collect();
                text.push_str(&format!(
                    "  {:32} {:>6} s  robots: {:16} {} expectation(s)  \"{}\"\n",
                    f.display(),
                    m.duration_s,
                    robots.join(", "),
                    m.expectations.len(),
                    medrob::text::escape(&m.name)
                ));
            }
            Err(e) => {
                any_bad = true;
                text.push_str(&format!(
                    "  {:32} INVALID: {}\n",
                    f.display(),
                    e.to_string().lines().next().unwrap_or("")
                ));
            }
        }
    }
    text.push_str(&format!(
        "robots ({}):\n",
        robots.map_or(
            "shipped; use `--robot NAME` or `urdf = \"shipped:NAME\"`".into(),
            |d| d.display().to_string()
        )
    ));
    for source in robot_list {
        let name = match &source {
            Source::Shipped(s) => s.name.to_string(),
            Source::File(p) => p.display().to_string(),
        };
        match medrob::sim::urdf::RobotDescription::from_source(&source) {
            Ok(d) => text.push_str(&format!(
                "  {:32} {} joints: {}  ({})\n",
                name,
                d.dof(),
                d.joint_names.join(", "),
                source.display_path().display()
            )),
            Err(e) => {
                any_bad = true;
                text.push_str(&format!("  {:32} INVALID: {}\n", name, e.message));
            }
        }
    }
    text.push_str("task executors: joint_trajectory, cartesian_path, carm_aim\n");
    text.push_str("body kinds: static, kinematic (motion: sinusoid, waypoints), dynamic\n");
    say(&medrob::text::escape_lines(&text));
    if any_bad {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}
