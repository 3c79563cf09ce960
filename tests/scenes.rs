//! Scenario tests: the shipped scenes run headless and meet their expectations, their
//! metrics are physically sensible, and runs are deterministic from the seed.

use crate::common::*;

/// The files of a folder of the source tree with extension `ext`, sorted.
fn tree_files(dir: &str, ext: &str) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v
}

#[test]
fn every_scene_file_is_shipped_and_validates_from_the_binary() {
    let files = tree_files("scenes", "toml");
    assert!(files.len() >= 12, "expected the scenes, found {files:?}");
    for p in &files {
        let name = p.file_stem().unwrap().to_str().unwrap();
        let shipped = medrob::assets::scene(name)
            .unwrap_or_else(|| panic!("{} is not shipped: add it to assets::SCENES", p.display()));
        assert_eq!(
            shipped.text,
            std::fs::read_to_string(p).unwrap(),
            "{name}: the shipped text is not the file's"
        );
        medrob::scene::load(p, &[]).unwrap_or_else(|e| panic!("{e}"));
        // From the binary: its anatomy, traces and robots resolve among the shipped files.
        let from_binary =
            medrob::scene::load(std::path::Path::new(&format!("shipped:{name}")), &[])
                .unwrap_or_else(|e| panic!("shipped:{name}: {e}"));
        assert_eq!(from_binary.name, medrob::scene::load(p, &[]).unwrap().name);
    }
    assert_eq!(
        medrob::assets::SCENES.len(),
        files.len(),
        "a shipped scene has no file"
    );
}

#[test]
fn every_asset_a_scene_can_name_is_shipped() {
    for (dir, ext, list) in [
        ("assets/robots", "urdf", medrob::assets::ROBOTS),
        ("assets/phantoms", "toml", medrob::assets::PHANTOMS),
        ("assets/traces", "csv", medrob::assets::TRACES),
    ] {
        for p in tree_files(dir, ext) {
            let rel = format!("{dir}/{}", p.file_name().unwrap().to_str().unwrap());
            let shipped = list
                .iter()
                .find(|s| s.path == rel)
                .unwrap_or_else(|| panic!("{rel} is not shipped"));
            assert_eq!(shipped.text, std::fs::read_to_string(&p).unwrap(), "{rel}");
        }
    }
}

#[test]
fn arm_trajectory_meets_its_expectations() {
    let model = load("arm_trajectory.toml", &[]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    assert_eq!(r.expectations.len(), 4);
    // The checks behind the expectations, with their physical meaning:
    assert!(metric(&r, "lbr.settled_joint_error_max_rad") < 1e-4);
    for wp in 0..5 {
        assert!(metric(&r, &format!("lbr.settled_joint_error_wp{wp}_rad")) < 1e-4);
    }
    let bound = metric(&r, "lbr.tracking_error_bound_rad");
    let max = metric(&r, "lbr.tracking_error_max_rad");
    assert!(
        max <= bound && max > 0.3 * bound,
        "max {max} bound {bound}: the bound should be tight, not vacuous"
    );
    assert!(metric(&r, "lbr.tracking_error_rms_rad") < max);
    assert_eq!(metric(&r, "contacts_robot_body"), 0.0);
    assert_eq!(metric(&r, "lbr.saturated_ticks"), 0.0);
    // Five waypoints a few tens of centimetres apart: metres of flange path, not millimetres.
    let path = metric(&r, "lbr.flange_path_length_m");
    assert!(path > 1.0 && path < 10.0, "path {path}");
    assert_eq!(r.ticks_run, 10_000);
}

#[test]
fn arm_trajectory_touches_the_table_when_it_is_moved_into_the_path() {
    // The same plan with the table 30 cm closer to the arm: now the expectation of no
    // contact must fail, so the zero above is a measurement, not a default.
    let model = load(
        "arm_trajectory.toml",
        &["body[0].pose.xyz_m=[0.55, -0.45, 0.35]"],
    );
    let r = run_model(&model);
    assert!(metric(&r, "contacts_robot_body") >= 1.0, "{}", r.summary());
    assert!(metric(&r, "table.robot_contacts") >= 1.0);
    assert!(!r.passed);
    assert_eq!(r.exit_code(), 1);
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "contact_started" && e.message.contains("`table`"))
    );
}

