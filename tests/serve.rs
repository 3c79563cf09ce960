//! `medrob serve` with real OpenIGTLink clients: pyigtl's codec in the tests' Python
//! environment (`tests/python/igtl_client.py`): the tracker's poses as PLUS names them at
//! the tracker's rate, x-ray images, a target the robot reaches, a replay of the served
//! session from its log, hostile traffic, and 4 clients at 100 Hz for 60 s.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};

use crate::common::*;

/// A running `medrob serve` on a free port, its stderr collected.
struct Server {
    child: Child,
    port: u16,
    log: Arc<Mutex<Vec<String>>>,
}

impl Server {
    fn start(args: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_medrob"))
            .arg("serve")
            .args(args)
            .args(["--igtl", "127.0.0.1:0", "--paused"])
            .current_dir(root())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("medrob serve");
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel();
        let stderr = child.stderr.take().expect("stderr");
        {
            let log = Arc::clone(&log);
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                    if let Some(a) = line.strip_prefix("igtl: listening on ") {
                        let _ = tx.send(a.rsplit(':').next().and_then(|p| p.parse::<u16>().ok()));
                    }
                    log.lock().expect("log").push(line);
                }
            });
        }
        let port = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .ok()
            .flatten()
            .expect("the server says where it listens");
        Server { child, port, log }
    }

    /// Waits for the end; its exit code and log.
    fn wait(mut self) -> (Option<i32>, Vec<String>) {
        let status = self.child.wait().expect("serve ends");
        std::thread::sleep(std::time::Duration::from_millis(100));
        let log = self.log.lock().expect("log").clone();
        (status.code(), log)
    }
}

