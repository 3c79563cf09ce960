//! The sensed room: the breathing phantom scene and its expectations (and that each fails
//! when its cause is removed), the tracker's timing and visibility rules of spec
//! registration.md TV-TRK-3 in the simulated room, a controller driven by a hand-filled
//! inbox, and a probe fed scripted events.

use std::path::Path;

use medrob::engine::Simulation;
use medrob::events::{RunEvent, Touched};
use medrob::ids::{BodyId, RobotId, SensorId};
use medrob::output::probes::Probes;
use medrob::sensors::Reading;

use crate::common::*;

#[test]
fn breathing_phantom_meets_its_expectations() {
    let r = run_model(&load("breathing_phantom.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    // The physical meaning behind them.
    assert!(
        metric(&r, "camera.marker_error_rms_mm") > 0.05,
        "noise is there"
    );
    assert_eq!(metric(&r, "camera.occlusions"), 2.0);
    assert_eq!(metric(&r, "xray.exposures"), 12.0);
    assert_eq!(metric(&r, "xray.fiducials_missed"), 0.0);
    assert_eq!(metric(&r, "camera.probe.samples_lost"), 0.0);
    // 60 Hz and 5 ms: a tool reading is at most one period plus the latency old.
    assert!(metric(&r, "camera.probe.staleness_max_ms") <= 1000.0 / 60.0 + 5.0 + 1.0);
    // R1's tumour moves ~10 mm SI (A0 = 10 mm, ±15 % per cycle); the 2 mm LR shift moves
    // the whole patient.
    let si = metric(&r, "patient.tumour_si_excursion_mm");
    assert!((8.0..14.0).contains(&si), "{si}");
    assert!((metric(&r, "patient_torso.displacement_m") - 0.002).abs() < 3e-4);
    let occluded: Vec<&str> = r
        .events
        .iter()
        .filter(|e| e.kind == "marker_occluded")
        .map(|e| e.message.as_str())
        .collect();
    assert!(
        occluded
            .iter()
            .all(|m| m.contains("skin_3") || m.contains("skin_4")),
        "{occluded:?}"
    );
    for e in r.events.iter().filter(|e| e.kind.starts_with("marker_")) {
        assert!(e.t_s > 20.0 && e.t_s < 25.0, "{e:?}");
    }
}

#[test]
fn each_phantom_expectation_fails_when_its_cause_is_removed() {
    // No occluding move: the arm stays parked.
    let parked = "task[0].waypoints[1].q_deg=[-51.7, 95.6, -28.2, 139.6, 98.4, -113.9]";
    let r = run_model(&load("breathing_phantom.toml", &[parked]));
    assert_eq!(failed(&r), ["camera.occlusions"], "{}", r.summary());
    assert_eq!(r.exit_code(), 1);
    // Ten times the noise of the tracker and of the imager.
    let r = run_model(&load(
        "breathing_phantom.toml",
        &[
            "tracker[0].noise_lateral_mm=0.4",
            "tracker[0].noise_depth_mm=0.8",
            "imager[0].noise_mm=1.5",
        ],
    ));
    assert_eq!(
        failed(&r),
        [
            "camera.marker_error_rms_mm",
            "camera.probe.tip_error_rms_mm",
            "xray.fiducial_error_max_mm"
        ],
        "{}",
        r.summary()
    );
}

#[test]
fn the_phantom_breathes_r0_or_a_recorded_trace() {
    let r0 = run_model(&load(
        "breathing_phantom.toml",
        &["patient.breathing.preset=R0"],
    ));
    assert!(r0.passed, "{}", r0.summary());
    // R0: 20 mm peak-to-peak sine driver, tumour SI amplitude 10 mm per nominal excursion
    // → 10 mm, plus the heartbeat's 0.5 mm.
    let si = metric(&r0, "patient.tumour_si_excursion_mm");
    assert!((si - 10.0).abs() < 0.6, "{si}");
    let trace = run_model(&load(
        "breathing_phantom.toml",
        &["patient.breathing.trace=../assets/traces/r1_seed7.csv"],
    ));
    assert!(trace.passed, "{}", trace.summary());
    assert_ne!(
        metric(&trace, "patient.tumour_si_excursion_mm"),
        metric(&r0, "patient.tumour_si_excursion_mm")
    );
}

/// The spec's primary noise model: markers projected into both 2000 px cameras, pixel noise
/// chosen for the configured 3-D RMS at the convergence depth, midpoint triangulation.
#[test]
fn the_pixel_noise_model_gives_the_configured_accuracy() {
    let r = run_model(&load(
        "breathing_phantom.toml",
        &["tracker[0].noise_model=\"pixel\""],
    ));
    assert!(r.passed, "{}", r.summary());
    let rms = metric(&r, "camera.marker_error_rms_mm");
    // ≈ 0.098 mm configured at 1.5 m; the markers are about 1.55 m away.
    assert!((0.08..0.13).contains(&rms), "{rms}");
    let coarse = run_model(&load(
        "breathing_phantom.toml",
        &[
            "tracker[0].noise_model=\"pixel\"",
            "tracker[0].pixel_noise_px=2.0",
        ],
    ));
    assert!(metric(&coarse, "camera.marker_error_rms_mm") > 5.0 * rms);
}

#[test]
fn the_phantom_is_deterministic_and_a_clone_resumes_to_the_same_end() {
    let model = load(
        "breathing_phantom.toml",
        &[
            "scene.duration_s=24.0",
            "tracker[0].dropout_probability=0.02",
        ],
    );
    let a = run_model(&model);
    let b = run_model(&model);
    assert_eq!(a.deterministic_part(), b.deterministic_part());
    assert!(metric(&a, "camera.dropouts") > 0.0);
    let mut sim = Simulation::new(model.clone());
    let mut probes = Probes::for_model(&model);
    probes.observe(&sim.view());
    let half = 20_500; // during the occlusion, with samples in flight
    for _ in 0..half {
        sim.step();
        probes.observe(&sim.view());
    }
    let (mut sim2, mut probes2) = (sim.clone(), probes.clone());
    assert_eq!(sim.state(), sim2.state());
    for _ in half..model.n_ticks {
        sim.step();
        probes.observe(&sim.view());
        sim2.step();
        probes2.observe(&sim2.view());
    }
    assert_eq!(sim.digest(), sim2.digest());
    assert_eq!(sim.state(), sim2.state());
    // Debug formatting compares NaN metrics (checks after the end) as equal.
    assert_eq!(
        format!("{:?}", probes.finish(&sim.view(), true)),
        format!("{:?}", probes2.finish(&sim2.view(), true))
    );
}

/// A camera at the origin looking along +z, a tool on a kinematic carrier 1.5 m away moving
/// along x at 100 mm/s, and optionally a blocker that slides in front of it.
fn tv_trk_3_scene(extra: &str, end_x: f64, duration_s: f64) -> medrob::model::Model {
    let speed = 0.1;
    let text = format!(
        r#"
[scene]
name = "TV-TRK-3"
duration_s = {duration_s}
physics_hz = 1000
floor = false
gravity_z_mps2 = 0.0

[[body]]
id = "carrier"
kind = "kinematic"
shape = {{ kind = "box", size_m = [0.02, 0.02, 0.02] }}
pose = {{ xyz_m = [-0.1, 0.0, 1.5] }}
motion = {{ kind = "waypoints", points = [
  {{ t_s = 0.0, xyz_m = [-0.1, 0.0, 1.5] }},
  {{ t_s = {t_end}, xyz_m = [{end_x}, 0.0, 1.5] }},
] }}

[[tool]]
id = "pointer"
body = "carrier"
markers_mm = [[0, 0, -30], [0, 50, -30], [40, -20, -30], [-40, -20, -30]]

[[tracker]]
id = "cam"
kind = "optical"
pose = {{ xyz_m = [0.0, 0.0, 0.0] }}
rate_hz = 100
latency_ms = 5
noise_lateral_mm = 0
noise_depth_mm = 0
{extra}
"#,
        t_end = (end_x + 0.1) / speed,
    );
    medrob::scene::load_str(&text, Path::new("tv_trk_3.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"))
}

fn events_of(model: &medrob::model::Model) -> Vec<(u64, String)> {
    let r = run_model(model);
    r.events.iter().map(|e| (e.tick, e.kind.clone())).collect()
}

#[test]
fn tv_trk_3_a_blocker_hides_the_tool_within_one_sample() {
    // The blocker jumps into the sight lines between t = 0.995 s and 1.0 s: the sample of
    // tick 1000 (the first after it) reports the tool missing, in the step of tick 1000.
    let blocker = r#"
[[body]]
id = "blocker"
kind = "kinematic"
shape = { kind = "box", size_m = [0.3, 0.3, 0.02] }
pose = { xyz_m = [2.0, 0.0, 0.75] }
motion = { kind = "waypoints", points = [
  { t_s = 0.995, xyz_m = [2.0, 0.0, 0.75] },
  { t_s = 1.0, xyz_m = [0.0, 0.0, 0.75] },
  { t_s = 1.5, xyz_m = [0.0, 0.0, 0.75] },
  { t_s = 1.505, xyz_m = [2.0, 0.0, 0.75] },
] }
"#;
    let model = tv_trk_3_scene(blocker, 0.1, 2.0);
    let r = run_model(&model);
    // The last sight before the blocker is the sample of tick 990; the first after it, of
    // tick 1510, arrives 5 ticks later: the tool's reading is then 525 ms old.
    let stale = metric(&r, "cam.pointer.staleness_max_ms");
    assert!((stale - 525.0).abs() <= 1.0, "{stale}");
    assert_eq!(metric(&r, "cam.pointer.samples_lost"), 51.0);
    let ev = events_of(&model);
    let lost: Vec<u64> = ev
        .iter()
        .filter(|e| e.1 == "tool_lost")
        .map(|e| e.0)
        .collect();
    let found: Vec<u64> = ev
        .iter()
        .filter(|e| e.1 == "tool_found")
        .map(|e| e.0)
        .collect();
    assert_eq!(lost, [1001], "{ev:?}");
    // Gone at 1.505 s: the sample of tick 1510 sees it again.
    assert_eq!(found, [1511], "{ev:?}");
    assert!(ev.iter().all(|e| e.1 != "tool_lost" || e.0 == 1001));
}

#[test]
fn tv_trk_3_a_tool_leaving_the_working_volume_is_reported_missing() {
    // ±25° at 1.5 m is ±0.70 m; the markers reach 40 mm beyond the carrier.
    let ev = events_of(&tv_trk_3_scene("", 1.0, 11.0));
    let lost: Vec<u64> = ev
        .iter()
        .filter(|e| e.1 == "tool_lost")
        .map(|e| e.0)
        .collect();
    assert_eq!(lost.len(), 1, "{ev:?}");
    let x_at_loss = -0.1 + 0.1 * (lost[0] as f64 / 1000.0);
    let edge = 1.47 * 25f64.to_radians().tan();
    // Lost when the second-to-last marker leaves (fewer than 3 seen).
    assert!(
        x_at_loss > edge - 0.05 && x_at_loss < edge + 0.05,
        "{x_at_loss} vs {edge}"
    );
}

#[test]
fn tv_trk_3_a_tool_at_100_mm_per_s_with_5_ms_latency_lags_by_half_a_millimetre() {
    let model = tv_trk_3_scene("", 0.1, 2.0);
    let mut sim = Simulation::new(model.clone());
    let cam = SensorId::from_index(0);
    let mut truth_tip = Vec::new();
    let mut checked = 0;
    for _ in 0..1500 {
        let view = sim.view();
        let (world_from_tool, _) = view.tool_pose(medrob::ids::ToolId(0));
        truth_tip.push((world_from_tool * model.tools[0].tip_in_tool).x);
        sim.step();
        let view = sim.view();
        if let Some(d) = view.delivered(cam)
            && d.available_at + 1 == view.tick()
            && let Reading::Tracked(f) = &d.value
        {
            let reported = f.tools[0].as_ref().expect("the tool is in sight").tip.x;
            // What the controller has at the delivery tick against the truth then.
            let lag_mm = (truth_tip[d.available_at as usize] - reported) * 1e3;
            assert!((lag_mm - 0.5).abs() < 1e-3, "lag {lag_mm} mm");
            assert_eq!(d.available_at - d.measured_at, 5);
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}

#[test]
fn a_controller_reads_only_its_hand_filled_inbox() {
    use medrob::clock::Stamped;
    use medrob::control::stack::PlanCorrection;
    use medrob::control::{Command, ExecInput, Executor, Inbox, TaskTime};
    use medrob::model::TaskKind;
    let plain = PlanCorrection::default();
    let model = load("arm_cartesian.toml", &[]);
    let task = &model.tasks[0];
    let TaskKind::Cartesian(plan) = &task.kind else {
        panic!("arm_cartesian's task is a tool path")
    };
    let robot = &model.robots[task.device.index()];
    let q0 = robot.initial_q.clone();
    let mut out = Command {
        joint: vec![0.0; q0.len()],
        ..Command::default()
    };
    // No encoder reading yet: no set-point.
    let empty = [None];
    let inbox = Inbox {
        latest: &empty,
        encoder_of: &[0],
        tool_seen_at: &[],
        stages: &[],
        outputs: &[],
        switches: &[],
        targets: &[],
    };
    let now = TaskTime { tick: 0, t_s: 0.0 };
    let id = medrob::ids::TaskId(0);
    let mut st = Default::default();
    plan.update(
        id,
        (task.device, robot),
        &mut st,
        &ExecInput {
            inbox: &inbox,
            now,
            correction: &plain,
        },
        &mut out,
    );
    assert!(!out.fresh);
    // The encoders at the initial joints, at t = 0: the path starts at the initial tool
    // pose, so the set-point is the initial configuration.
    let latest = [Some(Stamped {
        measured_at: 0,
        available_at: 0,
        value: Reading::Joints(q0.clone()),
    })];
    let inbox = Inbox {
        latest: &latest,
        encoder_of: &[0],
        tool_seen_at: &[],
        stages: &[],
        outputs: &[],
        switches: &[],
        targets: &[],
    };
    plan.update(
        id,
        (task.device, robot),
        &mut st,
        &ExecInput {
            inbox: &inbox,
            now,
            correction: &plain,
        },
        &mut out,
    );
    assert!(out.fresh && out.events.is_empty());
    for (a, b) in out.joint.iter().zip(&q0) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {q0:?}", out.joint);
    }
    // A corrected plan: the executor solves for the planned pose moved by the correction.
    let shifted = PlanCorrection {
        world_from_plan: nalgebra::Isometry3::translation(0.002, -0.001, 0.0),
        revision: 1,
        ..PlanCorrection::default()
    };
    plan.update(
        id,
        (task.device, robot),
        &mut st,
        &ExecInput {
            inbox: &inbox,
            now,
            correction: &shifted,
        },
        &mut out,
    );
    assert!(out.fresh);
    let mut want = vec![0.0; q0.len()];
    let target = shifted.world_from_plan * plan.pose_at(0.0);
    // At t = 0 the redundancy is the initial configuration's.
    let (delta, _, _, flags) = st.delta_plan.expect("planned at the first update");
    medrob::control::solve::tool_ik(robot, &target, &q0, delta, flags, &mut want).unwrap();
    assert_eq!(out.joint, want);
    assert!(out.joint.iter().zip(&q0).any(|(a, b)| (a - b).abs() > 1e-6));
    // The staleness a controller watches: ticks since the tool was last measured.
    let seen = [Vec::new(), vec![Some(100), None]];
    let inbox = Inbox {
        latest: &latest,
        encoder_of: &[0],
        tool_seen_at: &seen,
        stages: &[],
        outputs: &[],
        switches: &[],
        targets: &[],
    };
    assert_eq!(inbox.tool_age(SensorId(1), 0, 130), Some(30));
    assert_eq!(inbox.tool_age(SensorId(1), 1, 130), None, "never measured");
    assert_eq!(inbox.tool_age(SensorId(0), 0, 130), None, "not a tracker");
    assert!(inbox.encoders(RobotId(0)).is_some());
}

#[test]
fn a_probe_counts_the_scripted_contact_events_it_is_fed() {
    let model = load("two_arms.toml", &[]);
    let sim = Simulation::new(model.clone());
    let mut probes = Probes::for_model(&model);
    let script = [
        RunEvent::ContactStarted {
            robot: RobotId(0),
            other: Touched::Body(BodyId(1)),
        },
        RunEvent::ContactStarted {
            robot: RobotId(1),
            other: Touched::Floor,
        },
        RunEvent::ContactStarted {
            robot: RobotId(0),
            other: Touched::Robot(RobotId(1)),
        },
        RunEvent::ContactEnded {
            robot: RobotId(0),
            other: Touched::Body(BodyId(1)),
        },
    ];
    probes.observe(&sim.view().with_events(&script));
    let done = probes.finish(&sim.view(), true);
    let m = &done.metrics;
    assert_eq!(m["contacts_robot_body"], 2.0);
    assert_eq!(m["contacts_robot_robot"], 1.0);
    assert_eq!(m["lbr.contacts_robot_body"], 1.0);
    assert_eq!(m["elbow.contacts_robot_body"], 1.0);
    assert_eq!(m[&format!("{}.robot_contacts", model.bodies[1].id)], 1.0);
    assert_eq!(done.events.len(), 4);
    assert_eq!(done.events[3].kind, "contact_ended");
}

#[test]
fn an_imager_on_request_exposes_only_when_asked() {
    let text = r#"
[scene]
name = "imager on request"
duration_s = 3.0

[patient]
anatomy = "shipped:chest"
pose = { xyz_m = [0.0, 0.0, 0.75] }
breathing = { preset = "R0" }

[[imager]]
id = "xray"
kind = "stereo_xray"
isocenter_m = [0.09, 0.04, 0.87]
on_request = true
latency_ms = 0
"#;
    let model = medrob::scene::load_str(text, Path::new("on_request.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let xray = SensorId::from_index(0);
    let mut sim = Simulation::new(model.clone());
    let mut exposures = Vec::new();
    for tick in 0..model.n_ticks {
        if tick == 1000 || tick == 2500 {
            sim.request(xray);
        }
        let report = sim.step();
        for e in &report.events {
            if let RunEvent::XrayTaken { fiducials_seen, .. } = e {
                assert_eq!(*fiducials_seen, Some(3));
                exposures.push(tick);
            }
        }
    }
    // Exposed in the step after the request, and never otherwise.
    assert_eq!(exposures, [1000, 2500]);
    let both = medrob::scene::load_str(
        &text.replace("on_request = true", "on_request = true\nperiod_s = 2.0"),
        Path::new("both.toml"),
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(
        both.contains("give period_s or on_request = true, not both"),
        "{both}"
    );
}

/// The floor is an unbounded half-space: a link lowered onto it is a contact, found from the
/// link's lowest point, and lifting it ends the contact.
#[test]
fn a_link_lowered_onto_the_floor_touches_it() {
    let text = r#"
[scene]
name = "floor contact"
duration_s = 4.0

[[robot]]
id = "arm"
urdf = "shipped:elbow6"
initial_q_deg = [0, 60, 0, 0, 0, 0]

[[task]]
device = "arm"
executor = "joint_trajectory"
waypoints = [
  { t_s = 1.5, q_deg = [0, 100, 0, 0, 0, 0], hold_s = 0.5 },
  { t_s = 3.5, q_deg = [0, 60, 0, 0, 0, 0] },
]
"#;
    let model = medrob::scene::load_str(text, Path::new("floor.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let r = run_model(&model);
    let kinds: Vec<(&str, &str)> = r
        .events
        .iter()
        .map(|e| (e.kind.as_str(), e.message.as_str()))
        .collect();
    assert_eq!(
        kinds,
        [
            ("contact_started", "robot `arm` touches the floor"),
            ("contact_ended", "robot `arm` no longer touches the floor")
        ],
        "{kinds:?}"
    );
    assert_eq!(metric(&r, "contacts_robot_body"), 1.0);
    let t: Vec<f64> = r.events.iter().map(|e| e.t_s).collect();
    assert!(
        t[0] > 0.5 && t[0] < 1.5 && t[1] > 2.0 && t[1] < 3.5,
        "{t:?}"
    );
}

/// The view's queries on the room: a segment cast down onto the table hits its top, the
/// hit names the table; excluding it, the cast reaches the floor; the exact distance from
/// the arm (every link) to the table is positive and shrinks when a link is lowered towards
/// it.
#[test]
fn ray_casts_and_distances_name_what_they_meet() {
    use medrob::sim::Entity;
    let model = load("arm_trajectory.toml", &[]);
    let mut sim = Simulation::new(model.clone());
    let table = Entity::Body(BodyId(0));
    let from = nalgebra::Point3::new(0.55, -0.75, 1.5);
    let to = nalgebra::Point3::new(0.55, -0.75, -0.5);
    // Before the first step (every collider tested) and after it (rapier's broad phase).
    let before = sim.view().world().cast_segment(&from, &to, None);
    sim.step();
    let world = sim.view().world();
    for hit in [before, world.cast_segment(&from, &to, None)] {
        let hit = hit.expect("the table is below");
        assert_eq!(hit.entity, table);
        assert!((hit.point.z - 0.7).abs() < 1e-5, "{:?}", hit.point);
        assert!((hit.fraction - 0.4).abs() < 1e-5);
    }
    let past = world
        .cast_segment(&from, &to, Some(table))
        .expect("the floor is below the table");
    assert_eq!(past.entity, Entity::Floor);
    assert!(past.point.z.abs() < 1e-5);
    assert!(
        world
            .cast_segment(&from, &nalgebra::Point3::new(0.55, -0.75, 1.0), None)
            .is_none()
    );
    let arm = Entity::whole_robot(RobotId(0));
    let d0 = world.distance(arm, table).expect("both have shapes");
    assert!(d0 > 0.01 && d0.is_finite(), "{d0}");
    let lowered = load(
        "arm_trajectory.toml",
        &["robot[0].initial_q_deg=[-55, 60, 0, 60, 0, 0, 0]"],
    );
    let sim2 = Simulation::new(lowered.clone());
    let d1 = sim2
        .view()
        .world()
        .distance(arm, table)
        .expect("both have shapes");
    assert!(d1 < d0, "lowered towards the table: {d1} vs {d0}");
}

fn event_times(r: &medrob::output::report::Report, kind: &str) -> Vec<f64> {
    r.events
        .iter()
        .filter(|e| e.kind == kind)
        .map(|e| e.t_s)
        .collect()
}

#[test]
fn image_guided_corrects_the_shift_at_the_next_image_and_holds_while_the_reference_is_hidden() {
    let model = load("image_guided.toml", &[]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    // Shift at 12 s, images every 5 s with 0.2 s processing: corrected when the 15 s image
    // is delivered, and by its 3 mm (within the localisation noise).
    let corrected = event_times(&r, "plan_corrected");
    assert_eq!(corrected.len(), 1);
    assert!((corrected[0] - 15.2).abs() < 0.01, "{corrected:?}");
    assert_eq!(event_times(&r, "plan_registered").len(), 1);
    // The uncorrected 3 mm is in the error until then.
    assert!(metric(&r, "elbow.cartesian_path.target_error_max_mm") > 2.9);
    // Held before the first tracker sample, and for the hand in front of the reference.
    let holds = event_times(&r, "safety_hold");
    let released = event_times(&r, "safety_released");
    assert_eq!(
        (holds.len(), released.len()),
        (2, 2),
        "{holds:?} {released:?}"
    );
    assert!(
        holds[0] < 0.01 && (30.5..31.5).contains(&holds[1]),
        "{holds:?}"
    );
    assert!((33.0..34.0).contains(&released[1]), "{released:?}");
    // The plan's clock stands still while the arm is held: it resumes where it stopped,
    // without a catch-up jump (a plan that ran on would be ~10 mm ahead at the release).
    assert!(metric(&r, "elbow.tool_position_error_max_mm") < 5.0);
    // While held the arm does not move.
    let mut sim = Simulation::new(model.clone());
    let at = |tick: u64, sim: &mut Simulation| {
        while sim.view().tick() < tick {
            sim.step();
        }
        sim.view().joints(RobotId(0)).to_vec()
    };
    let (a, b) = (at(31_500, &mut sim), at(32_900, &mut sim));
    assert_eq!(a, b);
    let c = at(34_000, &mut sim);
    assert!(
        a.iter().zip(&c).any(|(x, y)| (x - y).abs() > 1e-4),
        "moves again"
    );
}

#[test]
fn image_guided_fails_when_its_causes_are_removed() {
    // A threshold above the shift: never corrected, 3 mm off at the end.
    let r = run_model(&load(
        "image_guided.toml",
        &["task.0.image_guided.threshold_mm=4"],
    ));
    assert_eq!(
        failed(&r),
        [
            "elbow.cartesian_path.corrections",
            "elbow.cartesian_path.target_error_final_mm"
        ]
    );
    assert!((metric(&r, "elbow.cartesian_path.target_error_final_mm") - 3.0).abs() < 0.05);
    // A shift beyond ε_stop: halted at the first image after it (TV-40 D).
    let r = run_model(&load(
        "image_guided.toml",
        &["patient.shift.0.xyz_mm=[6,0,0]"],
    ));
    assert!(failed(&r).contains(&"elbow.cartesian_path.plan_halted".to_string()));
    assert_eq!(event_times(&r, "plan_halted"), [15.201]);
    // Stale data tolerated for 5 s: the hand does not hold the arm.
    let r = run_model(&load(
        "image_guided.toml",
        &["task.0.hold_when_stale.max_age_ms=5000"],
    ));
    assert_eq!(failed(&r), ["elbow.cartesian_path.safety_holds"]);
}

const LINAC: &str = "linac.cartesian_path";

fn lm(r: &medrob::output::report::Report, m: &str) -> f64 {
    metric(r, &format!("{LINAC}.{m}"))
}

#[test]
fn radiosurgery_scenes_meet_their_expectations_and_the_beam_is_never_on_with_stale_data() {
    for scene in [
        "radiosurgery_lung.toml",
        "radiosurgery_lung_occluded.toml",
        "radiosurgery_lung_trace.toml",
        "radiosurgery_lung_calibrated.toml",
    ] {
        let r = run_model(&load(scene, &[]));
        assert!(r.passed, "{scene}: {}", r.summary());
        // Checked over every tick of the run.
        assert_eq!(lm(&r, "beam_on_stale_ticks"), 0.0, "{scene}");
        assert_eq!(lm(&r, "xray_exposures"), 24.0, "{scene}");
        // Training first: the beam stays off until the model exists, then comes on.
        let on = event_times(&r, "beam_on");
        assert!(on[0] > 30.0, "{scene}: {on:?}");
        // The dose proxy is ordered and bounded by the beam-on time.
        let (d1, d2, d3) = (
            lm(&r, "dose_within_1mm_s"),
            lm(&r, "dose_within_2mm_s"),
            lm(&r, "dose_within_3mm_s"),
        );
        assert!(
            d1 <= d2 && d2 <= d3 && d3 <= lm(&r, "beam_on_s") + 1e-9,
            "{scene}"
        );
    }
}

#[test]
fn the_hidden_marker_switches_the_beam_off_and_on_again() {
    let r = run_model(&load("radiosurgery_lung_occluded.toml", &[]));
    let hidden = event_times(&r, "marker_occluded");
    let seen = event_times(&r, "marker_visible");
    assert_eq!((hidden.len(), seen.len()), (1, 1), "{hidden:?} {seen:?}");
    let lost = seen[0] - hidden[0];
    assert!((9.0..13.0).contains(&lost), "hidden for {lost} s");
    // The beam was off over the whole occlusion and on again after it.
    let on = event_times(&r, "beam_on");
    assert!(on.iter().any(|&t| t > seen[0]), "{on:?}");
    assert!(!on.iter().any(|&t| t > hidden[0] && t < seen[0]), "{on:?}");
    let reasons: Vec<&str> = r
        .events
        .iter()
        .filter(|e| e.kind == "beam_off")
        .map(|e| e.message.as_str())
        .collect();
    assert!(
        reasons.iter().any(|m| m.contains("the arm moves")),
        "{reasons:?}"
    );
}

#[test]
fn the_beam_is_never_on_while_the_surrogate_is_stale_over_20_seeds() {
    for seed in 0..20 {
        let s = format!("scene.seed={seed}");
        let r = run_model(&load("radiosurgery_lung_occluded.toml", &[&s]));
        assert!(r.completed, "seed {seed}");
        assert_eq!(lm(&r, "beam_on_stale_ticks"), 0.0, "seed {seed}");
        assert!(
            lm(&r, "beam_on_s") > 20.0,
            "seed {seed}: the beam must also be on"
        );
    }
}

#[test]
fn each_method_is_needed_prediction_velocity_and_model_updates() {
    // Without prediction the tracking error and the prediction measure fail.
    let r = run_model(&load(
        "radiosurgery_lung.toml",
        &["controller.prediction.method=none"],
    ));
    let f = failed(&r);
    assert!(
        f.contains(&format!("{LINAC}.tracking_error_rms_mm")),
        "{f:?}"
    );
    assert!(
        f.contains(&format!("{LINAC}.prediction_relative_rms")),
        "{f:?}"
    );
    // Without the velocity feature the tumour's lag behind the skin is not modelled.
    let r = run_model(&load(
        "radiosurgery_lung.toml",
        &["controller.velocity=false"],
    ));
    assert!(!r.passed);
    assert!(lm(&r, "tracking_error_rms_mm") > 1.0);
    // On the drifting irregular trace, a frozen model falls behind.
    let r = run_model(&load(
        "radiosurgery_lung_trace.toml",
        &["controller.update=false"],
    ));
    let f = failed(&r);
    assert!(
        f.contains(&format!("{LINAC}.tracking_error_rms_mm")),
        "{f:?}"
    );
}

#[test]
fn the_latency_calibration_measures_the_drive_and_the_horizon_follows() {
    let r = run_model(&load("radiosurgery_lung_calibrated.toml", &[]));
    // The drive's latency: one 50-ms control period of interpolation, 30 ms of command
    // latency and the 1/ω = 20 ms lag of its 8-Hz bandwidth.
    let measured = lm(&r, "device_latency_measured_ms");
    assert!((85.0..=120.0).contains(&measured), "{measured}");
    let at = event_times(&r, "latency_calibrated");
    assert_eq!(at.len(), 1, "one calibration: {at:?}");
    // After the first model (30 s) and a 20-s window of corrected motion.
    assert!(at[0] >= 50.0 && at[0] < 70.0, "{at:?}");
    // It follows the drive: 50 ms more servo latency, 50 ms more measured.
    let slower = run_model(&load(
        "radiosurgery_lung_calibrated.toml",
        &["robot[0].servo.latency_ms=80"],
    ));
    let more = lm(&slower, "device_latency_measured_ms") - measured;
    assert!((more - 50.0).abs() < 5.0, "{more}");
    // Without it, the scene's 50-ms guess stands and the tracking is worse.
    let without = run_model(&load(
        "radiosurgery_lung_calibrated.toml",
        &["controller.latency_calibration.window_s=600"],
    ));
    assert_eq!(
        without
            .metrics
            .get(&format!("{LINAC}.device_latency_measured_ms"))
            .copied(),
        Some(None),
        "reported, without a value"
    );
    assert!(
        lm(&without, "tracking_error_rms_mm") > lm(&r, "tracking_error_rms_mm") * 1.1,
        "{} vs {}",
        lm(&without, "tracking_error_rms_mm"),
        lm(&r, "tracking_error_rms_mm")
    );
    assert!(failed(&without).contains(&format!("{LINAC}.tracking_error_rms_mm")));
}

#[test]
fn prediction_cuts_the_tracking_error_to_a_quarter_on_r0_and_lowers_it_on_r1() {
    // R0, the pure sinusoid of control spec TV-41, in the room without heartbeat and with
    // near-noiseless sensors: what is left is the latency prediction removes.
    let clean = [
        "patient.breathing.preset=R0",
        "patient.heart_rate_hz=0",
        "tracker[0].noise_lateral_mm=0.001",
        "tracker[0].noise_depth_mm=0.001",
        "imager[0].noise_mm=0.01",
    ];
    let with = |method: &str, extra: &[&str]| {
        let m = format!("controller.prediction.method={method}");
        let mut o: Vec<&str> = extra.to_vec();
        o.push(&m);
        lm(
            &run_model(&load("radiosurgery_lung.toml", &o)),
            "tracking_error_rms_mm",
        )
    };
    let (p, n) = (with("wlms", &clean), with("none", &clean));
    assert!(p <= 0.25 * n, "R0: {p} vs {n}");
    let (p, n) = (with("wlms", &[]), with("none", &[]));
    assert!(p < n, "R1: {p} vs {n}");
}

#[test]
fn the_radiosurgery_run_is_deterministic() {
    let model = load("radiosurgery_lung.toml", &[]);
    let (a, b) = (
        run_model(&model),
        run_model(&load("radiosurgery_lung.toml", &[])),
    );
    assert_eq!(a.deterministic_part(), b.deterministic_part());
    assert_eq!(a.final_state_digest, b.final_state_digest);
}

/// The marker-less imager's 4D CT of the chest phantom under regular R0 breathing.
fn markerless_ct() -> (
    medrob::sources::patient::PatientModel,
    medrob::sensors::four_d_ct::FourDct,
) {
    let model = load(
        "radiosurgery_lung_markerless.toml",
        &["patient.breathing.preset=R0"],
    );
    let ct = model
        .sensors
        .iter()
        .find_map(|s| match &s.kind {
            medrob::sensors::SensorKind::Xray(x) => x.four_d_ct.clone(),
            _ => None,
        })
        .expect("a marker-less imager");
    (model.patient.expect("a patient"), ct)
}

#[test]
fn the_4d_ct_match_recovers_the_phase_and_the_rigid_shift_in_the_right_half_cycle() {
    let (mut patient, ct) = markerless_ct();
    let (start, period) = ct.cycle;
    assert_eq!(ct.phases.len(), 10);
    // The spine is the reference: it breathes least.
    assert_eq!(patient.structures[ct.imaged[ct.reference]].id, "spine");
    // The CT's own halves (from its principal mode of motion) are the driver's inhale and
    // exhale, up to which one is called rising: contiguous, and agreeing with the truth at
    // all but the turning phases.
    let flips = (0..10)
        .filter(|&k| ct.phases[k].rising != ct.phases[(k + 1) % 10].rising)
        .count();
    assert_eq!(flips, 2, "two half-cycles");
    let agree = (0..10)
        .filter(|&k| {
            let t = start + period * k as f64 / 10.0;
            ct.phases[k].rising == patient.driver.inhaling(t)
        })
        .count();
    assert!(
        agree >= 8 || agree <= 2,
        "{agree} of 10 phases agree with inhale"
    );
    let live = |p: &medrob::sources::patient::PatientModel, t: f64| {
        ct.imaged
            .iter()
            .map(|&i| Some(p.world_point(i, t)))
            .collect::<Vec<_>>()
    };
    let circular = |a: f64, b: f64| {
        let d = (a - b).rem_euclid(1.0);
        d.min(1.0 - d)
    };
    let (mut worst, mut sum, mut sum_nearest) = (0.0f64, 0.0, 0.0);
    for k in 0..300 {
        let t = 20.0 + 0.037 * k as f64;
        let truth = ((t - start) / period).rem_euclid(1.0);
        let answers = ct.match_live(&live(&patient, t));
        assert_eq!(answers.len(), 2, "one match per half-cycle");
        assert!(answers[0].cost_m2 <= answers[1].cost_m2, "best first");
        // The answer of the half the patient is in: the CT's label at the true phase (the
        // truth, as a test may read it; near the turning points the lungs lag the driver,
        // so its own inhale flag and the CT's halves differ there).
        let k_true = ((truth * 10.0).round() as usize) % 10;
        let m = answers
            .iter()
            .find(|m| m.rising == ct.phases[k_true].rising)
            .expect("a match in each half");
        worst = worst.max(circular(m.phase(), truth));
        sum += circular(m.phase(), truth);
        sum_nearest += circular(m.index as f64 / 10.0, truth);
        // No shift: what remains (µm) is the spine's breathing between two phases, interpolated.
        assert!(m.shift_m.norm() < 2e-5, "t {t}: {:?}", m.shift_m);
        // Both halves show nearly the same amplitude.
        assert!(
            (answers[0].amplitude_m - answers[1].amplitude_m).abs() < 2e-3,
            "{answers:?}"
        );
    }
    // Refined between the phases: on average well within the nearest phase's error (a
    // quarter step), and never beyond half a step (near the turning points the lungs lag
    // the half-cycle the driver is in).
    let (mean, mean_nearest) = (sum / 300.0, sum_nearest / 300.0);
    assert!(
        mean < 0.4 * mean_nearest,
        "mean phase error {mean} vs nearest {mean_nearest}"
    );
    assert!(worst < 0.05, "worst phase error {worst}");
    // A rigid shift of the patient is measured on the spine and does not move the phase.
    let offset = nalgebra::Vector3::new(0.004, -0.003, 0.002);
    patient.shifts.push(medrob::sources::patient::Shift {
        t_s: 0.0,
        duration_s: 0.0,
        offset_m: offset,
    });
    let t = start + 20.0 * period + 0.3 * period;
    let answers = ct.match_live(&live(&patient, t));
    let m = answers
        .iter()
        .find(|m| m.rising == ct.phases[3].rising)
        .unwrap();
    let world_offset = patient.world_from_patient.rotation * offset;
    assert!((m.shift_m - world_offset).norm() < 2e-5, "{:?}", m.shift_m);
    assert!(circular(m.phase(), 0.3) < 0.05, "{}", m.phase());
    // Nothing seen, nothing matched.
    assert!(ct.match_live(&vec![None; ct.imaged.len()]).is_empty());
}

#[test]
fn marker_less_radiosurgery_tracks_by_double_correlation_and_needs_the_direction() {
    let r = run_model(&load("radiosurgery_lung_markerless.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    assert_eq!(lm(&r, "beam_on_stale_ticks"), 0.0);
    assert_eq!(lm(&r, "xray_exposures"), 60.0);
    // Every x-ray matched a phase (the event names it) and none located a fiducial.
    let taken: Vec<&str> = r
        .events
        .iter()
        .filter(|e| e.kind == "xray_taken")
        .map(|e| e.message.as_str())
        .collect();
    assert!(!taken.is_empty());
    assert!(
        taken.iter().all(|m| m.contains("matched 4D-CT phase")),
        "{taken:?}"
    );
    // Without the velocity the phase model cannot tell inhale from exhale.
    let r = run_model(&load(
        "radiosurgery_lung_markerless.toml",
        &["controller.velocity=false"],
    ));
    assert!(!r.passed);
    assert!(lm(&r, "tracking_error_rms_mm") > 2.0);
    assert!(lm(&r, "correlation_residual_rms_mm") > 2.0);
    // The beam is never on with stale data, over seeds too.
    for seed in 0..5 {
        let s = format!("scene.seed={seed}");
        let r = run_model(&load("radiosurgery_lung_markerless.toml", &[&s]));
        assert!(r.completed, "seed {seed}");
        assert_eq!(lm(&r, "beam_on_stale_ticks"), 0.0, "seed {seed}");
        assert!(lm(&r, "tracking_error_rms_mm") < 2.5, "seed {seed}");
    }
}

#[test]
fn the_thorax_ct_matches_the_room_and_breathes_with_it() {
    use medrob::imaging::attenuation::Tissue;
    let (patient, ct) = markerless_ct();
    let (start, period) = ct.cycle;
    let centroid = |v: &medrob::imaging::volume::Volume<u8>, t: Tissue| {
        let [nx, ny, _] = v.dims();
        let (mut sum, mut n) = (nalgebra::Vector3::zeros(), 0.0);
        for (idx, &l) in v.data().iter().enumerate() {
            if l == t as u8 {
                let q = nalgebra::Point3::new(
                    (idx % nx) as f64,
                    ((idx / nx) % ny) as f64,
                    (idx / (nx * ny)) as f64,
                );
                sum += v.world_of(&q).coords;
                n += 1.0;
            }
        }
        sum / n
    };
    let tumour = patient
        .of_role(medrob::sources::patient::Role::Target)
        .next()
        .unwrap();
    let (t0, t1) = (start, start + 0.45 * period);
    let a = patient.ct_labels(t0, 2.0, 20.0).unwrap();
    let b = patient.ct_labels(t1, 2.0, 20.0).unwrap();
    // The tumour in the CT is where the room has it, at both phases (within a voxel).
    for (v, t) in [(&a, t0), (&b, t1)] {
        let room = patient.world_point(tumour, t).coords * 1e3;
        let got = centroid(v, Tissue::Tumour);
        assert!(
            (got - room).norm() < 1.0,
            "t {t}: CT {got:?} vs room {room:?}"
        );
    }
    // It moved between the phases as the room's tumour did.
    let moved = centroid(&b, Tissue::Tumour) - centroid(&a, Tissue::Tumour);
    let room = (patient.world_point(tumour, t1) - patient.world_point(tumour, t0)) * 1e3;
    assert!(room.norm() > 5.0, "{room:?}");
    assert!((moved - room).norm() < 1.0, "{moved:?} vs {room:?}");
    // Every class of the anatomy is in the volume, and air around it.
    for t in [
        Tissue::Air,
        Tissue::SoftTissue,
        Tissue::Lung,
        Tissue::Cortical,
        Tissue::Cancellous,
        Tissue::Tumour,
    ] {
        assert!(a.data().contains(&(t as u8)), "{t:?}");
    }
    assert!(patient.ct_labels(t0, 0.0, 20.0).is_err());
    assert!(patient.ct_labels(t0, f64::NAN, 20.0).is_err());
}

/// Spec registration TV-HE-5, in the room: the elbow arm carries a marker set at an offset
/// unknown to the calibration, a camera stands on the floor; 24 flange poses are visited and
/// held, the tracker's marker poses (noise 0.1 mm, occluded poses dropped) and the flange
/// poses give X and Y (book §5.6), and points the camera sees are put into robot coordinates
/// through Y (the navigation use of §8.1), against the truth.
/// Deviates from the spec's bound: see the README's "Deviations from the spec's bounds".
#[test]
fn tv_he_5_hand_eye_calibration_in_the_room() {
    use medrob::registration::handeye::{HandEyeOptions, hand_eye};
    use rand::RngExt;
    let mut rng = medrob::rng::rng_for(5, "tv_he_5");
    let nominal = [-51.7, 95.6, -28.2, 139.6, 98.4, -113.9];
    let waypoints: Vec<String> = (0..24)
        .map(|i| {
            let q: Vec<String> = nominal
                .iter()
                .map(|q| format!("{:.2}", q + rng.random_range(-12.0..12.0)))
                .collect();
            format!(
                "{{ t_s = {}, q_deg = [{}], hold_s = 0.6 }}",
                1.0 + 1.5 * i as f64,
                q.join(", ")
            )
        })
        .collect();
    let text = format!(
        r#"
[scene]
name = "TV-HE-5"
duration_s = 38.0
physics_hz = 1000
seed = 5

[[robot]]
id = "elbow"
urdf = "assets/robots/elbow6.urdf"
base = {{ xyz_m = [0.5, -0.35, 0.9], rpy_deg = [0, 0, 180] }}
initial_q_deg = [-51.7, 95.6, -28.2, 139.6, 98.4, -113.9]

[[tool]]
id = "marker"
robot = "elbow"
pose = {{ xyz_m = [0.012, -0.021, 0.035], rpy_deg = [8, -5, 20] }}
markers_mm = [[0, 0, 0], [0, 80, 0], [-50, -45, 0], [60, -40, 0]]

[[tracker]]
id = "camera"
kind = "optical"
pose = {{ xyz_m = [0.0, -1.1, 1.95], rpy_deg = [-131, 0, 0] }}
rate_hz = 60
latency_ms = 5
noise_lateral_mm = 0.1
noise_depth_mm = 0.1

[[task]]
device = "elbow"
executor = "joint_trajectory"
rate_hz = 250
waypoints = [{}]
"#,
        waypoints.join(",\n  ")
    );
    let model = medrob::scene::load_str(&text, &root().join("tv_he_5.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(model.clone());
    let robot = RobotId::from_index(0);
    let cam = SensorId::from_index(1);
    let base = model.robots[0].world_from_base;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    // Sample at the middle of each hold: t = 1 + 1.5 i + 0.3 s.
    let sample_ticks: Vec<u64> = (0..24)
        .map(|i| ((1.3 + 1.5 * i as f64) * 1000.0).round() as u64)
        .collect();
    for _ in 0..model.n_ticks {
        sim.step();
        let view = sim.view();
        if sample_ticks.contains(&view.tick())
            && let Some(d) = view.delivered(cam)
            && let Reading::Tracked(f) = &d.value
            && let Some(Some(tool)) = f.tools.first()
        {
            a.push(base.inverse() * view.world_from_flange(robot));
            b.push(tool.tracker_from_tool);
        }
    }
    assert!(a.len() >= 12, "only {} poses seen", a.len());
    let he = hand_eye(&a, &b, &HandEyeOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let world_from_camera = match &model.sensors[1].kind {
        medrob::sensors::SensorKind::Optical(t) => t.world_from_camera,
        _ => panic!("sensor 1 is the camera"),
    };
    let robot_from_camera = base.inverse() * world_from_camera;
    let flange_from_marker = model.tools[0].carrier_from_tool;
    let dx = (he.flange_from_marker.translation.vector - flange_from_marker.translation.vector)
        .norm()
        * 1e3;
    let dy_angle = he
        .robot_from_camera
        .rotation
        .angle_to(&robot_from_camera.rotation)
        .to_degrees();
    // Ten targets the tracked pointer shows, 0.2 m around the isocentre region.
    let mut sq = 0.0;
    for _ in 0..10 {
        let p_world = nalgebra::Point3::new(
            rng.random_range(-0.1..0.3),
            rng.random_range(-0.2..0.2),
            rng.random_range(0.8..1.1),
        );
        let p_cam = world_from_camera.inverse() * p_world;
        let p_robot = he.robot_from_camera * p_cam;
        sq += ((base * p_robot) - p_world).norm_squared();
    }
    let rms_mm = (sq / 10.0).sqrt() * 1e3;
    eprintln!(
        "TV-HE-5: {} poses, t_X error {dx:.3} mm, ∠R_Y {dy_angle:.4}°, RMS marker residual {:.3} mm, target RMS {rms_mm:.3} mm",
        a.len(),
        he.rms_position() * 1e3
    );
    assert!(
        rms_mm < 1.0 && dx < 1.0,
        "target RMS {rms_mm} mm, t_X {dx} mm"
    );
}

/// Issue 9, x-ray images in the room: the C-arm images the breathing patient from three
/// directions; in each image every fiducial's spot is where the room's fiducial projects at
/// the exposure; at a tenth of the dose the spots blur beyond the expectation.
#[test]
fn carm_xray_images_the_patient_where_the_room_has_it() {
    let r = run_model(&load("carm_xray.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    assert_eq!(metric(&r, "fluoro.images"), 3.0);
    assert_eq!(metric(&r, "fluoro.exposures"), 3.0);
    assert_eq!(metric(&r, "fluoro.fiducial_spots"), 9.0);
    assert!(metric(&r, "fluoro.fiducial_spot_error_rms_px") < 0.3);
    // The exposures are at the ends of the holds (5, 10, 15 s).
    let taken = event_times(&r, "xray_taken");
    assert_eq!(taken.len(), 3, "{taken:?}");
    for (t, want) in taken.iter().zip([5.0, 10.0, 15.0]) {
        assert!((t - want).abs() < 0.01, "{taken:?}");
    }
    // Same seed, same images: the same report.
    let again = run_model(&load("carm_xray.toml", &[]));
    assert_eq!(again.metrics, r.metrics);
    assert_eq!(again.final_state_digest, r.final_state_digest);
    let low_dose = run_model(&load(
        "carm_xray.toml",
        &["imager.0.image.photons_per_px=5e3"],
    ));
    assert_eq!(failed(&low_dose), ["fluoro.fiducial_spot_error_max_px"]);
    assert!(metric(&low_dose, "fluoro.fiducial_spot_error_max_px") > 0.5);
}

/// Fluoroscopy while the patient breathes: a C-arm imaging every 0.2 s through a long hold
/// sees the fiducials wherever breathing has carried them (the tumour travels ~10 mm, ~25
/// px on this detector), each within half a pixel; images of any other instant would not.
#[test]
fn fluoroscopy_follows_the_breathing_fiducials() {
    let r = run_model(&load(
        "carm_xray.toml",
        &[
            "imager.0.on_request=false",
            "imager.0.period_s=0.2",
            "imager.0.image.photons_per_px=0",
            "task.0.targets=[{t_s = 3.0, point_m = [-0.04, 0.09, 0.87], direction = [0, 0, 1], hold_s = 12.0}]",
        ],
    ));
    let images = metric(&r, "fluoro.images");
    assert!(images >= 75.0, "{images}");
    // Every spot of every image from the hold on (the 16 images before show the C-arm
    // arriving, the fiducials off the detector), all where the room has them.
    assert!(metric(&r, "fluoro.fiducial_spots") >= 3.0 * (images - 16.0));
    assert!(metric(&r, "fluoro.fiducial_spot_error_max_px") < 0.5);
    assert!(metric(&r, "patient_tumour.displacement_m") > 0.005);
}

/// The projection a C-arm imager uses is the C's: the beam frame of the robot at its joints
/// (source at O5 − (f/2)u, detector at O5 + (f/2)u, columns along x5), and a point on the beam
/// axis lands on the principal point whatever the pose.
#[test]
fn the_carm_imager_projects_along_the_robots_beam() {
    use medrob::sensors::SensorKind;
    let model = load("carm_xray.toml", &[]);
    let SensorKind::CArm(imager) = &model
        .sensors
        .iter()
        .find(|s| s.id == "fluoro")
        .unwrap()
        .kind
    else {
        panic!("fluoro is a C-arm imager");
    };
    let robot = &model.robots[imager.robot.index()];
    for q in [
        [0.75, 0.0, 0.6, 0.0, 0.0],
        [0.62, 0.1, 0.8, 0.5, -0.4],
        [1.0, -0.15, 0.5, -1.2, 1.1],
    ] {
        let beam = robot.world_from_base * robot.description.flange_pose(&q).unwrap();
        let proj = imager.projection(&beam);
        let o5 = beam.translation.vector * 1e3;
        let u = beam.rotation * nalgebra::Vector3::z();
        assert!((proj.source_mm.coords - (o5 - u * 500.0)).norm() < 1e-9);
        assert!((proj.detector_centre_mm.coords - (o5 + u * 500.0)).norm() < 1e-9);
        assert!((proj.focal_mm() - 1000.0).abs() < 1e-9);
        let on_axis = nalgebra::Point3::from(o5 + u * 123.0);
        let [c, r] = proj.project(&on_axis).unwrap();
        assert!(
            (c - 192.0).abs() < 1e-9 && (r - 192.0).abs() < 1e-9,
            "{c} {r}"
        );
    }
}

/// A stereo imager with `image` takes both views' images at each acquisition; its
/// fiducial positions are unchanged by them (the images' noise is drawn after).
#[test]
fn a_stereo_imager_images_both_views_without_changing_its_fiducials() {
    let plain = run_model(&load("image_guided.toml", &[]));
    let imaged = run_model(&load(
        "image_guided.toml",
        &["imager.0.image={size_px = 512, photons_per_px = 1e6}"],
    ));
    assert!(imaged.passed, "{}", imaged.summary());
    let exposures = metric(&imaged, "xray.exposures");
    assert!(exposures >= 7.0);
    assert_eq!(metric(&imaged, "xray.images"), 2.0 * exposures);
    assert!(metric(&imaged, "xray.fiducial_spots") >= exposures * 4.0);
    assert!(metric(&imaged, "xray.fiducial_spot_error_max_px") < 0.5);
    for m in ["xray.fiducial_error_rms_mm", "xray.fiducial_error_max_mm"] {
        assert_eq!(metric(&plain, m), metric(&imaged, m), "{m}");
    }
    // Without `image` there are no image metrics.
    assert!(!plain.metrics.contains_key("xray.images"));
}

/// Imager keys that are wrong for the kind, out of range, or name the wrong robot: one
/// problem each, naming the key and the value, and nothing runs.
#[test]
fn bad_imager_keys_are_one_problem_each() {
    use medrob::scene::{SceneError, load as load_scene};
    for (set, key, value) in [
        (
            "imager.0.robot=\"nope\"",
            "imager[0].robot",
            Some("\"nope\""),
        ),
        (
            "imager.0.isocenter_m=[0, 0, 1]",
            "imager[0].isocenter_m",
            None,
        ),
        ("imager.0.noise_mm=0.1", "imager[0].noise_mm", None),
        (
            "imager.0.image.size_px=0",
            "imager[0].image.size_px",
            Some("0"),
        ),
        (
            "imager.0.image.size_px=4096",
            "imager[0].image.size_px",
            Some("4096"),
        ),
        (
            "imager.0.image.photons_per_px=nan",
            "imager[0].image.photons_per_px",
            Some("NaN"),
        ),
        (
            "imager.0.image.photons_per_px=-5",
            "imager[0].image.photons_per_px",
            Some("-5"),
        ),
        (
            "imager.0.image.blur_px=inf",
            "imager[0].image.blur_px",
            Some("inf"),
        ),
        (
            "imager.0.image.mu_water_per_mm=0",
            "imager[0].image.mu_water_per_mm",
            Some("0"),
        ),
        ("imager.0.sid_m=-1", "imager[0].sid_m", Some("-1")),
        ("imager.0.sid_m=1e300", "imager[0].sid_m", Some("1e300")),
        (
            "imager.0.detector_size_m=0",
            "imager[0].detector_size_m",
            Some("0"),
        ),
        ("task.0.imager=\"nope\"", "task[0].imager", Some("\"nope\"")),
    ] {
        match load_scene(&scene_path("carm_xray.toml"), &[set.to_string()]) {
            Err(SceneError::Invalid { problems, .. }) => {
                assert_eq!(problems.len(), 1, "{set}: {problems:?}");
                assert_eq!(problems[0].key_path.to_string(), key, "{set}");
                if let Some(v) = value {
                    assert_eq!(problems[0].value.as_deref(), Some(v), "{set}");
                }
            }
            other => panic!("{set}: expected an invalid scene, got {other:?}"),
        }
    }
    // A 2048² fluoroscopy at 1 kHz would render 6.7e10 pixels: refused before anything runs.
    match load_scene(
        &scene_path("carm_xray.toml"),
        &[
            "imager.0.on_request=false".into(),
            "imager.0.period_s=0.001".into(),
            "imager.0.image.size_px=2048".into(),
        ],
    ) {
        Err(SceneError::Invalid { problems, .. }) => {
            assert_eq!(problems.len(), 1, "{problems:?}");
            assert_eq!(problems[0].key_path.to_string(), "imager[0].period_s");
            assert!(
                problems[0].message.contains("at most 1000000000"),
                "{}",
                problems[0].message
            );
        }
        other => panic!("expected an invalid scene, got {other:?}"),
    }
    // A C-arm imager on an arm that is not a C-arm, and a stereo imager without its isocentre.
    let scene = r#"
[scene]
name = "bad imagers"
duration_s = 10.0
physics_hz = 1000
seed = 1

[patient]
anatomy = "../assets/phantoms/chest.toml"
pose = { xyz_m = [0.0, 0.0, 0.75] }
breathing = { preset = "R1" }

[[robot]]
id = "elbow"
urdf = "../assets/robots/elbow6.urdf"
base = { xyz_m = [0.5, -0.35, 0.9] }

[[imager]]
id = "on_arm"
kind = "c_arm"
robot = "elbow"

[[imager]]
id = "stereo"
kind = "stereo_xray"
"#;
    let dir = temp_dir("bad-imagers");
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    let path = dir.join("scenes/bad.toml");
    std::fs::write(&path, scene).unwrap();
    std::fs::create_dir_all(dir.join("assets")).unwrap();
    let _ = std::os::unix::fs::symlink(root().join("assets/phantoms"), dir.join("assets/phantoms"));
    let _ = std::os::unix::fs::symlink(root().join("assets/robots"), dir.join("assets/robots"));
    match load_scene(&path, &[]) {
        Err(SceneError::Invalid { problems, .. }) => {
            let at = |key: &str| problems.iter().find(|p| p.key_path.to_string() == key);
            let robot = at("imager[0].robot").unwrap_or_else(|| panic!("{problems:?}"));
            assert_eq!(robot.value.as_deref(), Some("\"elbow\""));
            assert!(
                robot.message.contains("is not a C-arm"),
                "{}",
                robot.message
            );
            assert!(at("imager[1].isocenter_m").is_some(), "{problems:?}");
            assert_eq!(problems.len(), 2, "{problems:?}");
        }
        other => panic!("expected an invalid scene, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(dir);
}