#[test]
fn a_slow_servo_misses_the_settling_expectation() {
    // At 0.5 Hz bandwidth the 0.5 s holds are too short to settle to 1e-4 rad.
    let model = load("arm_trajectory.toml", &["robot[0].servo.bandwidth_hz=0.5"]);
    let r = run_model(&model);
    assert!(metric(&r, "lbr.settled_joint_error_max_rad") > 1e-4);
    assert!(!r.passed);
}

#[test]
fn two_arms_meets_its_expectations_and_the_physics_acts() {
    let model = load("two_arms.toml", &[]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    assert!(metric(&r, "box.robot_contacts") >= 1.0);
    assert!(metric(&r, "elbow.contacts_robot_body") >= 1.0);
    // The arm pushes the loose instrument along the table (it starts at rest).
    assert!(metric(&r, "instrument.robot_contacts") >= 1.0);
    let moved = metric(&r, "instrument.displacement_m");
    assert!(moved > 0.03 && moved < 0.5, "instrument moved {moved} m");
    assert_eq!(metric(&r, "contacts_robot_robot"), 0.0);
    assert!(metric(&r, "contact_time_robot_body_s") > 0.1);
}

#[test]
fn two_arms_without_the_box_has_no_box_contact() {
    // Move the box's path far away: the contact expectation must then fail.
    let model = load(
        "two_arms.toml",
        &[
            "body[2].motion.points[1].xyz_m=[0.75, -2.5, 0.55]",
            "body[2].motion.points[0].xyz_m=[0.75, -2.6, 0.55]",
        ],
    );
    let r = run_model(&model);
    assert_eq!(metric(&r, "box.robot_contacts"), 0.0);
    assert!(!r.passed);
}

#[test]
fn same_seed_same_report_and_digest() {
    for scene in [
        "arm_trajectory.toml",
        "two_arms.toml",
        "arm_cartesian.toml",
        "carm_positioning.toml",
    ] {
        let model = load(scene, &[]);
        let a = run_model(&model);
        let b = run_model(&load(scene, &[]));
        assert_eq!(a.deterministic_part(), b.deterministic_part(), "{scene}");
        assert_eq!(a.final_state_digest, b.final_state_digest);
    }
}

#[test]
fn another_seed_gives_other_metrics_in_two_arms() {
    let a = run_model(&load("two_arms.toml", &[]));
    let b = run_model(&load("two_arms.toml", &["scene.seed=8"]));
    assert_ne!(a.final_state_digest, b.final_state_digest);
    assert_ne!(
        metric(&a, "box.displacement_m"),
        metric(&b, "box.displacement_m")
    );
    // Still the same physics: the box is hit for either seed.
    assert!(b.passed, "{}", b.summary());
}

/// Two simulations of one model step to equal states (and digests), one more step tells
/// them apart, and the command line's run of the scene ends in the state the library's does.
#[test]
fn equal_models_step_alike_and_the_cli_runs_the_library_step() {
    use medrob::engine::Simulation;
    let model = load("two_arms.toml", &[]);
    let mut a = Simulation::new(model.clone());
    let mut b = Simulation::new(model.clone());
    for _ in 0..500 {
        a.step();
        b.step();
    }
    assert_eq!(a.state(), b.state());
    assert_eq!(a.digest(), b.digest());
    b.step();
    assert_ne!(a.digest(), b.digest());
    let dir = temp_dir("cli-digest");
    let report = dir.join("r.json");
    let out = medrob(&[
        "run",
        "scenes/two_arms.toml",
        "-q",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cli: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let library = run_model(&model);
    assert_eq!(
        cli["final_state_digest"].as_str(),
        Some(library.final_state_digest.as_str())
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The digest covers the whole state, not only joints and poses: one draw more from a
/// sensor's random stream, one sample fewer in a latency queue, a task's memory or a
/// velocity one bit off each change it.
#[test]
fn the_digest_covers_streams_queues_task_states_and_velocities() {
    use medrob::engine::Simulation;
    use rand::Rng;
    let model = load("image_guided.toml", &["scene.duration_s=6"]);
    let mut sim = Simulation::new(model.clone());
    // Into the run, and to a tick with a sample in flight.
    while sim.state().tick < model.n_ticks
        && (sim.state().tick < 2000 || sim.state().sensors.iter().all(|q| q.queue.is_empty()))
    {
        sim.step();
    }
    let base = sim.state().clone();
    let d = base.digest();
    assert_eq!(base.clone().digest(), d);
    let mut s = base.clone();
    s.sensors[0].rngs.noise.next_u64();
    assert_ne!(s.digest(), d, "a random stream");
    let mut s = base.clone();
    let queued = s.sensors.iter().position(|q| !q.queue.is_empty());
    let k = queued.expect("a sample in flight");
    s.sensors[k].queue.pop_due(u64::MAX);
    assert_ne!(s.digest(), d, "a latency queue");
    let mut s = base.clone();
    s.tasks[0].held = !s.tasks[0].held;
    assert_ne!(s.digest(), d, "a task's state");
    let mut s = base.clone();
    let v = &mut s.servos[0].v[0];
    *v = f64::from_bits(v.to_bits() ^ 1);
    assert_ne!(s.digest(), d, "a joint velocity");
}

/// Parallel work inside a run (the DRR library, the DRR renders of a registration) is
/// reduced in a fixed order: the same seed gives the same report on 1 and on 2 threads.
#[test]
fn the_report_is_the_same_on_one_and_two_threads() {
    let model = load("femur_navigation.toml", &["scene.duration_s=10"]);
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_model(&model))
    };
    let (one, two) = (on(1), on(2));
    assert!(metric(&one, "elbow.cartesian_path.registrations") >= 1.0);
    assert_eq!(one.deterministic_part(), two.deterministic_part());
}

/// A running simulation, physics included, cloned mid-run (here after the elbow arm has met
/// the box and while the seven-joint arm pushes the loose instrument) and resumed, reaches
/// the same final digest and metrics as the original: a researcher can branch a run.
#[test]
fn a_clone_taken_mid_run_resumes_to_the_same_end() {
    use medrob::engine::Simulation;
    use medrob::output::probes::Probes;
    let model = load("two_arms.toml", &[]);
    let mut a = Simulation::new(model.clone());
    let mut ma = Probes::for_model(&model);
    ma.observe(&a.view());
    let half = model.n_ticks * 3 / 4;
    for _ in 0..half {
        a.step();
        ma.observe(&a.view());
    }
    let (mut b, mut mb) = (a.clone(), ma.clone());
    assert_eq!(a.digest(), b.digest());
    assert_eq!(a.state(), b.state());
    for _ in half..model.n_ticks {
        a.step();
        ma.observe(&a.view());
        b.step();
        mb.observe(&b.view());
    }
    assert_eq!(a.digest(), b.digest());
    let (ra, rb) = (ma.finish(&a.view(), true), mb.finish(&b.view(), true));
    assert_eq!(ra, rb);
    // The branch really is independent: a different future changes it alone.
    let mut c = a.clone();
    c.step();
    assert_ne!(c.digest(), a.digest());
    assert!(
        ra.metrics["instrument.displacement_m"] > 0.03,
        "{:?}",
        ra.metrics
    );
}

/// Regression (cause: the servo's command queue dropped set-points once more than 8 were in
/// flight, so from about 36 ms of latency at 250 Hz the arm never moved): at 100 ms the arm
/// still follows its trajectory, within the servo bound, and settles.
#[test]
fn a_long_servo_latency_still_delivers_every_setpoint() {
    let model = load("arm_trajectory.toml", &["robot[0].servo.latency_ms=100"]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    assert!(metric(&r, "lbr.flange_path_length_m") > 2.9);
    assert!(metric(&r, "lbr.tracking_error_bound_ratio") <= 1.0);
}

/// Profiling (bench core's phase breakdown) measures every step and changes nothing else.
#[test]
fn a_profiled_run_times_every_phase_and_reports_the_same() {
    use medrob::run::{RunOptions, run};
    let model = load("two_arms.toml", &["scene.duration_s=1.0"]);
    let plain = run_model(&model);
    let profiled = run(
        model.clone(),
        &RunOptions {
            profile: true,
            ..RunOptions::default()
        },
    )
    .expect("run");
    let p = profiled.performance.phases.expect("phase times");
    assert_eq!(p.steps, model.n_ticks);
    assert!(p.physics_ns > 0 && p.servo_fk_ns > 0 && p.probes_ns > 0 && p.sensors_ns > 0);
    assert_eq!(p.recording_ns, 0, "nothing was recorded");
    assert_eq!(profiled.deterministic_part(), plain.deterministic_part());
}

#[test]
fn the_report_carries_exactly_the_metrics_validation_knows() {
    // Expectations are validated against the probes' names; the run must produce the same
    // set, or a valid expectation could never be met.
    for scene in [
        "arm_trajectory.toml",
        "two_arms.toml",
        "arm_cartesian.toml",
        "carm_positioning.toml",
    ] {
        let model = load(scene, &[]);
        let report = run_model(&model);
        let mut known: Vec<String> = medrob::output::probes::metric_names(&model)
            .into_iter()
            .filter(|m| !medrob::output::probes::is_performance_metric(m))
            .collect();
        known.sort();
        let produced: Vec<String> = report.metrics.keys().cloned().collect();
        assert_eq!(known, produced, "{scene}");
    }
}

#[test]
fn arm_cartesian_draws_the_square_within_half_a_millimetre() {
    let model = load("arm_cartesian.toml", &[]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    let err = metric(&r, "lbr.tool_position_error_max_mm");
    // The servo lag makes the error real but small: not zero, below the expectation.
    assert!(err > 0.05 && err < 0.5, "{err}");
    assert!(metric(&r, "lbr.tool_position_error_rms_mm") < err);
    assert!(metric(&r, "lbr.tool_orientation_error_max_deg") < 0.1);
    assert_eq!(metric(&r, "lbr.ik_failures"), 0.0);
    assert!(metric(&r, "lbr.dexterity_min") > 0.0);
    // The flange travels the 0.4 m perimeter.
    let path = metric(&r, "lbr.flange_path_length_m");
    assert!((path - 0.4).abs() < 0.01, "{path}");
    // A slower servo misses the 0.5 mm expectation: the metric measures tracking.
    let slow = run_model(&load(
        "arm_cartesian.toml",
        &["robot[0].servo.bandwidth_hz=2.0"],
    ));
    assert!(metric(&slow, "lbr.tool_position_error_max_mm") > 0.5);
}

#[test]
fn an_unreachable_tool_pose_stops_the_robot_and_is_reported() {
    let model = load(
        "arm_cartesian.toml",
        &["task[0].waypoints[2].xyz_m=[1.6, 0.05, 0.5]"],
    );
    let r = run_model(&model);
    assert_eq!(metric(&r, "run_completed"), 1.0);
    assert_eq!(metric(&r, "lbr.ik_failures"), 1.0, "{}", r.summary());
    assert!(!r.passed);
    let ev = r
        .events
        .iter()
        .find(|e| e.kind == "ik_failure")
        .expect("an ik_failure event");
    assert!(
        ev.message.contains("robot `lbr` stops") && ev.message.contains("no IK solution"),
        "{}",
        ev.message
    );
    // The reason carries its data (which cosine left [−1, 1]), not "pose: NaN".
    assert!(
        ev.message.contains("out of reach (c4: ") && !ev.message.contains("NaN"),
        "{}",
        ev.message
    );
    // It failed on the way to the far corner, after the first edge (t > 8.5 s).
    assert!(ev.t_s > 8.5 && ev.t_s < 15.0, "{}", ev.t_s);
}

#[test]
fn carm_positioning_puts_the_beam_through_every_target() {
    let model = load("carm_positioning.toml", &[]);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    for k in 0..3 {
        assert!(metric(&r, &format!("carm.beam_axis_distance_aim{k}_mm")) < 0.1);
    }
    assert!(metric(&r, "carm.beam_direction_error_max_deg") < 0.01);
    assert_eq!(metric(&r, "contacts_robot_body"), 0.0);
    // Too little time to settle at the second target: the measured distance shows it.
    let hurried = run_model(&load(
        "carm_positioning.toml",
        &["robot[0].servo.bandwidth_hz=0.3"],
    ));
    assert!(metric(&hurried, "carm.beam_axis_distance_max_mm") > 0.1);
}

#[test]
fn an_unreachable_beam_target_is_reported_not_a_panic() {
    let model = load(
        "carm_positioning.toml",
        &["task[0].targets[1].point_m=[0.0, 2.5, 1.0]"],
    );
    let r = run_model(&model);
    assert_eq!(metric(&r, "carm.ik_failures"), 1.0);
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "ik_failure" && e.message.contains("target 1"))
    );
    // The run goes on to its end, and the target before the unreachable one was reached.
    assert_eq!(metric(&r, "run_completed"), 1.0);
    assert!(metric(&r, "carm.beam_axis_distance_aim0_mm") < 0.1);
}

/// Each task has its own rate (and its device's servo interpolates over that period): the
/// elbow arm at 100 Hz and the seven-joint arm at 250 Hz still meet two_arms' expectations
/// and stay within their servo bounds, which use each task's own period.
#[test]
fn tasks_run_at_their_own_rates() {
    let model = load("two_arms.toml", &["task[1].rate_hz=100"]);
    assert_eq!(model.tasks[1].rate_hz, 100.0);
    assert_eq!(model.tasks[0].rate_hz, 250.0);
    assert_eq!(model.robots[1].servo.interpolation_ticks, 10);
    assert_eq!(model.robots[0].servo.interpolation_ticks, 4);
    let r = run_model(&model);
    assert!(r.passed, "{}", r.summary());
    assert!(metric(&r, "elbow.tracking_error_bound_ratio") <= 1.0);
    assert!(metric(&r, "lbr.tracking_error_bound_ratio") <= 1.0);
}

/// The recorded outcome of every shipped scene (`tests/golden/shipped_reports.txt`): its
/// final-state digest and the FNV-1a of its report's deterministic JSON (metrics,
/// expectations, events, ticks, verdict). A reshape of the engine must keep both
/// bit-identical; a change meant to alter a scene's run re-records them with
/// `MEDROB_BLESS_GOLDEN=1` and says why in its commit.
#[test]
fn every_shipped_scene_runs_exactly_as_recorded() {
    let golden_path = root().join("tests/golden/shipped_reports.txt");
    let mut lines = Vec::new();
    for p in tree_files("scenes", "toml") {
        let name = p.file_name().unwrap().to_str().unwrap();
        let r = run_model(&load(name, &[]));
        let part = serde_json::json!({
            "metrics": r.metrics,
            "expectations": r.expectations,
            "events": r.events,
            "events_dropped": r.events_dropped,
            "ticks_run": r.ticks_run,
            "completed": r.completed,
            "stop_reason": r.stop_reason,
            "passed": r.passed,
        });
        let hash = medrob::math::fnv1a64(part.to_string().as_bytes());
        lines.push(format!(
            "{name} digest={} report={hash:016x} metrics={} events={}",
            r.final_state_digest,
            r.metrics.len(),
            r.events.len()
        ));
    }
    let now = lines.join("\n") + "\n";
    if std::env::var_os("MEDROB_BLESS_GOLDEN").is_some() {
        std::fs::create_dir_all(golden_path.parent().unwrap()).unwrap();
        std::fs::write(&golden_path, &now).unwrap();
        return;
    }
    let recorded = std::fs::read_to_string(&golden_path).expect("tests/golden/shipped_reports.txt");
    let differ: Vec<_> = now
        .lines()
        .filter(|l| !recorded.lines().any(|g| g == *l))
        .collect();
    assert!(
        differ.is_empty() && now.lines().count() == recorded.lines().count(),
        "shipped scenes run differently from tests/golden/shipped_reports.txt:\n{}",
        differ.join("\n")
    );
}
