//! The command line: exit codes, report file, overrides, list.

use crate::common::*;

#[test]
fn run_writes_the_report_and_exits_0() {
    let dir = temp_dir("cli-run");
    let report = dir.join("arm.json");
    let out = medrob(&[
        "run",
        "scenes/arm_trajectory.toml",
        "--quiet",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["passed"], true);
    assert_eq!(json["seed"], 1);
    assert!(
        json["metrics"]["lbr.settled_joint_error_max_rad"]
            .as_f64()
            .unwrap()
            < 1e-4
    );
    assert_eq!(json["scene"]["hash"].as_str().unwrap().len(), 16);
    assert!(json["performance"]["real_time_factor"].as_f64().unwrap() > 0.0);
    assert_eq!(json["expectations"].as_array().unwrap().len(), 4);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_failed_expectation_exits_1_and_says_fail() {
    let out = medrob(&[
        "run",
        "scenes/arm_trajectory.toml",
        "--set",
        "expect[0].max=1e-20",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("FAIL  lbr.settled_joint_error_max_rad ≤ 0.00000000000000000001"),
        "{stdout}"
    );
    assert!(
        stdout.contains("result: FAIL (3/4 expectations met)"),
        "{stdout}"
    );
}

#[test]
fn overrides_change_the_run_and_the_scene_hash() {
    let dir = temp_dir("cli-set");
    let a = dir.join("a.json");
    let b = dir.join("b.json");
    assert_eq!(
        medrob(&[
            "run",
            "scenes/two_arms.toml",
            "-q",
            "--report",
            a.to_str().unwrap()
        ])
        .status
        .code(),
        Some(0)
    );
    assert_eq!(
        medrob(&[
            "run",
            "scenes/two_arms.toml",
            "-q",
            "--set",
            "scene.seed=99",
            "--report",
            b.to_str().unwrap()
        ])
        .status
        .code(),
        Some(0)
    );
    let ja: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&a).unwrap()).unwrap();
    let jb: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&b).unwrap()).unwrap();
    assert_eq!(jb["seed"], 99);
    assert_ne!(ja["scene"]["hash"], jb["scene"]["hash"]);
    assert_ne!(ja["final_state_digest"], jb["final_state_digest"]);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_flags_exit_2_and_name_the_flag() {
    let out = medrob(&[
        "run",
        "scenes/arm_trajectory.toml",
        "--set",
        "robot[5].id=x",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--set robot[5].id=x") && err.contains("`robot[5]` does not exist"),
        "{err}"
    );

    let out = medrob(&["run", "scenes/arm_trajectory.toml", "--set", "scene.seed"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected key.path=value"));

    let out = medrob(&["run", "scenes/no_such_scene.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("no_such_scene.toml: cannot read the scene file")
    );

    let out = medrob(&[
        "run",
        "scenes/arm_trajectory.toml",
        "--record",
        "/no/such/dir/x.rrd",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/dir does not exist"));

    let out = medrob(&["run", "scenes/arm_trajectory.toml", "--report", "scenes"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("scenes: is a folder"));
    assert!(out.stdout.is_empty(), "the run must not start");

    let out = medrob(&["run", "scenes/arm_trajectory.toml", "--bogus"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn validate_and_list() {
    let out = medrob(&[
        "validate",
        "scenes/two_arms.toml",
        "--print-resolved",
        "--set",
        "scene.seed=3",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.starts_with("ok: scenes/two_arms.toml"), "{s}");
    assert!(s.contains("seed = 3"), "{s}");
    assert!(s.contains("robot elbow: "), "{s}");

    let out = medrob(&["list"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("shipped:arm_trajectory") && s.contains("shipped:two_arms"),
        "{s}"
    );
    assert!(
        s.contains("lbr7") && s.contains("7 joints") && s.contains("6 joints"),
        "{s}"
    );
    let out = medrob(&["list", "--scenes", "scenes", "--robots", "assets/robots"]);
    assert_eq!(out.status.code(), Some(0));
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("scenes/two_arms.toml") && s.contains("assets/robots/lbr7.urdf"),
        "{s}"
    );
}

#[test]
fn kin_fk_and_ik_answer_in_json() {
    // The stereotaxic frame's needle mechanism (Ex. 1.1, eq. 1.3): a pose with any roll is
    // the needle's tip and axis; the one solution's FK lands on both.
    let out = medrob(&[
        "kin",
        "ik",
        "--robot",
        "stereotaxic_needle",
        "--pose",
        "0.02 0.025 0.085 30 160 10",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sols = j["solutions"].as_array().unwrap();
    assert_eq!(sols.len(), 1);
    assert!(sols[0]["fk_position_error_m"].as_f64().unwrap() < 1e-9);
    assert!(sols[0]["fk_angle_error_deg"].as_f64().unwrap() < 1e-7);

    let out = medrob(&[
        "kin",
        "ik",
        "--robot",
        "lbr7",
        "--pose",
        "0.45 0.10 0.60 0 180 0",
        "--elbow-deg",
        "30",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sols = j["solutions"].as_array().unwrap();
    assert!(sols.len() >= 8, "{}", sols.len());
    for s in sols {
        assert!(s["fk_position_error_m"].as_f64().unwrap() < 1e-9);
        assert!(s["fk_angle_error_deg"].as_f64().unwrap() < 1e-7);
        assert_eq!(s["q"].as_array().unwrap().len(), 7);
    }
    let q: Vec<String> = sols[0]["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect();
    let out = medrob(&["kin", "fk", "--robot", "lbr7", "--q", &q.join(" ")]);
    let f: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let xyz: Vec<f64> = f["flange"]["xyz_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (a, b) in xyz.iter().zip([0.45, 0.10, 0.60]) {
        assert!((a - b).abs() < 1e-9, "{xyz:?}");
    }
    let out = medrob(&[
        "kin",
        "ik",
        "--robot",
        "carm",
        "--target",
        "0 0.8 1.0",
        "--direction",
        "0 0 1",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(c["solutions"][0]["fk_position_error_m"].as_f64().unwrap() < 1e-9);
    // An unreachable pose is an answer, not bad input: JSON, status, exit 1.
    let out = medrob(&["kin", "ik", "--robot", "elbow6", "--pose", "5 0 0 0 0 0"]);
    assert_eq!(out.status.code(), Some(1));
    let e: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(e["solutions"].as_array().unwrap().is_empty());
    assert_eq!(e["status"], "unreachable");
    for bad in [
        vec!["kin", "fk", "--robot", "lbr7", "--q", "1 2"],
        vec!["kin", "ik", "--robot", "nothing", "--pose", "0 0 0 0 0 0"],
        vec!["kin", "ik", "--robot", "lbr7"],
    ] {
        let out = medrob(&bad);
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
        assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: "));
    }
}

#[test]
fn predict_runs_a_predictor_on_a_trace_and_rejects_bad_files() {
    let dir = temp_dir("predict");
    let csv = dir.join("pred.csv");
    let json = dir.join("measures.json");
    let run = |method: &str| {
        let out = medrob(&[
            "predict",
            "--trace",
            "assets/traces/r1_seed7.csv",
            "--method",
            method,
            "--horizon-ms",
            "100",
            "--eval-from-s",
            "60",
            "--out",
            csv.to_str().unwrap(),
            "--measures",
            json.to_str().unwrap(),
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        m["relative_rms"].as_f64().unwrap()
    };
    // No prediction is the reference; wLMS and MULIN beat it as on R1 (spec ST-5).
    assert!((run("none") - 1.0).abs() < 1e-12);
    let wlms = run("wlms");
    let mulin = run("mulin");
    assert!(
        wlms < 0.47 && mulin < 0.55 && wlms < mulin,
        "{wlms} {mulin}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_s,y0,predicted0"));
    assert_eq!(lines.count(), 2401, "one row per sample");
    // A bad trace is exit 2 with the file and line.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "0,1\n0.05,2\n0.1,oops\n").unwrap();
    let out = medrob(&["predict", "--trace", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.csv:3") && err.contains("oops"), "{err}");
    let uneven = dir.join("uneven.csv");
    std::fs::write(&uneven, "0,1\n0.05,2\n0.1,3\n0.3,4\n0.35,5\n").unwrap();
    let out = medrob(&["predict", "--trace", uneven.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("equidistant"));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn trace_writes_generator_g_and_predict_reads_it() {
    let dir = temp_dir("trace");
    let args = [
        "trace",
        "--preset",
        "R1",
        "--duration-s",
        "90",
        "--seed",
        "4",
        "--param",
        "pause_max_s=2",
    ];
    let out = medrob(&args);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(
        text.lines().filter(|l| !l.starts_with('#')).count(),
        1 + 1801
    );
    // The same seed gives the same trace.
    let again = medrob(&args);
    assert_eq!(out.stdout, again.stdout);
    let path = dir.join("t.csv");
    std::fs::write(&path, &text).unwrap();
    let p = medrob(&[
        "predict",
        "--trace",
        path.to_str().unwrap(),
        "--method",
        "mulin",
        "--horizon-ms",
        "100",
    ]);
    assert_eq!(
        p.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&p.stderr)
    );
    for bad in [
        vec!["trace", "--param", "nope=1"],
        vec!["trace", "--param", "period_s=nan"],
        vec!["trace", "--preset", "R7"],
        vec!["trace", "--duration-s", "-3"],
        vec!["trace", "--param", "period_s=0"],
    ] {
        let o = medrob(&bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(o.stdout.is_empty(), "{bad:?}");
    }
}

#[test]
fn bench_prediction_reports_every_predictor_and_the_book_ordering() {
    let out = medrob(&["bench", "prediction", "--seeds", "1", "--duration-s", "120"]);
    assert_eq!(out.status.code(), Some(0));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ps = j["predictors"].as_array().unwrap();
    let rel = |name: &str| {
        ps.iter()
            .find(|p| p["name"].as_str().unwrap().starts_with(name))
            .unwrap()["relative_rms_mean"]
            .as_f64()
            .unwrap()
    };
    assert!((rel("none") - 1.0).abs() < 1e-12);
    assert!(rel("wlms J 3, M 100") <= 0.47 && rel("mulin order 0") <= 0.55 && rel("lms") <= 0.75);
    assert!(rel("svrpred") <= 0.5 && rel("aosvr") <= 0.5 && rel("wsvr") <= 0.45);
    // On synthetic R1 SVRpred beats MULIN (as in the spec's prototype, ST-5 vs ST-7), so the
    // book's full chain need not hold; the flag must say what the measured order shows.
    let order: Vec<&str> = j["table_8_3_order_measured"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(order.len(), 4);
    assert_eq!((order[0], order[3]), ("wLMS", "LMS"), "{order:?}");
    assert_eq!(
        j["table_8_3_ordering_holds"],
        order == ["wLMS", "MULIN", "SVRpred", "LMS"]
    );
    assert!(
        ps.iter()
            .all(|p| p["us_per_sample"].as_f64().unwrap() > 0.0)
    );
    // The spec's goals are each reported with their value; the accuracy goals (ST-5, on
    // the worst seed) are met. ST-16's costs are wall-clock figures: reported, not asserted.
    let goals = j["spec_goals"].as_array().unwrap();
    assert_eq!(goals.len(), 10);
    for g in goals {
        assert_eq!(
            g["met"].as_bool().unwrap(),
            g["value"].as_f64().unwrap() <= g["limit"].as_f64().unwrap()
        );
        if !g["goal"].as_str().unwrap().starts_with("ST-16") {
            assert!(g["met"].as_bool().unwrap(), "{g}");
        }
    }
    assert_eq!(j["spec_ranking_holds"], true);
}

#[test]
fn drr_renders_a_c_arm_view_of_a_ct_and_rejects_bad_input() {
    let dir = temp_dir("drr");
    let png = dir.join("drr.png");
    let out = medrob(&[
        "drr",
        "--ct",
        "assets/phantoms/femur_ct.nii.gz",
        "--carm",
        "carm",
        "--q",
        "0.8 0 0.6 20 0",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["dims"], serde_json::json!([160, 200, 150]));
    // The command names the C-arm by its file: `carm.urdf` is the shipped one.
    let by_file = medrob(&[
        "drr",
        "--ct",
        "assets/phantoms/femur_ct.nii.gz",
        "--carm",
        "carm.urdf",
        "--q",
        "0.8 0 0.6 20 0",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(
        by_file.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&by_file.stderr)
    );
    let k: serde_json::Value = serde_json::from_slice(&by_file.stdout).unwrap();
    assert_eq!(k["attenuation"], j["attenuation"]);
    // The femur attenuates: through bone and soft tissue L reaches a few units.
    let max = j["attenuation"]["max"].as_f64().unwrap();
    assert!((3.0..15.0).contains(&max), "{max}");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    // The source and the detector are f apart, on the beam axis through the CT's centre.
    let v = |k: &str| {
        let a = j[k].as_array().unwrap();
        nalgebra::Vector3::new(
            a[0].as_f64().unwrap(),
            a[1].as_f64().unwrap(),
            a[2].as_f64().unwrap(),
        )
    };
    assert!(((v("detector_centre_mm") - v("source_mm")).norm() - 1000.0).abs() < 1e-6);
    let mid = (v("detector_centre_mm") + v("source_mm")) / 2.0;
    assert!((mid - v("ct_centre_mm")).norm() < 1e-6);
    // A phantom needs no file.
    let out = medrob(&[
        "drr",
        "--phantom",
        "head",
        "--spacing-mm",
        "3",
        "--q",
        "0.8 0 0.6 0 0",
        "--size-px",
        "32",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Bad input: exit 2, the flag or file named.
    let junk = dir.join("junk.nii");
    std::fs::write(&junk, b"junk").unwrap();
    let p = png.to_str().unwrap();
    for (args, says) in [
        (vec!["drr", "--q", "0.8 0 0.6 0 0", "--out", p], "--ct"),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--ct",
                "x.nii",
                "--q",
                "0.8 0 0.6 0 0",
                "--out",
                p,
            ],
            "not both",
        ),
        (
            vec!["drr", "--phantom", "head", "--q", "0.8 0 0.6", "--out", p],
            "--q",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--carm",
                "elbow6",
                "--q",
                "0 0 0 0 0 0",
                "--out",
                p,
            ],
            "not a C-arm",
        ),
        (
            vec![
                "drr",
                "--ct",
                junk.to_str().unwrap(),
                "--q",
                "0.8 0 0.6 0 0",
                "--out",
                p,
            ],
            "junk.nii",
        ),
        (
            vec![
                "drr",
                "--ct",
                "nowhere.nii.gz",
                "--q",
                "0.8 0 0.6 0 0",
                "--out",
                p,
            ],
            "nowhere.nii.gz",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--q",
                "0.8 0 0.6 0 0",
                "--size-px",
                "0",
                "--out",
                p,
            ],
            "--size-px",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--q",
                "0.8 0 0.6 0 0",
                "--pitch-mm",
                "nan",
                "--out",
                p,
            ],
            "--pitch-mm",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--spacing-mm",
                "0",
                "--q",
                "0.8 0 0.6 0 0",
                "--out",
                p,
            ],
            "--spacing-mm",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--q",
                "0.8 0 0.6 0 0",
                "--ct-at",
                "1 2",
                "--out",
                p,
            ],
            "--ct-at",
        ),
        (
            vec![
                "drr",
                "--phantom",
                "head",
                "--q",
                "0.8 0 0.6 0 0",
                "--out",
                "/no/such/dir/x.png",
            ],
            "does not exist",
        ),
    ] {
        let out = medrob(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_shipped_femur_ct_is_the_phantom_command_s_output() {
    let dir = temp_dir("phantom");
    let ct = dir.join("femur.nii.gz");
    let labels = dir.join("labels.nii");
    let mr = dir.join("mr.nii.gz");
    let out = medrob(&[
        "phantom",
        "--kind",
        "femur",
        "--spacing-mm",
        "1",
        "--out",
        ct.to_str().unwrap(),
        "--labels-out",
        labels.to_str().unwrap(),
        "--mr-out",
        mr.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let made = medrob::imaging::nifti_io::read_volume(&ct).unwrap();
    let shipped =
        medrob::imaging::nifti_io::read_volume(&root().join("assets/phantoms/femur_ct.nii.gz"))
            .unwrap();
    assert_eq!(made.dims(), shipped.dims());
    assert!(
        made.data() == shipped.data(),
        "assets/phantoms/femur_ct.nii.gz is stale: regenerate it"
    );
    assert_eq!(made.world_from_index(), shipped.world_from_index());
    let l = medrob::imaging::nifti_io::read_volume(&labels).unwrap();
    assert!(l.data().iter().all(|v| (0.0..=9.0).contains(v)));
    assert!(medrob::imaging::nifti_io::read_volume(&mr).is_ok());
    let out = medrob(&[
        "phantom",
        "--kind",
        "head",
        "--spacing-mm",
        "-1",
        "--out",
        ct.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bench_registration_reports_drr_icp_mi_and_landmark_figures() {
    let out = medrob(&["bench", "registration", "--repeats", "1", "--quick"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let d = &j["drr"];
    assert_eq!(d["volume"], serde_json::json!([256, 256, 256]));
    for k in [
        "siddon_images_per_s",
        "siddon_whole_box_images_per_s",
        "marched_images_per_s",
        "siddon_over_marched_speed",
        "solids_images_per_s",
        "solids_over_siddon_speed",
    ] {
        assert!(d[k].as_f64().unwrap() > 0.0, "{k}");
    }
    // The 0.9 mm voxel DRR is within a few per cent of the exact image of the solids.
    assert!(
        d["siddon_vs_solids_mean_error_relative"].as_f64().unwrap() < 0.03,
        "{d}"
    );
    // The marcher at half a voxel agrees with the exact sums to a few per cent.
    assert!(d["marched_max_error_relative"].as_f64().unwrap() < 0.05);
    // ICP: both sizes land within 0.5° and 0.3 mm. The k-d tree's speed-up is a wall-clock
    // figure for the note, not for a test (at the quick size normals can cost more than it saves).
    let icp = j["icp"].as_array().unwrap();
    assert_eq!(icp.len(), 2);
    for r in icp {
        let ratio = r["brute_over_kdtree"].as_f64().unwrap();
        assert!(ratio.is_finite() && ratio > 0.0, "{r}");
        assert!(
            r["rotation_error_deg"].as_f64().unwrap() < 0.5
                && r["translation_error_mm"].as_f64().unwrap() < 0.3,
            "{r}"
        );
    }
    assert_eq!(icp[1]["brute_force_scaled"], serde_json::json!(true));
    let mi = &j["mi"];
    assert!(mi["tre_mm"].as_f64().unwrap() < 1.5, "{mi}");
    assert!(mi["mi"].as_f64().unwrap() > mi["mi_start"].as_f64().unwrap());
    for l in j["landmark"].as_array().unwrap() {
        assert!(l["svd_us"].as_f64().unwrap() > 0.0 && l["linearised_us"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn register_example_landmark_then_icp_recovers_the_truth_and_bad_files_exit_2() {
    let dir = temp_dir("register");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let out = medrob(&["register", "example", "--out", &d(""), "--seed", "3"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let matrix = |v: &serde_json::Value| json_matrix(&v["transform"]);
    // The moving-frame target through a transform, compared with the truth: the TRE.
    let target: Vec<f64> = truth["target_in_moving_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let apply = |m: &[Vec<f64>]| -> Vec<f64> {
        (0..3)
            .map(|i| m[i][0] * target[0] + m[i][1] * target[1] + m[i][2] * target[2] + m[i][3])
            .collect()
    };
    let true_target = apply(&matrix(&truth));
    let tre = |v: &serde_json::Value| -> f64 {
        let p = apply(&matrix(v));
        (0..3)
            .map(|i| (p[i] - true_target[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };

    let out = medrob(&[
        "register",
        "landmark",
        "--fixed",
        &d("landmarks_fixed.csv"),
        "--moving",
        &d("landmarks_moving.csv"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(dir.join("lm.json"), &out.stdout).unwrap();
    let lm: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(lm["points"].as_u64(), Some(4));
    assert_eq!(lm["residuals"][0]["name"].as_str(), Some("nasion"));
    let fre = lm["fre"].as_f64().unwrap();
    assert!(
        fre > 0.0 && fre < 1.5,
        "FRE {fre} with 0.3 mm landmark noise"
    );
    let tre_landmark = tre(&lm);

    // The landmark answer seeds ICP on the 600 digitised points, which must do better.
    let out = medrob(&[
        "register",
        "icp",
        "--fixed",
        &d("head_surface.ply"),
        "--moving",
        &d("digitised.csv"),
        "--init",
        &d("lm.json"),
        "--moved-out",
        &d("moved.ply"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let icp: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tre_icp = tre(&icp);
    assert!(
        tre_icp < 0.5,
        "ICP TRE {tre_icp} mm (landmarks {tre_landmark} mm)"
    );
    assert!(icp["plane_rms"].as_f64().unwrap() < 0.45, "{icp}");
    assert!(
        std::fs::read_to_string(dir.join("moved.ply"))
            .unwrap()
            .starts_with("ply")
    );
    // Point-to-point from the same start also converges, but no better than point-to-plane.
    let out = medrob(&[
        "register",
        "icp",
        "--fixed",
        &d("head_surface.ply"),
        "--moving",
        &d("digitised.csv"),
        "--init",
        &d("lm.json"),
        "--metric",
        "point-to-point",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let p2p: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(tre(&p2p) < 1.5, "point-to-point TRE {}", tre(&p2p));

    // Swapping two landmarks' names in one file is caught by the FRE gate and the order diagnostic.
    let swapped = std::fs::read_to_string(dir.join("landmarks_moving.csv"))
        .unwrap()
        .replace("tragus_left", "TMP")
        .replace("tragus_right", "tragus_left")
        .replace("TMP", "tragus_right");
    std::fs::write(dir.join("swapped.csv"), swapped).unwrap();
    let out = medrob(&[
        "register",
        "landmark",
        "--fixed",
        &d("landmarks_fixed.csv"),
        "--moving",
        &d("swapped.csv"),
        "--max-fre",
        "2",
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let bad: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(bad["better_order"].is_object(), "{bad}");

    // Bad files: exit 2 naming the file and the line.
    std::fs::write(dir.join("bad.csv"), "x,y,z\n1,2,3\n4,five,6\n7,8,9\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "register".into(),
                "landmark".into(),
                "--fixed".into(),
                d("bad.csv"),
                "--moving".into(),
                d("landmarks_moving.csv"),
            ],
            "bad.csv:3",
        ),
        (
            vec![
                "register".into(),
                "icp".into(),
                "--fixed".into(),
                d("head_surface.ply"),
                "--moving".into(),
                d("bad.csv"),
            ],
            "bad.csv:3",
        ),
        (
            vec![
                "register".into(),
                "icp".into(),
                "--fixed".into(),
                d("missing.ply"),
                "--moving".into(),
                d("digitised.csv"),
            ],
            "missing.ply",
        ),
        (
            vec![
                "register".into(),
                "icp".into(),
                "--fixed".into(),
                d("head_surface.ply"),
                "--moving".into(),
                d("digitised.csv"),
                "--init".into(),
                "1 2 nan 0 0 0".into(),
            ],
            "--init",
        ),
        (
            vec![
                "register".into(),
                "icp".into(),
                "--fixed".into(),
                d("head_surface.ply"),
                "--moving".into(),
                d("digitised.csv"),
                "--trim".into(),
                "0".into(),
            ],
            "trim",
        ),
        (
            vec![
                "register".into(),
                "landmark".into(),
                "--fixed".into(),
                d("landmarks_fixed.csv"),
                "--moving".into(),
                d("digitised.csv"),
            ],
            "landmark",
        ),
    ];
    assert_bad_inputs(&[], &cases);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn register_handeye_calibrates_the_example_and_refuses_bad_pose_sets() {
    let dir = temp_dir("handeye");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let out = medrob(&["register", "example", "--out", &d(""), "--seed", "5"]);
    assert_eq!(out.status.code(), Some(0));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let translation = |v: &serde_json::Value| -> Vec<f64> {
        v["translation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let dist = |a: &[f64], b: &[f64]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    let run = |args: &[&str]| {
        let mut all = vec!["register", "handeye"];
        all.extend_from_slice(args);
        medrob(&all)
    };
    let robot = d("handeye_robot.csv");
    let tracker = d("handeye_tracker.csv");
    let out = run(&["--robot", &robot, "--tracker", &tracker, "--max-rms", "1"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let he: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(he["rank"].as_u64(), Some(24));
    // Spec TV-HE-2 bounds (0.1 mm, 0.1° tracker noise): t_X < 0.4 mm, t_Y < 2.5 mm.
    let tx = dist(
        &translation(&he["flange_from_marker"]),
        &translation(&truth["handeye"]["flange_from_marker"]),
    );
    let ty = dist(
        &translation(&he["robot_from_camera"]),
        &translation(&truth["handeye"]["robot_from_camera"]),
    );
    assert!(tx < 0.4 && ty < 2.5, "t_X {tx} mm, t_Y {ty} mm");
    assert_eq!(he["residuals"].as_array().unwrap().len(), 20);
    // The book's form and ART run too.
    for extra in [
        &["--form", "book"][..],
        &["--art-sweeps", "3000"][..],
        &["--orthonormalise", "euler-median"][..],
    ] {
        let mut args = vec!["--robot", robot.as_str(), "--tracker", tracker.as_str()];
        args.extend_from_slice(extra);
        let out = run(&args);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // Position-only: the tracker's translations alone.
    let points: String = std::fs::read_to_string(dir.join("handeye_tracker.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').take(3).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(dir.join("points.csv"), points).unwrap();
    let out = run(&["--robot", &robot, "--tracker", &d("points.csv")]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let po: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(po["kind"].as_str(), Some("position_only"));
    assert_eq!(po["rank"].as_u64(), Some(15));
    let tx = dist(
        &translation(&po["flange_from_marker"]),
        &translation(&truth["handeye"]["flange_from_marker"]),
    );
    assert!(tx < 0.6, "position-only t_X {tx} mm");
    // A tight --max-rms fails with exit 1.
    let out = run(&[
        "--robot",
        &robot,
        "--tracker",
        &tracker,
        "--max-rms",
        "0.001",
    ]);
    assert_eq!(out.status.code(), Some(1));

    // Bad input: exit 2 naming the file and line, or the reason.
    let text = std::fs::read_to_string(dir.join("handeye_tracker.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = "1,2,3,0.5,0.5,0.5,0.1".into();
    std::fs::write(dir.join("badq.csv"), lines.join("\n")).unwrap();
    lines[3] = "1,2,3,x,0,0,0".into();
    std::fs::write(dir.join("badnum.csv"), lines.join("\n")).unwrap();
    std::fs::write(
        dir.join("two.csv"),
        text.lines().take(3).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let robot_two: String = std::fs::read_to_string(&robot)
        .unwrap()
        .lines()
        .take(3)
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("robot_two.csv"), robot_two).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--robot".into(),
                robot.clone(),
                "--tracker".into(),
                d("badq.csv"),
            ],
            "badq.csv:4",
        ),
        (
            vec![
                "--robot".into(),
                robot.clone(),
                "--tracker".into(),
                d("badnum.csv"),
            ],
            "badnum.csv:4",
        ),
        (
            vec![
                "--robot".into(),
                robot.clone(),
                "--tracker".into(),
                d("two.csv"),
            ],
            "pair row by row",
        ),
        (
            vec![
                "--robot".into(),
                d("robot_two.csv"),
                "--tracker".into(),
                d("two.csv"),
            ],
            "under-determined",
        ),
        (
            vec![
                "--robot".into(),
                robot.clone(),
                "--tracker".into(),
                d("nothing.csv"),
            ],
            "nothing.csv",
        ),
        (
            vec![
                "--robot".into(),
                robot.clone(),
                "--tracker".into(),
                tracker.clone(),
                "--rotation-weight".into(),
                "-1".into(),
            ],
            "--rotation-weight",
        ),
    ];
    assert_bad_inputs(&["register", "handeye"], &cases);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn register_mi_aligns_the_example_mr_onto_its_ct_and_rejects_bad_volumes() {
    let dir = temp_dir("register_mi");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let out = medrob(&["register", "example", "--out", &d(""), "--seed", "2"]);
    assert_eq!(out.status.code(), Some(0));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let matrix = json_matrix;
    let out = medrob(&[
        "register",
        "mi",
        "--fixed",
        &d("ct.nii.gz"),
        "--moving",
        &d("mr.nii.gz"),
        "--moved-out",
        &d("mr_on_ct.nii.gz"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The worst displacement over a 100 mm cube about the centre (the TRE of the volume).
    let (a, b) = (matrix(&r["transform"]), matrix(&truth["mi"]["transform"]));
    let mut worst = 0.0f64;
    for c in 0..8 {
        let p = [
            50.0 * if c & 1 == 1 { 1.0 } else { -1.0 },
            50.0 * if c & 2 == 2 { 1.0 } else { -1.0 },
            50.0 * if c & 4 == 4 { 1.0 } else { -1.0 },
        ];
        let e: f64 = (0..3)
            .map(|i| {
                let pa = a[i][0] * p[0] + a[i][1] * p[1] + a[i][2] * p[2] + a[i][3];
                let pb = b[i][0] * p[0] + b[i][1] * p[1] + b[i][2] * p[2] + b[i][3];
                (pa - pb).powi(2)
            })
            .sum::<f64>()
            .sqrt();
        worst = worst.max(e);
    }
    assert!(worst < 1.0, "TRE over the 100 mm cube {worst} mm: {r}");
    assert!(r["mi_bits"].as_f64().unwrap() > r["mi_start_bits"].as_f64().unwrap() + 0.3);
    assert!(
        std::fs::metadata(dir.join("mr_on_ct.nii.gz"))
            .unwrap()
            .len()
            > 1000
    );
    // The resampled MR on the CT grid registers to the identity.
    let out = medrob(&[
        "register",
        "mi",
        "--fixed",
        &d("ct.nii.gz"),
        "--moving",
        &d("mr_on_ct.nii.gz"),
        "--levels",
        "1",
        "--init",
        "0 0 0 0 0 0",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        again["transform"]["rotation_angle_deg"].as_f64().unwrap() < 0.5,
        "{again}"
    );

    std::fs::write(dir.join("junk.nii"), b"not a nifti file at all").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--fixed".into(),
                d("junk.nii"),
                "--moving".into(),
                d("mr.nii.gz"),
            ],
            "junk.nii",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("none.nii.gz"),
            ],
            "none.nii.gz",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("mr.nii.gz"),
                "--fixed-window".into(),
                "100 -5".into(),
            ],
            "--fixed-window",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("mr.nii.gz"),
                "--bins".into(),
                "1".into(),
            ],
            "--bins",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("mr.nii.gz"),
                "--bins".into(),
                "4096".into(),
            ],
            "cells",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("mr.nii.gz"),
                "--init".into(),
                "5000 0 0 0 0 0".into(),
            ],
            "overlap",
        ),
        (
            vec![
                "--fixed".into(),
                d("ct.nii.gz"),
                "--moving".into(),
                d("landmarks_fixed.csv"),
            ],
            "landmarks_fixed.csv",
        ),
    ];
    assert_bad_inputs(&["register", "mi"], &cases);
    let _ = std::fs::remove_dir_all(dir);
}

/// Each case (the arguments after `prefix`, a text the error must contain) exits 2 with an
/// `error: ` line naming it.
fn assert_bad_inputs(prefix: &[&str], cases: &[(Vec<String>, &str)]) {
    for (args, needle) in cases {
        let mut all: Vec<&str> = prefix.to_vec();
        all.extend(args.iter().map(String::as_str));
        let out = medrob(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
}

/// The 4 × 4 `matrix` of a transform in a `register` answer, as rows.
fn json_matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v["matrix"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// `register landmark|icp|mi --record`: the registration as a recording (fixed, given and
/// registered points; landmark residuals; ICP's residual per iteration; MI's middle slices
/// before and after), and a bad destination is exit 2 before anything is computed.
#[test]
fn register_record_writes_the_registration_for_the_viewer() {
    let dir = temp_dir("register-record");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    assert_eq!(
        medrob(&["register", "example", "--out", &d(""), "--seed", "5"])
            .status
            .code(),
        Some(0)
    );
    let entities = |rrd: &str| -> Vec<String> {
        rrd_recording(std::path::Path::new(rrd))
            .all_entities_sorted()
            .iter()
            .map(|e| e.to_string())
            .collect()
    };
    let lm = medrob(&[
        "register",
        "landmark",
        "--fixed",
        &d("landmarks_fixed.csv"),
        "--moving",
        &d("landmarks_moving.csv"),
        "--record",
        &d("lm.rrd"),
    ]);
    assert_eq!(
        lm.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&lm.stderr)
    );
    std::fs::write(d("lm.json"), &lm.stdout).unwrap();
    let e = entities(&d("lm.rrd"));
    for want in [
        "/registration/fixed",
        "/registration/moving_given",
        "/registration/moving_registered",
        "/registration/residuals",
    ] {
        assert!(e.iter().any(|x| x == want), "{want} missing from {e:?}");
    }
    let icp = medrob(&[
        "register",
        "icp",
        "--fixed",
        &d("head_surface.ply"),
        "--moving",
        &d("digitised.csv"),
        "--init",
        &d("lm.json"),
        "--record",
        &d("icp.rrd"),
    ]);
    assert_eq!(
        icp.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&icp.stderr)
    );
    let e = entities(&d("icp.rrd"));
    assert!(e.iter().any(|x| x == "/metrics/residual_rms"), "{e:?}");
    assert!(!e.iter().any(|x| x == "/registration/residuals"), "{e:?}");
    let mi = medrob(&[
        "register",
        "mi",
        "--fixed",
        &d("ct.nii.gz"),
        "--moving",
        &d("mr.nii.gz"),
        "--levels",
        "1",
        "--record",
        &d("mi.rrd"),
    ]);
    assert_eq!(
        mi.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&mi.stderr)
    );
    let e = entities(&d("mi.rrd"));
    for plane in ["sagittal", "coronal", "axial"] {
        for set in ["fixed", "moving_before", "moving_after"] {
            let want = format!("/slices/{plane}/{set}");
            assert!(e.contains(&want), "{want} missing from {e:?}");
        }
    }
    for bad in [d(""), d("no/such/dir/x.rrd")] {
        let out = medrob(&[
            "register",
            "icp",
            "--fixed",
            &d("head_surface.ply"),
            "--moving",
            &d("digitised.csv"),
            "--record",
            &bad,
        ]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(out.stdout.is_empty());
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// `medrob nlocalizer` on TV-NLOC-1's dots (spec §9.3): the map M and the target's frame
/// point exactly; rod 1 and rod 3 of one N swapped fail the parallel-rod check (exit 1); a
/// custom box file gives the same answer as the default it spells out; bad input is exit 2.
#[test]
fn nlocalizer_registers_tv_nloc_1_and_catches_a_swapped_rod() {
    let dir = temp_dir("nlocalizer");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let dots =
        "u,v\n56,136\n56,216\n56,376\n456,376\n456,296\n456,136\n136,496\n216,496\n376,496\n";
    std::fs::write(d("dots.csv"), dots).unwrap();
    std::fs::write(
        d("box.csv"),
        "# rod1_x rod1_y rod3_x rod3_y z0 length\n-100 -60 -100 60 0 120\n100 60 100 -60 0 120\n-60 120 60 120 0 120\n",
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["nlocalizer", "--pixel-mm", "0.5 0.5", "--target", "302 194"];
        args.extend_from_slice(extra);
        medrob(&args)
    };
    for extra in [
        vec!["--dots", &d("dots.csv")],
        vec!["--dots", &d("dots.csv"), "--box", &d("box.csv")],
    ] {
        let out = run(&extra);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let m: Vec<f64> = j["frame_from_pixel"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect();
        let want = [0.5, 0.0, -128.0, 0.0, 0.5, -128.0, 0.0, 0.0, 40.0];
        for (a, b) in m.iter().zip(want) {
            assert!((a - b).abs() < 1e-9, "{m:?}");
        }
        let f: Vec<f64> = j["targets"][0]["frame_mm"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for (a, b) in f.iter().zip([23.0, -31.0, 40.0]) {
            assert!((a - b).abs() < 1e-9, "{f:?}");
        }
        assert_eq!(j["consistent"], true);
    }
    // Rod 1 and rod 3 of the left N swapped: the answer is computed but inconsistent.
    std::fs::write(
        d("swapped.csv"),
        dots.replace("56,136\n56,216\n56,376", "56,376\n56,216\n56,136"),
    )
    .unwrap();
    let out = run(&["--dots", &d("swapped.csv")]);
    assert_eq!(out.status.code(), Some(1));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(j["rod_residual_mm"].as_f64().unwrap() > 0.5);
    std::fs::write(d("few.csv"), "56,136\n56,216\n").unwrap();
    std::fs::write(d("bad_box.csv"), "-100 -60 -100 60 0 abc\n").unwrap();
    std::fs::write(
        d("line.csv"),
        "0,0\n1,0\n2,0\n3,0\n4,0\n5,0\n6,0\n7,0\n8,0\n",
    )
    .unwrap();
    assert_bad_inputs(
        &["nlocalizer"],
        &[
            (
                vec!["--dots".into(), d("few.csv")],
                "2 dots for 3 N-localizers",
            ),
            (
                vec![
                    "--dots".into(),
                    d("dots.csv"),
                    "--box".into(),
                    d("bad_box.csv"),
                ],
                "bad_box.csv:1: column 6",
            ),
            (
                vec![
                    "--dots".into(),
                    d("dots.csv"),
                    "--pixel-mm".into(),
                    "nan 1".into(),
                ],
                "--pixel-mm",
            ),
            (
                vec![
                    "--dots".into(),
                    d("dots.csv"),
                    "--pixel-mm".into(),
                    "0 1".into(),
                ],
                "--pixel-mm",
            ),
            (
                vec![
                    "--dots".into(),
                    d("dots.csv"),
                    "--target".into(),
                    "1".into(),
                ],
                "--target",
            ),
            (
                vec!["--dots".into(), d("dots.csv"), "--tolerance-mm=-1".into()],
                "--tolerance-mm",
            ),
            (vec!["--dots".into(), d("line.csv")], "collinear"),
            (vec!["--dots".into(), d("")], "is a folder"),
            (vec!["--dots".into(), d("missing.csv")], "missing.csv"),
        ],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// `register warp`: a pincushion distortion of a 9 × 9 calibration grid (Example 5.7's kind)
/// is corrected by the TPS and the cubic: at points between the grid's the corrected
/// positions land within 0.15 mm of the truth where the distortion moved them by millimetres;
/// bad input is exit 2.
#[test]
fn register_warp_corrects_a_grid_distortion_between_the_grid_points() {
    let dir = temp_dir("warp");
    let d = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let distort = |x: f64, y: f64| {
        let k = 3e-6 * (x * x + y * y);
        (x * (1.0 + k) + 2e-4 * y * y, y * (1.0 + k) + 1.5)
    };
    let (mut truth, mut measured) = (String::from("x,y\n"), String::from("x,y\n"));
    for i in -4..=4 {
        for j in -4..=4 {
            let (x, y) = (i as f64 * 25.0, j as f64 * 25.0);
            let (mx, my) = distort(x, y);
            truth.push_str(&format!("{x},{y}\n"));
            measured.push_str(&format!("{mx},{my}\n"));
        }
    }
    let between: Vec<(f64, f64)> = (0..12)
        .map(|k| (-80.0 + 13.7 * k as f64, 60.0 - 11.3 * k as f64))
        .collect();
    let mut extra = String::from("x,y\n");
    for &(x, y) in &between {
        let (mx, my) = distort(x, y);
        extra.push_str(&format!("{mx},{my}\n"));
    }
    std::fs::write(d("true.csv"), truth).unwrap();
    std::fs::write(d("measured.csv"), measured).unwrap();
    std::fs::write(d("extra.csv"), extra).unwrap();
    for model in ["tps", "cubic"] {
        let out = medrob(&[
            "register",
            "warp",
            "--fixed",
            &d("true.csv"),
            "--moving",
            &d("measured.csv"),
            "--model",
            model,
            "--apply",
            &d("extra.csv"),
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(j["points"], 81);
        assert!(
            j["leave_one_out"]["rms"].as_f64().unwrap() < 0.2,
            "{model}: {}",
            j["leave_one_out"]
        );
        let applied = j["applied"].as_array().unwrap();
        for (p, &(x, y)) in applied.iter().zip(&between) {
            let (px, py) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            let moved = {
                let (mx, my) = distort(x, y);
                (mx - x).hypot(my - y)
            };
            let err = (px - x).hypot(py - y);
            assert!(
                err < 0.15 && moved > 1.0,
                "{model}: {err} mm after, {moved} mm before"
            );
        }
    }
    // The TPS interpolates: zero residual at the grid.
    let out = medrob(&[
        "register",
        "warp",
        "--fixed",
        &d("true.csv"),
        "--moving",
        &d("measured.csv"),
        "--apply",
        &d("extra.csv"),
        "--moved-out",
        &d("corrected.csv"),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(j["fit"]["max"].as_f64().unwrap() < 1e-6);
    assert_eq!(
        std::fs::read_to_string(d("corrected.csv"))
            .unwrap()
            .lines()
            .count(),
        between.len() + 1
    );
    std::fs::write(d("few.csv"), "x,y\n0,0\n1,0\n2,1\n3,3\n").unwrap();
    std::fs::write(d("three_d.csv"), "x,y,z\n0,0,0\n1,0,0\n0,1,0\n").unwrap();
    let base = |f: &str, m: &str| vec!["--fixed".to_string(), d(f), "--moving".into(), d(m)];
    assert_bad_inputs(
        &["register", "warp"],
        &[
            (
                [
                    base("few.csv", "few.csv"),
                    vec!["--model".into(), "cubic".into()],
                ]
                .concat(),
                "at least 10",
            ),
            (base("three_d.csv", "three_d.csv"), "2-D"),
            (
                base("true.csv", "few.csv"),
                "81 fixed points but 4 moving points",
            ),
            (
                [
                    base("true.csv", "measured.csv"),
                    vec!["--smoothing=-1".into()],
                ]
                .concat(),
                "--smoothing",
            ),
            (
                [
                    base("true.csv", "measured.csv"),
                    vec![
                        "--model".into(),
                        "cubic".into(),
                        "--smoothing".into(),
                        "2".into(),
                    ],
                ]
                .concat(),
                "--smoothing",
            ),
            (
                [
                    base("true.csv", "measured.csv"),
                    vec!["--moved-out".into(), d("x.csv")],
                ]
                .concat(),
                "give --apply",
            ),
            (
                [
                    base("true.csv", "measured.csv"),
                    vec!["--apply".into(), d("three_d.csv")],
                ]
                .concat(),
                "--apply",
            ),
            (base("true.csv", "missing.csv"), "missing.csv"),
        ],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// `bench planning` on a 600-beam plan: both solvers find the same least total weight, and
/// pruning leaves fewer rows than deduplication, which leaves fewer than were generated.
#[test]
fn bench_planning_solves_one_plan_by_both_solvers() {
    let out = medrob(&["bench", "planning", "--beams", "600"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let b: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(b["beams"], 600);
    let rows: Vec<u64> = (0..3).map(|k| b["rows"][k].as_u64().unwrap()).collect();
    assert!(rows[0] > rows[1] && rows[1] > rows[2], "{rows:?}");
    if b["feasible"] == true {
        let (s, i) = (
            b["optimum_cgy"][0].as_f64().unwrap(),
            b["optimum_cgy"][1].as_f64().unwrap(),
        );
        assert!((s - i).abs() <= 1e-4 * s, "{s} against {i}");
    }
    let bad = medrob(&["bench", "planning", "--beams", "5"]);
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn bench_control_reports_the_ticks_the_qp_the_queries_and_the_knee_rtf() {
    let out = medrob(&["bench", "control"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "wall_tick_us",
        "replication_tick_us",
        "replication_update_us",
        "cardiac_tick_us",
        "cardiac_over_replication_ratio",
        "wall_one_closed_form_us",
        "qp_one_over_closed_form_ratio",
        "region_query_us",
        "parry_signed_distance_us",
        "bone_removal_us",
        "knee_rtf_recording_on",
        "knee_rtf_recording_off",
    ] {
        let v = j[k].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "{k}: {v}");
    }
    let qp = j["qp_us"].as_array().unwrap();
    assert_eq!(qp.len(), 3);
    assert!(qp.iter().all(|v| v.as_f64().unwrap() > 0.0));
}

/// `--inputs-out` logs what the hands wrote; `--inputs` replays it on the scene with its
/// hands taken out, to the same final state and metrics bit for bit; a log that does not fit
/// the scene is exit 2 naming the file and the line.
#[test]
fn run_logs_its_inputs_and_replays_them_bit_for_bit() {
    let dir = temp_dir("inputs");
    let log = dir.join("in.jsonl");
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let scene = "scenes/replication_tremor.toml";
    let short = ["--set", "scene.duration_s=3"];
    let out = medrob(
        &[
            &[
                "run",
                scene,
                "-q",
                "--inputs-out",
                &s(&log),
                "--report",
                &s(&a),
            ],
            &short[..],
        ]
        .concat(),
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "3 s: the circle is not complete"
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.lines().count() > 1000, "a pose every tick");
    let out = medrob(
        &[
            &["run", scene, "-q", "--inputs", &s(&log), "--report", &s(&b)],
            &short[..],
        ]
        .concat(),
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ra: serde_json::Value = serde_json::from_slice(&std::fs::read(&a).unwrap()).unwrap();
    let rb: serde_json::Value = serde_json::from_slice(&std::fs::read(&b).unwrap()).unwrap();
    assert_eq!(ra["final_state_digest"], rb["final_state_digest"]);
    assert_eq!(ra["metrics"], rb["metrics"]);
    // Without the log the master does not move: the replay is what moved it.
    let empty = dir.join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let out = medrob(
        &[
            &[
                "run",
                scene,
                "-q",
                "--inputs",
                &s(&empty),
                "--report",
                &s(&b),
            ],
            &short[..],
        ]
        .concat(),
    );
    assert_eq!(out.status.code(), Some(1));
    let rb: serde_json::Value = serde_json::from_slice(&std::fs::read(&b).unwrap()).unwrap();
    assert_ne!(ra["final_state_digest"], rb["final_state_digest"]);
    let bad = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        s(&p)
    };
    let cases = vec![
        (
            vec![
                scene.into(),
                "--inputs".into(),
                bad(
                    "nan.jsonl",
                    "{\"tick\":0,\"input\":\"surgeon\",\"value\":[0.5,0,0.45,0,0,0,0]}\n",
                ),
            ],
            "nan.jsonl: line 1: [0.5, 0.0, 0.45, 0.0, 0.0, 0.0, 0.0] is not a pose value for \"surgeon\"",
        ),
        (
            vec![
                scene.into(),
                "--inputs".into(),
                bad(
                    "who.jsonl",
                    "{\"tick\":0,\"input\":\"nobody\",\"value\":[1]}\n",
                ),
            ],
            "who.jsonl: line 1: the scene has no input \"nobody\"",
        ),
        (
            vec![
                scene.into(),
                "--inputs".into(),
                bad(
                    "order.jsonl",
                    "{\"tick\":3,\"input\":\"surgeon.clutch\",\"value\":[1]}\n{\"tick\":2,\"input\":\"surgeon.clutch\",\"value\":[1]}\n",
                ),
            ],
            "order.jsonl: line 2: tick 2 is before the previous line's tick 3",
        ),
        (
            vec![scene.into(), "--inputs".into(), s(&dir)],
            "is a folder",
        ),
        (
            vec!["scenes/two_arms.toml".into(), "--inputs".into(), s(&log)],
            "the scene has no inputs to replay",
        ),
        (
            vec![
                scene.into(),
                "--inputs".into(),
                s(&log),
                "--inputs-out".into(),
                s(&log),
            ],
            "would destroy the input",
        ),
    ];
    assert_bad_inputs(&["run"], &cases);
    let _ = std::fs::remove_dir_all(dir);
}

/// `--junit` writes one testcase per expectation, its bound as the name; an unmet one is a
/// `<failure>` (never an `<error>`) whose message has the value and the bound. The XML parses,
/// whatever the scene's name holds.
#[test]
fn run_writes_junit_xml_with_a_testcase_per_expectation() {
    let dir = temp_dir("junit");
    let xml_path = dir.join("r.xml");
    let p = xml_path.to_str().unwrap();
    let scene = "scenes/replication_tremor.toml";
    let short = "scene.duration_s=3";
    let out = medrob(&[
        "run",
        scene,
        "-q",
        "--set",
        short,
        "--set",
        "scene.name=\"<a & 'b'>\"",
        "--junit",
        p,
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&xml_path).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("well-formed XML");
    let suite = doc
        .descendants()
        .find(|n| n.has_tag_name("testsuite"))
        .unwrap();
    assert_eq!(suite.attribute("name"), Some("<a & 'b'>"));
    assert_eq!(suite.attribute("errors"), Some("0"));
    let cases: Vec<_> = suite
        .children()
        .filter(|n| n.has_tag_name("testcase"))
        .collect();
    assert_eq!(cases.len(), 4, "one per expectation");
    let failed: Vec<_> = cases
        .iter()
        .filter_map(|c| c.children().find(|n| n.has_tag_name("failure")))
        .collect();
    // 3 s of an 11.5-s circle: the radius is off; the tremor is still filtered.
    assert_eq!(
        suite.attribute("failures"),
        Some(failed.len().to_string().as_str())
    );
    assert!(!failed.is_empty());
    let radius = cases
        .iter()
        .find(|c| c.attribute("name").unwrap().contains("tool_radius_mm"))
        .unwrap();
    let m = radius
        .children()
        .find(|n| n.has_tag_name("failure"))
        .and_then(|f| f.attribute("message"))
        .unwrap();
    assert!(
        m.starts_with("value ")
            && m.contains(
                "does not meet 1.98182 ≤ replicator.replication.tool_radius_mm ≤ 2.00182"
            ),
        "{m}"
    );
    // The scene's own path cannot be the XML's.
    let out = medrob(&["run", scene, "--junit", scene]);
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(dir);
}

/// `medrob plan` on the shipped lung plan (book §6.2): a feasible plan whose tumour gets at
/// least the prescription at 95 % of its points and whose organs stay within their maxima
/// (on the 1-mm evaluation grid the constraints, set on the 2-mm grid, may be passed between
/// grid points by at most a few per cent); every beam with weight is in the plan file, on a
/// node of the route, and its monitor units add up to the LP's total weight. The recording
/// verifies. A prescription too tight to meet exits 1 with the violated groups named, and a
/// scene without `[plan]` is bad input.
#[test]
fn plan_gives_a_feasible_lung_plan_its_dvh_and_a_route_over_the_nodes() {
    let dir = temp_dir("plan_lung");
    let out_json = dir.join("plan.json");
    let rrd = dir.join("plan.rrd");
    let out = medrob(&[
        "plan",
        "scenes/lung_plan.toml",
        "--out",
        out_json.to_str().unwrap(),
        "--record",
        rrd.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("result: FEASIBLE"), "{text}");
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    assert_eq!(p["feasible"], true);
    let structures = p["evaluation"]["structures"].as_array().unwrap();
    let get = |id: &str| {
        structures
            .iter()
            .find(|s| s["id"] == id)
            .unwrap_or_else(|| panic!("{id}"))
    };
    let tumour = get("tumour");
    assert!(tumour["d95_cgy"].as_f64().unwrap() >= 2000.0, "{tumour}");
    assert!(tumour["v_presc_pct"].as_f64().unwrap() >= 95.0, "{tumour}");
    for (organ, max) in [("spine", 600.0), ("oesophagus", 800.0), ("heart", 800.0)] {
        let s = get(organ);
        assert!(s["max_cgy"].as_f64().unwrap() <= 1.05 * max, "{s}");
    }
    assert!(get("lung_left")["limit_cgy"].is_null());
    let nodes = p["nodes"].as_array().unwrap();
    let beams: Vec<&serde_json::Value> = nodes
        .iter()
        .flat_map(|n| n["beams"].as_array().unwrap())
        .collect();
    assert_eq!(
        beams.len() as u64,
        p["report"]["beams_used"].as_u64().unwrap()
    );
    let total: f64 = beams
        .iter()
        .map(|b| b["weight_cgy"].as_f64().unwrap())
        .sum();
    let lp = p["report"]["objective_cgy"].as_f64().unwrap();
    assert!((total - lp).abs() <= 1e-6 * lp, "{total} against {lp}");
    let mu: f64 = beams.iter().map(|b| b["mu"].as_f64().unwrap()).sum();
    let on = p["beam_on_s"].as_f64().unwrap();
    assert!(
        (mu / p["mu_per_s"].as_f64().unwrap() - on).abs() < 1e-6 * on,
        "{mu} MU, {on} s"
    );
    for n in nodes {
        let src: Vec<f64> = n["source_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let c: Vec<f64> = p["target_centre_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let r =
            ((src[0] - c[0]).powi(2) + (src[1] - c[1]).powi(2) + (src[2] - c[2]).powi(2)).sqrt();
        assert!((r - 0.160).abs() < 1e-9, "a node {r} m from the target");
        assert_eq!(n["q_rad"].as_array().unwrap().len(), 6);
    }
    let verify = std::process::Command::new("rerun")
        .args(["rrd", "verify", rrd.to_str().unwrap()])
        .output();
    if let Ok(v) = verify {
        assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    }
    // Too tight: the homogeneity bound 2% above the minimum cannot be met.
    let tight = medrob(&[
        "plan",
        "scenes/lung_plan.toml",
        "--set",
        "plan.target_max_cgy=2040",
        "--set",
        "plan.rounds=1",
        "--set",
        "plan.beams=120",
    ]);
    let t = String::from_utf8_lossy(&tight.stdout);
    assert_eq!(tight.status.code(), Some(1), "{t}");
    assert!(
        t.contains("INFEASIBLE") && t.contains("target minimum:"),
        "{t}"
    );
    let none = medrob(&["plan", "scenes/radiosurgery_lung.toml"]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("has no [plan]"));
}
