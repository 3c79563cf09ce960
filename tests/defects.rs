//! Regression tests of the defects found from outside (issue 18), each named after its
//! cause: inputs destroyed or outputs lost, output written elsewhere, panics and memory on
//! malformed volumes, silent garbage, ignored flags, and messages that named the wrong
//! thing. Each runs the binary as a user does.

use std::path::{Path, PathBuf};

use crate::common::*;

fn out_text(o: &std::process::Output) -> (Option<i32>, String, String) {
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs medrob and expects exit 2 with `want` on stderr.
fn refused(args: &[&str], want: &str) -> String {
    let (code, _, err) = out_text(&medrob(args));
    assert_eq!(code, Some(2), "{args:?}: {err}");
    assert!(err.contains(want), "{args:?}: expected `{want}` in\n{err}");
    err
}

#[test]
fn an_output_onto_an_input_or_onto_another_output_is_refused_and_nothing_is_lost() {
    let dir = temp_dir("defect-outputs");
    // A copy of a scene with the files it reads.
    let scene = dir.join("s.toml");
    std::fs::write(
        &scene,
        std::fs::read_to_string(scene_path("arm_trajectory.toml"))
            .unwrap()
            .replace("../assets/robots/lbr7.urdf", "lbr7.urdf"),
    )
    .unwrap();
    let urdf = dir.join("lbr7.urdf");
    std::fs::copy(root().join("assets/robots/lbr7.urdf"), &urdf).unwrap();
    let before = (
        std::fs::read(&scene).unwrap(),
        std::fs::read(&urdf).unwrap(),
    );
    refused(
        &["run", s(&scene), "--record", s(&scene)],
        "destroy the input",
    );
    // An asset the scene reads, also through another spelling of its path.
    let dotted = dir.join(".").join("lbr7.urdf");
    refused(
        &["run", s(&scene), "--report", s(&dotted)],
        "destroy the input",
    );
    #[cfg(unix)]
    {
        let link = dir.join("link.json");
        std::os::unix::fs::symlink(&scene, &link).unwrap();
        refused(
            &["run", s(&scene), "--report", s(&link)],
            "destroy the input",
        );
    }
    let same = dir.join("both.out");
    refused(
        &["run", s(&scene), "--record", s(&same), "--report", s(&same)],
        "are the same file",
    );
    assert!(!same.exists(), "nothing ran");
    assert_eq!(
        (
            std::fs::read(&scene).unwrap(),
            std::fs::read(&urdf).unwrap()
        ),
        before
    );
    // predict: the trace and its outputs.
    let trace = dir.join("t.csv");
    std::fs::copy(root().join("assets/traces/r1_seed7.csv"), &trace).unwrap();
    refused(
        &["predict", "--trace", s(&trace), "--out", s(&trace)],
        "destroy the input",
    );
    let m = dir.join("m.json");
    refused(
        &[
            "predict",
            "--trace",
            s(&trace),
            "--out",
            s(&m),
            "--measures",
            s(&m),
        ],
        "are the same file",
    );
    // /dev/null stays allowed, twice.
    let (code, _, err) = out_text(&medrob(&[
        "predict",
        "--trace",
        s(&trace),
        "--out",
        "/dev/null",
        "--measures",
        "/dev/null",
    ]));
    assert_eq!(code, Some(0), "{err}");
    // A finished write leaves no temporary file beside it.
    let report = dir.join("r.json");
    let (code, _, err) = out_text(&medrob(&["run", s(&scene), "-q", "--report", s(&report)]));
    assert_eq!(code, Some(0), "{err}");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("medrob-")), "{names:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_nifti_output_not_named_nii_is_refused_not_written_elsewhere() {
    let dir = temp_dir("defect-nifti-name");
    let txt = dir.join("ct.txt");
    refused(
        &[
            "phantom",
            "--kind",
            "femur",
            "--spacing-mm",
            "4",
            "--out",
            s(&txt),
        ],
        ".nii or .nii.gz",
    );
    refused(
        &[
            "phantom",
            "--kind",
            "femur",
            "--spacing-mm",
            "4",
            "--out",
            "/dev/full",
        ],
        ".nii or .nii.gz",
    );
    assert!(!dir.join("ct.nii").exists() && !txt.exists());
    assert!(!Path::new("/dev/full.nii").exists());
    let _ = std::fs::remove_dir_all(dir);
}

