//! The `medrob` command line. Exit codes: 0 all expectations met, 1 an expectation failed
//! (or the run stopped early), 2 bad input (scene, flags, assets).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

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
        /// The scene file (TOML).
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
        /// The scene file (TOML).
        scene: PathBuf,
        /// Override a scene value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the effective scene (after --set) too.
        #[arg(long)]
        print_resolved: bool,
    },
    /// List the shipped scenes and robot models.
    List {
        /// Folder of scenes.
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        /// Folder of robot models.
        #[arg(long, default_value = "assets/robots")]
        robots: PathBuf,
    },
    /// Forward and inverse kinematics of a robot, as JSON.
    Kin {
        #[command(subcommand)]
        which: KinCommand,
    },
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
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
        /// the wrist-centre azimuth), deg.
        #[arg(long = "elbow-deg", default_value_t = 0.0, allow_hyphen_values = true)]
        elbow_deg: f64,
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
        /// Runs per variant; the fastest is reported.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// Closed-form IK against FK and against rapier's numerical multibody IK.
    Kinematics {
        /// Random poses per robot.
        #[arg(long, default_value_t = 2000)]
        poses: usize,
    },
}

fn bad_input(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

fn describe(model: &Model) -> String {
    let mut s = format!(
        "{}: \"{}\", {} ticks at {} Hz ({} s), seed {}, controller {} Hz (every {:.2} ticks), record {} Hz",
        model.file.display(),
        model.name,
        model.n_ticks,
        model.sim.physics_hz,
        model.duration_s,
        model.seed,
        model.controller.rate_hz,
        model.controller.schedule.period_ticks(),
        model.record_hz
    );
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
        s.push_str(
            format!("\n  body {}: {:?}", b.id, b.kind)
                .replace("Kinematic(", "kinematic (")
                .as_str(),
        );
    }
    s.push_str(&format!("\n  {} expectation(s)", model.expectations.len()));
    s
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
                },
            ) {
                Ok(r) => r,
                Err(e) => return bad_input(e),
            };
            if !quiet {
                print!("{}", result.summary());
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
                println!("ok: {}", describe(&model));
                if print_resolved {
                    println!("\n{}", model.effective_toml);
                }
                ExitCode::SUCCESS
            }
            Err(e) => bad_input(e),
        },
        Command::List { scenes, robots } => list(&scenes, &robots),
        Command::Kin { which } => {
            let result = match which {
                KinCommand::Fk { robot, q } => medrob::kin_tool::fk(&robot, &q),
                KinCommand::Ik {
                    robot,
                    pose,
                    elbow_deg,
                    target,
                    direction,
                } => medrob::kin_tool::ik(
                    &robot,
                    pose.as_deref(),
                    elbow_deg,
                    target.as_deref(),
                    direction.as_deref(),
                ),
            };
            match result {
                Ok(v) => {
                    println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
                    ExitCode::SUCCESS
                }
                Err(e) => bad_input(e),
            }
        }
        Command::Bench { which } => match which {
            BenchCommand::Core { scene, repeats } => {
                let scene = scene.unwrap_or_else(medrob::bench::default_core_scene);
                match medrob::bench::core(&scene, repeats) {
                    Ok(b) => {
                        println!("{}", serde_json::to_string_pretty(&b).unwrap_or_default());
                        ExitCode::SUCCESS
                    }
                    Err(e) => bad_input(e),
                }
            }
            BenchCommand::Kinematics { poses } => match medrob::bench_kin::kinematics(poses) {
                Ok(b) => {
                    println!("{}", serde_json::to_string_pretty(&b).unwrap_or_default());
                    ExitCode::SUCCESS
                }
                Err(e) => bad_input(e),
            },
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

fn list(scenes: &Path, robots: &Path) -> ExitCode {
    let scene_files = match sorted_files(scenes, "toml") {
        Ok(v) => v,
        Err(e) => return bad_input(e),
    };
    println!("scenes ({}):", scenes.display());
    let mut any_bad = false;
    for f in scene_files {
        match scene::load(&f, &[]) {
            Ok(m) => {
                let robots: Vec<&str> = m.robots.iter().map(|r| r.id.as_str()).collect();
                println!(
                    "  {:32} {:>6} s  robots: {:16} {} expectation(s)  \"{}\"",
                    f.display(),
                    m.duration_s,
                    robots.join(", "),
                    m.expectations.len(),
                    m.name
                );
            }
            Err(e) => {
                any_bad = true;
                println!(
                    "  {:32} INVALID: {}",
                    f.display(),
                    e.to_string().lines().next().unwrap_or("")
                );
            }
        }
    }
    println!("robots ({}):", robots.display());
    match sorted_files(robots, "urdf") {
        Ok(files) => {
            for f in files {
                match medrob::sim::urdf::RobotDescription::from_file(&f) {
                    Ok(d) => println!(
                        "  {:32} {} joints: {}",
                        f.display(),
                        d.dof(),
                        d.joint_names.join(", ")
                    ),
                    Err(e) => {
                        any_bad = true;
                        println!("  {:32} INVALID: {}", f.display(), e.message);
                    }
                }
            }
        }
        Err(e) => return bad_input(e),
    }
    println!("controller modes: joint_trajectory, cartesian_path, carm_aim");
    println!("body kinds: static, kinematic (motion: sinusoid, waypoints), dynamic");
    if any_bad {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}