/// Runs the Python client; its JSON answer.
fn client(args: &[&str]) -> serde_json::Value {
    let out = crate::schema::python_command()
        .arg(root().join("tests/python/igtl_client.py"))
        .args(args)
        .output()
        .expect("python client");
    assert!(
        out.status.success(),
        "client {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "client output: {e}: {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn json_file(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("file")).expect("json")
}

/// The pointer's poses arrive as `PointerToTracker` TRANSFORMs, every one of the tracker's
/// 60-Hz samples (840 in 14 s) stamped with its measurement time; the served room is the
/// room `medrob run` runs (the same final digest).
#[test]
fn serve_streams_every_tracker_sample_as_plus_names_it() {
    let dir = temp_dir("serve-stream");
    let report = dir.join("served.json");
    let server = Server::start(&[
        "scenes/pointer_pivot.toml",
        "--realtime",
        "0",
        "--report",
        report.to_str().unwrap(),
    ]);
    let got = client(&[
        "receive",
        &server.port.to_string(),
        "--pivot",
        "PointerToTracker",
        "1",
        "13",
    ]);
    let (code, _) = server.wait();
    assert_eq!(code, Some(0));
    let d = &got["devices"]["PointerToTracker"];
    assert_eq!(d["type"], "TRANSFORM");
    assert_eq!(d["count"], 840);
    assert!(
        (d["max_gap_s"].as_f64().unwrap() - 1.0 / 60.0).abs() < 1e-3,
        "{d}"
    );
    assert!(d["last_s"].as_f64().unwrap() > 13.9);
    let served = json_file(&report);
    assert_eq!(served["serve"]["sent_per_client"][0], 840);
    let plain = dir.join("plain.json");
    let out = medrob(&[
        "run",
        "scenes/pointer_pivot.toml",
        "-q",
        "--report",
        plain.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(
        served["final_state_digest"],
        json_file(&plain)["final_state_digest"]
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A C-arm's shot arrives as an IMAGE of the detector's size, with its geometry.
#[test]
fn serve_sends_each_xray_as_an_image() {
    let server = Server::start(&["scenes/carm_xray.toml", "--realtime", "0", "-q"]);
    let got = client(&["receive", &server.port.to_string()]);
    let _ = server.wait();
    let images: Vec<(&String, &serde_json::Value)> = got["devices"]
        .as_object()
        .expect("devices")
        .iter()
        .filter(|(_, v)| v["type"] == "IMAGE")
        .collect();
    assert!(!images.is_empty(), "no IMAGE in {got}");
    let (name, img) = images[0];
    assert!(name.starts_with("Fluoro"), "{name}");
    let shape = img["image_shape"].as_array().expect("shape");
    assert!(
        shape.iter().filter(|n| n.as_u64().unwrap_or(0) > 1).count() == 2,
        "{shape:?}"
    );
    assert!(img["image_max"].as_f64().unwrap() > 0.0);
}

/// A POINT target for the master's input moves its tool there (within float32), and the
/// served session, replayed from the inputs it logged, ends in the same state.
#[test]
fn a_served_target_is_reached_and_the_session_replays_from_its_log() {
    let dir = temp_dir("serve-reach");
    let (report, inputs) = (dir.join("served.json"), dir.join("inputs.jsonl"));
    let server = Server::start(&[
        "scenes/replication_tremor.toml",
        "--realtime",
        "4",
        "--report",
        report.to_str().unwrap(),
        "--inputs-out",
        inputs.to_str().unwrap(),
    ]);
    let got = client(&[
        "reach",
        &server.port.to_string(),
        "Master",
        "surgeon",
        "20",
        "10",
        "-10",
    ]);
    let _ = server.wait();
    let target: Vec<f64> = got["target_mm"]
        .as_array()
        .expect("target")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let last = &got["last"];
    for k in 0..3 {
        let x = last[k][3].as_f64().unwrap();
        assert!(
            (x - target[k]).abs() < 0.01,
            "axis {k}: {x} mm against {} mm",
            target[k]
        );
    }
    let replay = dir.join("replay.json");
    let out = medrob(&[
        "run",
        "scenes/replication_tremor.toml",
        "--inputs",
        inputs.to_str().unwrap(),
        "-q",
        "--report",
        replay.to_str().unwrap(),
    ]);
    assert!(
        out.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        json_file(&report)["final_state_digest"],
        json_file(&replay)["final_state_digest"]
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A POINT target for the coil arm's `CoilTarget` input (a path task's `target.input`, in the
/// head's CT frame) moves the coil 3.6 mm, to where the plan's pose was moved by the target;
/// the coil then holds on the new target on the true head (the report's measure, against
/// the target asked), and the session replays from its log.
#[test]
fn a_served_target_moves_a_path_task_and_the_session_replays_from_its_log() {
    let dir = temp_dir("serve-retarget");
    let (report, inputs) = (dir.join("served.json"), dir.join("inputs.jsonl"));
    let server = Server::start(&[
        "scenes/tms_head.toml",
        "--realtime",
        "10",
        "--report",
        report.to_str().unwrap(),
        "--inputs-out",
        inputs.to_str().unwrap(),
    ]);
    // The plan's last waypoint in the head's CT is (-25.53, 81.21, 35.62) mm; after the
    // head's jump at 44.2 s, the coil is asked 3 mm and -2 mm off it.
    let got = client(&[
        "retarget",
        &server.port.to_string(),
        "Elbow",
        "CoilTarget",
        "46",
        "-22.53",
        "79.21",
        "35.62",
    ]);
    let _ = server.wait();
    let xyz = |k: &str| -> Vec<f64> {
        got[k]
            .as_array()
            .unwrap_or_else(|| panic!("{k} in {got}"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (before, last) = (xyz("before_mm"), xyz("last_mm"));
    let moved = (0..3)
        .map(|k| (last[k] - before[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let asked = 13f64.sqrt();
    assert!(
        (moved - asked).abs() < 0.3,
        "the coil moved {moved} mm, asked {asked} mm"
    );
    let served = json_file(&report);
    let events = served["events"].as_array().expect("events");
    assert_eq!(
        events
            .iter()
            .filter(|e| e["kind"] == "target_commanded")
            .count(),
        1,
        "{events:?}"
    );
    assert_eq!(served["passed"], true, "{}", served["expectations"]);
    assert!(
        served["metrics"]["elbow.cartesian_path.tool_to_target_p95_mm"]
            .as_f64()
            .unwrap()
            < 1.0
    );
    let replay = dir.join("replay.json");
    let out = medrob(&[
        "run",
        "scenes/tms_head.toml",
        "--inputs",
        inputs.to_str().unwrap(),
        "-q",
        "--report",
        replay.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        served["final_state_digest"],
        json_file(&replay)["final_state_digest"]
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Two tools a client could not tell apart (`ref_base` and `ref-base` are both
/// `RefBaseToTracker`) stop `serve` before it listens, naming both; a long id that stays
/// distinct is served cut to the header's 20 bytes, and said so.
#[test]
fn serve_refuses_device_names_a_client_cannot_tell_apart() {
    let dir = temp_dir("serve-names");
    let scene = |second: &str| {
        format!(
            r#"[scene]
name = "tools a client must tell apart"
duration_s = 0.2

[[body]]
id = "table"
kind = "kinematic"
shape = {{ kind = "box", size_m = [0.4, 0.4, 0.04] }}
pose = {{ xyz_m = [0.0, 0.0, 0.8] }}

[[tool]]
id = "ref_base"
body = "table"
markers_mm = [[0, 0, 0], [0, 60, 0], [-40, -35, 0], [45, -30, 0]]

[[tool]]
id = "{second}"
body = "table"
pose = {{ xyz_m = [0.1, 0.0, 0.0] }}
markers_mm = [[0, 0, 0], [0, 70, 0], [-40, -35, 0], [55, -30, 0]]

[[tracker]]
id = "camera"
kind = "optical"
pose = {{ xyz_m = [0.0, -1.0, 2.0], rpy_deg = [-150, 0, 0] }}
"#
        )
    };
    let clash = dir.join("clash.toml");
    std::fs::write(&clash, scene("ref-base")).expect("write");
    let out = medrob(&["serve", clash.to_str().unwrap(), "--igtl", "127.0.0.1:0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "tool `ref_base` and tool `ref-base` would both be sent as `RefBaseToTracker`"
        ),
        "{err}"
    );
    assert!(!err.contains("listening"), "{err}");
    let long = dir.join("long.toml");
    std::fs::write(&long, scene("a_very_long_reference_frame")).expect("write");
    let out = medrob(&[
        "serve",
        long.to_str().unwrap(),
        "--igtl",
        "127.0.0.1:0",
        "--realtime",
        "0",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("`AVeryLongReferenceFrameToTracker` is sent as `AVeryLongReferenceFr`"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Every shipped scene serves every tool, robot and image view under its full name.
#[test]
fn every_shipped_scene_serves_its_devices_under_full_names() {
    let mut scenes: Vec<_> = std::fs::read_dir(root().join("scenes"))
        .expect("scenes")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    let mut cut = Vec::new();
    for p in scenes {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let served = medrob::serve::served_names(&load(&name, &[])).expect(&name);
        cut.extend(served.cut.iter().map(|c| format!("{name}: {c}")));
    }
    assert!(cut.is_empty(), "{cut:#?}");
}

/// A wrong CRC, a header announcing 4 GB, an unknown type, half a message and a burst of
/// 100 connects each close their connection with a logged reason, and a client after them
/// is served.
#[test]
fn hostile_traffic_closes_its_connection_and_the_room_serves_the_others() {
    let server = Server::start(&["scenes/pointer_pivot.toml", "--set", "scene.duration_s=600"]);
    let got = client(&["hostile", &server.port.to_string()]);
    let (_, log) = server.wait();
    let results: Vec<&str> = got["results"]
        .as_array()
        .expect("results")
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    assert!(
        results.iter().all(|r| r.ends_with(": closed")),
        "{results:?}"
    );
    assert!(got["burst_refused"].as_u64().unwrap() >= 70, "{got}");
    assert_eq!(got["good_client_messages"], 20);
    let text = log.join("\n");
    for reason in [
        "wrong CRC on a TRANSFORM message",
        "announcing a body of 4294967296 bytes",
        "unknown message type `NOSUCHTYPE`",
        "half a message (30 of 58 bytes)",
        "more than 20 connections in a second",
    ] {
        assert!(text.contains(reason), "no `{reason}` in the log:\n{text}");
    }
}

/// 4 clients, each sending a target at 100 Hz and reading everything, for 60 s in real
/// time: every message the server queued reached every client (none lost on loopback).
#[test]
fn four_clients_at_100_hz_for_60_s_lose_no_message() {
    let dir = temp_dir("serve-load");
    let report = dir.join("served.json");
    let server = Server::start(&[
        "scenes/tms_head.toml",
        "--set",
        "scene.duration_s=70",
        "--realtime",
        "1",
        "-q",
        "--report",
        report.to_str().unwrap(),
    ]);
    let got = client(&["load", &server.port.to_string(), "4", "100", "60"]);
    let _ = server.wait();
    let served = json_file(&report);
    let sent = served["serve"]["sent_per_client"]
        .as_array()
        .expect("per client");
    let clients = got["clients"].as_array().expect("clients");
    assert_eq!(clients.len(), 4);
    for (k, c) in clients.iter().enumerate() {
        assert_eq!(c["received"], sent[k], "client {k}: {c}");
        assert!(c["sent"].as_u64().unwrap() >= 5900, "client {k} sent {c}");
        assert!(c["max_gap_s"].as_f64().unwrap() < 0.0171, "client {k}: {c}");
    }
    eprintln!(
        "load: {} per client received ({:.1} msg/s), {} sent by each; delivery delay above the smallest p50 {:.2} ms, p95 {:.2} ms, max {:.2} ms; server lag max {:.2} ms, {} late steps",
        clients[0]["received"],
        clients[0]["rate_hz"].as_f64().unwrap_or(0.0),
        clients[0]["sent"],
        clients[0]["delay_ms_p50"].as_f64().unwrap_or(0.0),
        clients[0]["delay_ms_p95"].as_f64().unwrap_or(0.0),
        clients[0]["delay_ms_max"].as_f64().unwrap_or(0.0),
        served["serve"]["max_lag_s"].as_f64().unwrap() * 1e3,
        served["serve"]["late_steps"]
    );
    assert_eq!(served["serve"]["closed"].as_array().map(Vec::len), Some(0));
    let _ = std::fs::remove_dir_all(dir);
}