/// A valid little NIfTI written by medrob, then its header patched.
fn patched_nifti(dir: &Path, name: &str, patch: impl Fn(&mut Vec<u8>)) -> PathBuf {
    let p = dir.join(name);
    let (code, _, err) = out_text(&medrob(&[
        "phantom",
        "--kind",
        "femur",
        "--spacing-mm",
        "8",
        "--out",
        s(&p),
    ]));
    assert_eq!(code, Some(0), "{err}");
    let mut bytes = std::fs::read(&p).unwrap();
    patch(&mut bytes);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn a_nifti_whose_header_lies_is_a_clear_error_not_a_panic() {
    let dir = temp_dir("defect-nifti-header");
    // NIfTI-1 offsets: datatype at 70, bitpix at 72, vox_offset at 108 (little endian).
    let set_i16 =
        |at: usize, v: i16| move |b: &mut Vec<u8>| b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let set_f32 = |v: f32| move |b: &mut Vec<u8>| b[108..112].copy_from_slice(&v.to_le_bytes());
    let cases: Vec<(PathBuf, &str)> = vec![
        (
            patched_nifti(&dir, "bitpix.nii", set_i16(72, 8)),
            "bitpix = 8 disagrees",
        ),
        (
            patched_nifti(&dir, "rgb.nii", |b| {
                set_i16(70, 128)(b);
                set_i16(72, 24)(b);
            }),
            "RGB",
        ),
        (
            patched_nifti(&dir, "complex.nii", |b| {
                set_i16(70, 32)(b);
                set_i16(72, 64)(b);
            }),
            "complex",
        ),
        (
            patched_nifti(&dir, "offset_huge.nii", set_f32(1e12)),
            "vox_offset",
        ),
        (
            patched_nifti(&dir, "offset_nan.nii", set_f32(f32::NAN)),
            "vox_offset",
        ),
        (
            patched_nifti(&dir, "offset_neg.nii", set_f32(-1000.0)),
            "vox_offset",
        ),
        (
            // pixdim[1] at 80: a voxel of 1e30 mm.
            patched_nifti(&dir, "huge_voxel.nii", |b| {
                b[80..84].copy_from_slice(&1e30f32.to_le_bytes());
                // sform off, so the spacing is read from pixdim.
                b[254..256].copy_from_slice(&0i16.to_le_bytes());
            }),
            "voxel spacing",
        ),
    ];
    for (p, want) in &cases {
        let err = refused(
            &[
                "drr",
                "--ct",
                s(p),
                "--q",
                "0.8 0 0.6 20 0",
                "--out",
                s(&dir.join("x.png")),
            ],
            want,
        );
        assert!(!err.contains("panicked"), "{err}");
        refused(&["register", "mi", "--fixed", s(p), "--moving", s(p)], want);
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_request_beyond_the_memory_budget_is_refused_with_the_bytes_it_needs() {
    let dir = temp_dir("defect-memory");
    let err = refused(
        &[
            "phantom",
            "--kind",
            "head",
            "--spacing-mm",
            "0.1",
            "--out",
            s(&dir.join("ct.nii")),
        ],
        "of memory, more than",
    );
    assert!(err.contains("GB"), "{err}");
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_trace_parameter_out_of_range_is_named_as_the_flag_names_it() {
    refused(
        &["trace", "--param", "amplitude_mm=1.7e308"],
        "--param amplitude_mm=1.7e308: must be in [0, 10000] mm",
    );
    let err = refused(&["trace", "--param", "noise_mm=-1"], "--param noise_mm=-1");
    assert!(!err.contains("noise_sigma"), "{err}");
}

#[test]
fn a_huge_number_is_echoed_in_e_notation_not_309_digits() {
    let err = refused(
        &[
            "phantom",
            "--kind",
            "femur",
            "--spacing-mm",
            "1e308",
            "--out",
            "x.nii",
        ],
        "--spacing-mm 1e308: must be a positive number up to 50",
    );
    assert!(err.len() < 200, "{err}");
    refused(
        &["nlocalizer", "--dots", "x.csv", "--tolerance-mm", "1e300"],
        "--tolerance-mm 1e300:",
    );
}

#[test]
fn a_predictor_parameter_the_method_does_not_read_is_refused() {
    refused(
        &[
            "predict",
            "--trace",
            "assets/traces/r1_seed7.csv",
            "--method",
            "fast_lane",
            "--param",
            "order=3",
        ],
        "does not apply to fast_lane",
    );
    refused(
        &[
            "predict",
            "--trace",
            "assets/traces/r1_seed7.csv",
            "--method",
            "wlms",
            "--param",
            "sigma=3",
        ],
        "does not apply to wlms, which takes levels, rows, mu, lambda",
    );
}

#[test]
fn icp_refuses_the_degenerate_sets_landmark_registration_refuses() {
    let dir = temp_dir("defect-icp");
    let w = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let cube: String = (0..27)
        .map(|k| format!("{},{},{}\n", k % 3, (k / 3) % 3, k / 9))
        .collect();
    let moving = w("moving.csv", cube);
    for (name, text, want) in [
        ("spot.csv", "1,1,1\n".repeat(4), "one spot"),
        (
            "line.csv",
            (0..10).map(|k| format!("{k},{},0\n", 2 * k)).collect(),
            "one line",
        ),
        (
            "plane.csv",
            (0..25)
                .map(|k| format!("{},{},0\n", k % 5, k / 5))
                .collect(),
            "one plane",
        ),
    ] {
        let fixed = w(name, text);
        refused(
            &[
                "register",
                "icp",
                "--fixed",
                s(&fixed),
                "--moving",
                s(&moving),
            ],
            want,
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_n_localizer_box_with_a_vertical_diagonal_is_refused() {
    let dir = temp_dir("defect-nloc");
    let frame_box = dir.join("box.csv");
    std::fs::write(
        &frame_box,
        "-100,-60,-100,-60,0,120\n100,60,100,-60,0,120\n-60,120,60,120,0,120\n",
    )
    .unwrap();
    let dots = dir.join("dots.csv");
    std::fs::write(
        &dots,
        "u,v\n10,10\n10,20\n10,30\n100,10\n100,20\n100,30\n50,80\n60,80\n70,80\n",
    )
    .unwrap();
    refused(
        &["nlocalizer", "--dots", s(&dots), "--box", s(&frame_box)],
        "rod 1 and rod 3 are at the same place",
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_mutual_information_window_outside_the_data_is_refused() {
    let dir = temp_dir("defect-mi-window");
    let (code, _, err) = out_text(&medrob(&["register", "example", "--out", s(&dir)]));
    assert_eq!(code, Some(0), "{err}");
    refused(
        &[
            "register",
            "mi",
            "--fixed",
            s(&dir.join("ct.nii.gz")),
            "--moving",
            s(&dir.join("mr.nii.gz")),
            "--fixed-window",
            "5000 6000",
        ],
        "lies outside the image's values",
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_controller_flag_s_bad_value_names_the_flag_not_the_file_line() {
    let err = refused(
        &[
            "validate",
            "scenes/radiosurgery_lung.toml",
            "--set",
            "controller.degree=0",
        ],
        "(--set controller.degree=0)",
    );
    let line = err
        .lines()
        .find(|l| l.contains("motion_compensation.degree"))
        .expect("the problem");
    let at_line = line
        .split(".toml:")
        .skip(1)
        .any(|rest| rest.starts_with(|c: char| c.is_ascii_digit()));
    assert!(!at_line, "a file line was named: {line}");
}

#[test]
fn a_huge_id_is_echoed_capped() {
    let dir = temp_dir("defect-huge-id");
    let scene = dir.join("s.toml");
    let id = "x\u{7}".repeat(50_000);
    std::fs::write(
        &scene,
        format!(
            "[scene]\nname = \"n\"\nduration_s = 1.0\n\n[[robot]]\nid = \"{}\"\nurdf = \"shipped:lbr7\"\n\n[[expect]]\nmetric = \"{}.tracking_error_max_rad\"\nmax = 1\n",
            id.replace('\u{7}', "\\u0007"),
            id.replace('\u{7}', "\\u0007"),
        ),
    )
    .unwrap();
    let err = refused(&["validate", s(&scene)], "characters)");
    assert!(err.len() < 20_000, "{} bytes of stderr", err.len());
    // A rejected id feeds no "did you mean".
    assert!(!err.contains("did you mean"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_help_texts_say_what_the_commands_take_and_write() {
    let help = |args: &[&str]| out_text(&medrob(args)).1;
    let predict = help(&["predict", "--help"]);
    for name in medrob::motion::predictors::PARAM_NAMES.split(", ") {
        assert!(predict.contains(name), "predict --help lacks `{name}`");
    }
    let example = help(&["register", "example", "--help"]);
    let dir = temp_dir("defect-help");
    let (code, json, _) = out_text(&medrob(&["register", "example", "--out", s(&dir)]));
    assert_eq!(code, Some(0));
    let written: serde_json::Value = serde_json::from_str(&json).unwrap();
    for f in written["written"].as_array().unwrap() {
        let name = Path::new(f.as_str().unwrap())
            .file_name()
            .unwrap()
            .to_str()
            .unwrap();
        assert!(
            example.contains(name),
            "register example --help lacks {name}"
        );
    }
    let icp = help(&["register", "icp", "--help"]);
    assert!(icp.contains("degrees") && icp.contains("unit"), "{icp}");
    let bench = help(&["bench", "core", "--help"]);
    assert!(bench.contains("shipped:arm_trajectory"), "{bench}");
    let _ = std::fs::remove_dir_all(dir);
}
