//! Navigation in the room (issue 19): the pivot calibration of a tracked pointer and the
//! magnetic tracker, run from their shipped scenes, and each failing when its key step is
//! taken away.

use crate::common::{load, metric, run_model};

fn failed(r: &medrob::output::report::Report) -> Vec<String> {
    r.expectations
        .iter()
        .filter(|e| !e.passed)
        .map(|e| e.metric.clone())
        .collect()
}

#[test]
fn pointer_pivot_finds_the_tip_within_the_tracker_s_noise() {
    let r = run_model(&load("pointer_pivot.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    // Solved once, when the window's last reading arrived (13 s plus the 5-ms latency).
    let solved: Vec<f64> = r
        .events
        .iter()
        .filter(|e| e.kind == "pivot_calibrated")
        .map(|e| e.t_s)
        .collect();
    assert_eq!(solved.len(), 1);
    assert!((13.0..13.1).contains(&solved[0]), "{solved:?}");
    // 12 s at 20 poses a second.
    assert_eq!(metric(&r, "pivot.poses"), 241.0);
    // The residual is the tip's scatter: the markers' 0.1 mm RMS swung 190 mm out.
    let rms = metric(&r, "pivot.rms_residual_mm");
    assert!((0.1..0.4).contains(&rms), "{rms}");
    // Least squares over 241 poses: the tip is found far better than one pose places it.
    assert!(metric(&r, "pivot.tip_error_mm") < 0.5 * rms);
}

#[test]
fn pointer_pivot_fails_without_pivoting_or_without_poses() {
    let r = run_model(&load(
        "pointer_pivot.toml",
        &["body.1.motion.tilt_deg=0.05"],
    ));
    assert_eq!(
        failed(&r),
        [
            "pivot.tip_error_mm",
            "pivot.pivot_error_mm",
            "pivot.condition"
        ]
    );
    let r = run_model(&load("pointer_pivot.toml", &["calibration.0.to_s=1.08"]));
    assert_eq!(metric(&r, "pivot.calibrated"), 0.0);
    assert!(r.events.iter().any(|e| e.kind == "calibration_failed"));
    assert!(!r.passed);
}

#[test]
fn em_needle_is_never_occluded_and_is_biased_towards_the_metal() {
    let r = run_model(&load("em_needle.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    // The hand hid the needle from the camera, never from the field generator.
    assert!(metric(&r, "camera.needle.samples_lost") > 50.0);
    assert_eq!(metric(&r, "em.needle.samples_lost"), 0.0);
    // Near the metal the bias is the spec's c·(r0/d)³ at d = 45 mm: 0.89 mm (within the
    // noise's average over 160 samples).
    let near = metric(&r, "em.needle.tip_bias_near_metal_mm");
    assert!((near - 0.889).abs() < 0.15, "{near}");
    // The error at the same depth is larger near the metal than far from it.
    assert!(
        metric(&r, "em.needle.tip_error_near_metal_rms_mm")
            > metric(&r, "em.needle.tip_error_far_from_metal_rms_mm")
    );
    // Without the metal the near bias is noise.
    let r = run_model(&load("em_needle.toml", &["body.1.metal.bias_mm=0"]));
    assert_eq!(failed(&r), ["em.needle.tip_bias_near_metal_mm"]);
}
