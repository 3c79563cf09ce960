//! Issue 6: the defects that checks from outside found, each tested the way a user meets it
//! (the binary, moved away from its source tree; malformed and extreme inputs; pipes and
//! signals), and a cheap fuzz pass over the shipped scenes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

/// Waits for a child at most `limit`; a child still running then is killed and the test
/// fails (a hang, not a slow machine: the limits are minutes for work of milliseconds).
fn wait_bounded(mut child: Child, limit: Duration, what: &str) -> Output {
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => return child.wait_with_output().expect("collect output"),
            Ok(None) if start.elapsed() < limit => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = child.kill();
                panic!("{what}: still running after {limit:?}");
            }
        }
    }
}

fn medrob_in(dir: &Path, bin: &Path, args: &[&str]) -> Output {
    let child = Command::new(bin)
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn medrob");
    wait_bounded(child, Duration::from_secs(300), &format!("{args:?}"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `medrob kin ik --robot ROBOT FLAGS…` from the repository root.
fn kin_ik(robot: &str, flags: &[&str]) -> Output {
    let mut args = vec!["kin", "ik", "--robot", robot];
    args.extend_from_slice(flags);
    medrob(&args)
}

/// `medrob ARGS` is bad input: exit 2, saying `says` on stderr.
fn rejected(args: &[&str], says: &str) {
    let out = medrob(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    assert!(
        text(&out.stderr).contains(says),
        "{args:?}: {}",
        text(&out.stderr)
    );
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}\n{}", text(&out.stdout), text(&out.stderr)))
}

#[test]
fn shipped_robots_and_scenes_load_from_what_the_binary_carries() {
    let dir = temp_dir("moved-binary");
    let bin = dir.join("medrob");
    std::fs::copy(env!("CARGO_BIN_EXE_medrob"), &bin).expect("copy the binary");
    // No path into the source tree is compiled in.
    let bytes = std::fs::read(&bin).unwrap();
    for sub in ["assets/robots", "scenes"] {
        let p = format!("{}/{sub}", root().display());
        assert!(
            !bytes.windows(p.len()).any(|w| w == p.as_bytes()),
            "the binary names {p}"
        );
    }
    // A decoy in the current folder must not stand in for a shipped robot.
    std::fs::create_dir_all(dir.join("assets/robots")).unwrap();
    std::fs::write(dir.join("assets/robots/lbr7.urdf"), "<robot name='decoy'/>").unwrap();

    let out = medrob_in(&dir, &bin, &["list"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let s = text(&out.stdout);
    for name in [
        "arm_trajectory",
        "arm_cartesian",
        "carm_positioning",
        "two_arms",
    ] {
        assert!(s.contains(&format!("shipped:{name}")), "{s}");
    }
    assert!(
        s.contains("7 joints") && s.contains("5 joints") && !s.contains("INVALID"),
        "{s}"
    );

    let out = medrob_in(
        &dir,
        &bin,
        &["kin", "fk", "--robot", "lbr7", "--q", "0 30 0 -60 0 45 0"],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let j = json(&out);
    assert_eq!(j["robot"], "lbr7");
    assert_eq!(j["file"], "shipped:assets/robots/lbr7.urdf");
    let out = medrob_in(
        &dir,
        &bin,
        &[
            "kin",
            "fk",
            "--robot",
            "./assets/robots/lbr7.urdf",
            "--q",
            "0",
        ],
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "an explicit path reads the file"
    );

    for name in [
        "arm_trajectory",
        "arm_cartesian",
        "carm_positioning",
        "two_arms",
    ] {
        let out = medrob_in(&dir, &bin, &["validate", &format!("shipped:{name}")]);
        assert_eq!(out.status.code(), Some(0), "{name}: {}", text(&out.stderr));
    }
    let report = dir.join("r.json");
    let out = medrob_in(
        &dir,
        &bin,
        &[
            "run",
            "shipped:arm_cartesian",
            "-q",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["scene"]["file"], "shipped:scenes/arm_cartesian.toml");
    let out = medrob_in(&dir, &bin, &["bench", "core", "--repeats", "1"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        json(&out)["steps_per_second_recording_off"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    let out = medrob_in(&dir, &bin, &["bench", "kinematics", "--poses", "10"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let j = json(&out);
    assert!(j["carm_ik_ns"].as_f64().unwrap() > 0.0);
    assert!(j["lbr7_numeric_converged"].as_f64().unwrap() > 0.5);
    // A user's scene next to the binary names a shipped robot.
    std::fs::write(
        dir.join("mine.toml"),
        "[scene]\nname = \"mine\"\nduration_s = 0.1\n\n[[robot]]\nid = \"arm\"\nurdf = \"shipped:elbow6\"\n",
    )
    .unwrap();
    let out = medrob_in(&dir, &bin, &["run", "mine.toml", "-q"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn kin_rpy_describes_the_flange_at_gimbal_lock() {
    for (robot, q) in [
        ("elbow6", "-125 0 0 0 -90 0"),
        ("elbow6", "10 0 0 0 90 0"),
        ("lbr7", "-125 -90 0 0 0 0 0"),
    ] {
        let j = json(&medrob(&["kin", "fk", "--robot", robot, "--q", q]));
        let rpy: Vec<f64> = j["flange"]["rpy_deg"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap().to_radians())
            .collect();
        let w: Vec<f64> = j["flange"]["quaternion_wxyz"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let from_rpy = medrob::math::rotation_from_rpy(rpy[0], rpy[1], rpy[2]);
        let from_q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            w[0], w[1], w[2], w[3],
        ));
        let off = from_rpy.angle_to(&from_q);
        assert!(
            off < 1e-9,
            "{robot} {q}: rpy is {:.3}° off",
            off.to_degrees()
        );
    }
    // The printed pose, fed back, solves the same pose.
    let j = json(&medrob(&[
        "kin",
        "fk",
        "--robot",
        "elbow6",
        "--q",
        "-125 0 0 0 -90 0",
    ]));
    let nums = |k: &str| -> Vec<String> {
        j["flange"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.to_string())
            .collect()
    };
    let pose = [nums("xyz_m"), nums("rpy_deg")].concat().join(" ");
    let out = medrob(&["kin", "ik", "--robot", "elbow6", "--pose", &pose]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let sols = json(&out)["solutions"].as_array().unwrap().clone();
    assert!(!sols.is_empty());
    for s in sols {
        assert!(s["fk_angle_error_deg"].as_f64().unwrap() < 1e-6);
    }
}

#[test]
fn kin_cli_contract_one_rule_for_every_robot() {
    // Two in-limit C-arm solutions 1e-4 rad apart in θ2 (θ5 = −90.03°).
    let out = kin_ik(
        "carm",
        &[
            "--target",
            "0.3560029529343408 0.5981444624461421 0.9632999690571632",
            "--direction",
            "-0.17335778343029457 -0.9848589097842169 8.211442562605923e-05",
        ],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let j = json(&out);
    assert_eq!(j["status"], "solved");
    assert!(j["solutions_within_limits"].as_u64().unwrap() >= 2, "{j}");
    // A C-arm target reachable only outside the wig-wag limits: an answer, exit 1.
    let out = kin_ik("carm", &["--target", "0.6 0.6 1.0", "--direction", "0 0 1"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let j = json(&out);
    assert_eq!(j["status"], "outside_limits", "{j}");
    assert!(text(&out.stderr).contains("none of its"));
    // The C-arm's prismatic joints have no reach of their own: 40 m away is outside the
    // limits, not unreachable.
    let out = kin_ik("carm", &["--target", "40 0 1", "--direction", "0 0 1"]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(json(&out)["status"], "outside_limits");
    // Unreachable arm poses: JSON answer, exit 1.
    for args in [
        vec![
            "kin",
            "ik",
            "--robot",
            "lbr7",
            "--pose",
            "1e155 0.1 0.6 0 180 0",
        ],
        vec![
            "kin",
            "ik",
            "--robot",
            "elbow6",
            "--pose",
            "1e155 0.1 0.6 0 180 0",
        ],
        vec!["kin", "ik", "--robot", "lbr7", "--pose", "2 0 0.6 0 180 0"],
    ] {
        let out = medrob(&args);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{args:?}: {}",
            text(&out.stderr)
        );
        let j = json(&out);
        assert_eq!(j["status"], "unreachable", "{args:?}");
        assert!(
            j["solutions"].as_array().unwrap().is_empty(),
            "{args:?}: {j}"
        );
    }
    // Bad input: exit 2 and a message naming the flag.
    for (args, says) in [
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "lbr7",
                "--pose",
                "0.4 0 0.6 0 180 0",
                "--elbow-deg",
                "NaN",
            ],
            "--elbow-deg",
        ),
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "lbr7",
                "--pose",
                "0.4 0 0.6 0 180 0",
                "--elbow-deg",
                "inf",
            ],
            "--elbow-deg",
        ),
        (
            vec!["kin", "fk", "--robot", "elbow6", "--q", "NaN 0 0 0 0 0"],
            "NaN is not a finite number",
        ),
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "elbow6",
                "--pose",
                "0.4 0 0.6 0 180 0",
                "--elbow-deg",
                "30",
            ],
            "--elbow-deg does not apply",
        ),
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "lbr7",
                "--pose",
                "0.4 0 0.6 0 180 0",
                "--target",
                "0 0 0",
            ],
            "--target does not apply",
        ),
        (
            vec!["kin", "ik", "--robot", "carm", "--pose", "0 0 0 0 0 0"],
            "--pose does not apply",
        ),
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "carm",
                "--target",
                "0 0.8 1",
                "--direction",
                "0 0 0",
            ],
            "non-zero direction",
        ),
        (
            vec![
                "kin",
                "ik",
                "--robot",
                "shipped:kuka",
                "--pose",
                "0 0 0 0 0 0",
            ],
            "no such shipped robot",
        ),
    ] {
        let out = medrob(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            text(&out.stderr).contains(says),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    let out = kin_ik("lbr7", &["--pose", "0.45 0.10 0.60 0 180 0"]);
    assert_eq!(json(&out)["delta_deg"], 0.0);
    // A huge Δ is wrapped, not absorbed: the same solutions as Δ mod 360°.
    let at = |d: &str| {
        let out = medrob(&[
            "kin",
            "ik",
            "--robot",
            "lbr7",
            "--pose",
            "0.45 0.10 0.60 0 180 0",
            "--elbow-deg",
            d,
        ]);
        assert_eq!(out.status.code(), Some(0), "{d}: {}", text(&out.stdout));
        let j = json(&out);
        assert!(j.get("discarded_inaccurate").is_none(), "{d}: {j}");
        j["solutions"].as_array().unwrap().len()
    };
    assert_eq!(at("1e300"), at(&(1e300f64 % 360.0).to_string()));
    // Beyond ±1e200 forward kinematics would overflow: bad input, for the C-arm too.
    let out = kin_ik(
        "carm",
        &["--target", "1e308 1e308 1", "--direction", "1 0 1"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("outside ±1e200"),
        "{}",
        text(&out.stderr)
    );
    let out = kin_ik(
        "carm",
        &["--target", "1e150 3e149 1", "--direction", "1 0 1"],
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    assert!(json(&out).get("discarded_inaccurate").is_none());
    let out = kin_ik("elbow6", &["--pose", "0.45 0.10 0.60 0 180 0"]);
    assert!(json(&out).get("delta_deg").is_none());
}

#[test]
fn urdf_numbers_must_be_finite_and_xml_shallow() {
    let dir = temp_dir("urdf-numbers");
    let lbr7 = std::fs::read_to_string(root().join("assets/robots/lbr7.urdf")).unwrap();
    let first_origin = lbr7.find("<origin xyz=\"").unwrap() + "<origin xyz=\"".len();
    let first_space = first_origin + lbr7[first_origin..].find(' ').unwrap();
    let mut nan = lbr7.clone();
    nan.replace_range(first_origin..first_space, "nan");
    let f = dir.join("nan.urdf");
    std::fs::write(&f, &nan).unwrap();
    for args in [
        vec![
            "kin",
            "fk",
            "--robot",
            f.to_str().unwrap(),
            "--q",
            "0 0 0 0 0 0 0",
        ],
        vec![
            "kin",
            "ik",
            "--robot",
            f.to_str().unwrap(),
            "--pose",
            "0.4 0 0.6 0 180 0",
        ],
    ] {
        let out = medrob(&args);
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
        assert!(
            text(&out.stderr).contains("must be finite"),
            "{}",
            text(&out.stderr)
        );
    }
    // 30,000 nested elements aborted the URDF reader with a stack overflow.
    let depth = 30_000;
    let deep = format!(
        "<robot name='deep'><link name='a'/>{}{}</robot>",
        "<x>".repeat(depth),
        "</x>".repeat(depth)
    );
    let f = dir.join("deep.urdf");
    std::fs::write(&f, deep).unwrap();
    rejected(
        &["kin", "fk", "--robot", f.to_str().unwrap(), "--q", ""],
        "nested 30001 deep",
    );
    let scene = dir.join("deep.toml");
    std::fs::write(
        &scene,
        "[scene]\nname = \"deep\"\nduration_s = 1.0\n\n[[robot]]\nid = \"deep\"\nurdf = \"deep.urdf\"\n",
    )
    .unwrap();
    rejected(&["validate", scene.to_str().unwrap()], "nested");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn scene_paths_must_be_regular_files() {
    rejected(&["validate", "/dev/zero"], "not a regular file");
    rejected(&["validate", "scenes"], "is a folder");
    let dir = temp_dir("fifo");
    let fifo = dir.join("scene.toml");
    let made = Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let child = Command::new(env!("CARGO_BIN_EXE_medrob"))
            .args(["validate", fifo.to_str().unwrap()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let out = wait_bounded(child, Duration::from_secs(60), "validate on a FIFO");
        assert_eq!(out.status.code(), Some(2));
        assert!(text(&out.stderr).contains("not a regular file"));
        // Nor is a FIFO an output file: the run would block at its end.
        let out = medrob(&[
            "run",
            "scenes/two_arms.toml",
            "--report",
            fifo.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2));
        assert!(out.stdout.is_empty());
    }
    // Deeply nested TOML is refused by the parser's recursion limit, not a stack overflow.
    let deep = dir.join("deep.toml");
    std::fs::write(
        &deep,
        format!(
            "[scene]\nname = \"x\"\nduration_s = 1\nseed = {}{}\n",
            "[".repeat(100_000),
            "]".repeat(100_000)
        ),
    )
    .unwrap();
    rejected(&["validate", deep.to_str().unwrap()], "not valid TOML");
    let empty = dir.join("empty.toml");
    std::fs::write(&empty, "").unwrap();
    rejected(
        &["validate", empty.to_str().unwrap()],
        "[scene] table is missing",
    );
    let big = dir.join("big.toml");
    std::fs::write(&big, format!("# {}\n", "x".repeat(5 << 20))).unwrap();
    rejected(&["validate", big.to_str().unwrap()], "larger than");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_closed_stdout_ends_the_output_quietly() {
    for args in [
        vec!["validate", "scenes/two_arms.toml", "--print-resolved"],
        vec!["list"],
        vec!["kin", "fk", "--robot", "lbr7", "--q", "0 0 0 0 0 0 0"],
        vec![
            "run",
            "scenes/two_arms.toml",
            "--set",
            "scene.duration_s=0.2",
        ],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_medrob"))
            .args(&args)
            .current_dir(root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the reading end before medrob writes (as `| head -0` does).
        drop(child.stdout.take());
        let out = wait_bounded(child, Duration::from_secs(120), "closed stdout");
        let err = text(&out.stderr);
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "{args:?}: {err}"
        );
        assert_ne!(out.status.code(), Some(101), "{args:?}");
    }
}

#[test]
fn set_flags_do_not_shift_line_numbers() {
    // servo_out_of_range.toml has its problems on line 9; a --set that adds a key to
    // [scene] must not move them.
    let out = medrob(&[
        "validate",
        "tests/bad_scenes/servo_out_of_range.toml",
        "--set",
        "scene.floor=false",
        "--set",
        "scene.gravity_z_mps2=-9.8",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("servo_out_of_range.toml:9:11: robot[0].servo.bandwidth_hz"),
        "{err}"
    );
    // A problem in a value a flag wrote names the flag.
    let out = medrob(&[
        "validate",
        "scenes/arm_trajectory.toml",
        "--set",
        "robot[0].servo.latency_ms=1e20",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("(--set robot[0].servo.latency_ms=1e20): robot[0].servo.latency_ms = 1e20: is not shorter than the run"),
        "{err}"
    );
}

#[test]
fn validate_states_the_work() {
    let out = medrob(&["validate", "scenes/arm_trajectory.toml"]);
    let s = text(&out.stdout);
    assert!(
        s.contains("work: 10000 physics steps; with --record, 501 samples at 50 Hz"),
        "{s}"
    );
}

#[test]
fn an_interrupted_run_writes_its_report_and_a_recording_that_opens() {
    let dir = temp_dir("interrupt");
    let report = dir.join("r.json");
    let rrd = dir.join("r.rrd");
    let child = Command::new(env!("CARGO_BIN_EXE_medrob"))
        .args([
            "run",
            "scenes/arm_trajectory.toml",
            "--set",
            "scene.duration_s=100000",
            "--report",
            report.to_str().unwrap(),
            "--record",
            rrd.to_str().unwrap(),
        ])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Let it get going, then stop it as a terminal's Ctrl-C or a CI timeout would.
    let start = Instant::now();
    // The recording is written beside its name and renamed at the end: wait for that file.
    let started = || std::fs::read_dir(&dir).is_ok_and(|d| d.count() > 0);
    while !started() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = wait_bounded(child, Duration::from_secs(120), "interrupted run");
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("STOPPED EARLY (interrupted)"),
        "{}",
        text(&out.stdout)
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report written")).unwrap();
    assert_eq!(r["completed"], false);
    assert_eq!(r["stop_reason"], "interrupted");
    assert_eq!(r["metrics"]["run_completed"], 0.0);
    let ticks = r["ticks_run"].as_u64().unwrap();
    assert!(ticks > 0 && ticks < 100_000_000, "{ticks}");
    let stores = rrd_stores(&rrd);
    let (_, store) = stores
        .iter()
        .find(|(id, _)| id.kind() == rerun::StoreKind::Recording)
        .expect("a recording store");
    assert!(store.num_physical_chunks() > 0);
    let _ = std::fs::remove_dir_all(dir);
}

/// Numeric leaves of a TOML document, as `--set` key paths.
fn numeric_paths(item: &toml_edit::Item, at: String, out: &mut Vec<String>) {
    use toml_edit::{Item, Value};
    fn value(v: &Value, at: String, out: &mut Vec<String>) {
        match v {
            Value::Integer(_) | Value::Float(_) => out.push(at),
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    value(x, format!("{at}[{i}]"), out);
                }
            }
            Value::InlineTable(t) => {
                for (k, x) in t.iter() {
                    value(x, format!("{at}.{k}"), out);
                }
            }
            _ => {}
        }
    }
    let join = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match item {
        Item::Table(t) => {
            for (k, x) in t.iter() {
                numeric_paths(x, join(k), out);
            }
        }
        Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                for (k, x) in t.iter() {
                    numeric_paths(x, format!("{at}[{i}].{k}"), out);
                }
            }
        }
        Item::Value(v) => value(v, at, out),
        Item::None => {}
    }
}

/// The cheap fuzz target: every numeric value of every shipped scene replaced by each of a
/// set of extremes goes through validation without a panic; a sample of them also through
/// `medrob validate`, which must exit 0 or 2 and not hang.
#[test]
fn fuzz_every_numeric_value_of_the_shipped_scenes_with_extremes() {
    const EXTREMES: [&str; 14] = [
        "nan",
        "inf",
        "-inf",
        "0",
        "-0.0",
        "-1",
        "1e308",
        "-1e308",
        "1e-308",
        "5e-324",
        "1e39",
        "9223372036854775807",
        "1e20",
        "0.5",
    ];
    let mut total = 0;
    let mut sampled = 0;
    let mut shipped: Vec<PathBuf> = std::fs::read_dir(root().join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    shipped.sort();
    for scene in &shipped {
        let source = std::fs::read_to_string(scene).unwrap();
        let doc: toml_edit::DocumentMut = source.parse().unwrap();
        let mut paths = Vec::new();
        numeric_paths(doc.as_item(), String::new(), &mut paths);
        assert!(paths.len() > 5, "{}", scene.display());
        for p in &paths {
            for x in EXTREMES {
                let flag = format!("{p}={x}");
                let result = std::panic::catch_unwind(|| {
                    medrob::scene::load(scene, std::slice::from_ref(&flag)).map(|m| m.n_ticks)
                });
                match result {
                    Err(_) => panic!("{} --set {flag}: panicked", scene.display()),
                    Ok(Ok(ticks)) => assert!((1..=medrob::bounds::MAX_TICKS).contains(&ticks)),
                    Ok(Err(_)) => {}
                }
                total += 1;
                if total % 41 == 0 {
                    sampled += 1;
                    let child = Command::new(env!("CARGO_BIN_EXE_medrob"))
                        .args(["validate", scene.to_str().unwrap(), "--set", &flag])
                        .stdout(Stdio::piped())
                        .stderr(Stdio::piped())
                        .spawn()
                        .unwrap();
                    let out = wait_bounded(child, Duration::from_secs(60), &flag);
                    assert!(
                        matches!(out.status.code(), Some(0) | Some(2)),
                        "{flag}: {:?} {}",
                        out.status,
                        text(&out.stderr)
                    );
                }
            }
        }
    }
    assert!(
        total > 1000 && sampled > 20,
        "{total} mutations, {sampled} through the binary"
    );
}
