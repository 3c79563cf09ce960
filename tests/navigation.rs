//! Navigation in the room (issue 19): the pivot calibration of a tracked pointer, the
//! magnetic tracker, point registration with reference following (robotic TMS, and the
//! TRE over 50 seeds against Fitzpatrick's prediction) and hand-eye calibration, run from
//! their shipped scenes, each failing when its key step is taken away.

use crate::common::{failed, load, metric, run_model};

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

/// Robotic TMS: six landmarks digitised relative to the head's base, registered by SVD,
/// refined by ICP on the swiped scalp; the accuracy chain is reported (the measured FLE is
/// the hand's touch error, the landmarks' TRE near Fitzpatrick's prediction) and the coil
/// holds the target through the head's drift, turn and jump.
#[test]
fn tms_head_registers_the_head_and_holds_the_coil_on_the_target() {
    let r = run_model(&load("tms_head.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    // The hand's 2 mm RMS touch error, over six landmarks.
    let fle = metric(&r, "elbow.cartesian_path.fle_mm");
    assert!((1.0..3.0).contains(&fle), "{fle}");
    // The swiped surface pins the registration far better than the landmarks alone.
    assert!(
        metric(&r, "elbow.cartesian_path.tre_mm")
            < 0.5 * metric(&r, "elbow.cartesian_path.tre_landmarks_mm")
    );
    assert_eq!(metric(&r, "elbow.cartesian_path.surface_points"), 601.0);
    let (tre, predicted) = (
        metric(&r, "elbow.cartesian_path.tre_landmarks_mm"),
        metric(&r, "elbow.cartesian_path.tre_predicted_mm"),
    );
    // One seed: the measured TRE is a draw about the predicted RMS, not equal to it.
    assert!(
        tre > 0.25 * predicted && tre < 3.0 * predicted,
        "{tre} vs {predicted}"
    );
    // The arm waited for the registration: nothing is measured against the target before.
    let registered = r
        .events
        .iter()
        .find(|e| e.kind == "points_registered")
        .map(|e| e.t_s);
    assert!(registered.is_some_and(|t| t > 12.0), "{registered:?}");
    assert!(r.events.iter().any(|e| e.kind == "surface_digitised"));
    // Both shares are below the total's bound; navigation's (registration + reference
    // following) is the larger.
    let nav = metric(&r, "elbow.cartesian_path.navigation_share_rms_mm");
    let robot = metric(&r, "elbow.cartesian_path.robot_share_rms_mm");
    assert!(nav < 1.0 && robot < nav, "{nav} {robot}");
    // A 1 mm error in the room's calibration of the camera shows in the tracking's share,
    // not the registration's.
    let off = run_model(&load(
        "tms_head.toml",
        &["task.0.point_registration.tracker_calibration_error_mm=[1, 0, 0]"],
    ));
    let share = |r: &medrob::output::report::Report, m: &str| {
        metric(r, &format!("elbow.cartesian_path.{m}_share_rms_mm"))
    };
    assert!(
        (0.8..1.2).contains(&share(&off, "tracking")),
        "{}",
        share(&off, "tracking")
    );
    assert!(share(&r, "tracking") < 0.5);
    assert!((share(&off, "registration") - share(&r, "registration")).abs() < 1e-9);
}

/// Without the reference follower the coil stays where the head was; a landmark touched
/// out of turn is reported as a swap and the registration is refused, so the arm never
/// moves.
#[test]
fn tms_head_fails_without_following_the_head_or_with_a_swapped_landmark() {
    let r = run_model(&load(
        "tms_head.toml",
        &["task.0.correctors=[\"point_registration\"]"],
    ));
    assert_eq!(
        failed(&r),
        [
            "elbow.cartesian_path.tool_to_target_p95_mm",
            "elbow.cartesian_path.tool_to_target_excursion_s"
        ]
    );
    assert!(metric(&r, "elbow.cartesian_path.tool_to_target_p95_mm") > 3.0);
    let r = run_model(&load("tms_head.toml", &["digitise.0.order=[2,1,3,4,5,6]"]));
    assert_eq!(metric(&r, "elbow.cartesian_path.landmarks_swapped"), 1.0);
    assert_eq!(metric(&r, "elbow.cartesian_path.registered"), 0.0);
    assert!(r.events.iter().any(|e| e.kind == "landmarks_swapped"));
    assert!(r.events.iter().any(|e| e.kind == "registration_failed"));
    assert_eq!(metric(&r, "elbow.flange_path_length_m"), 0.0);
}

/// Spec §12 and issue 19: over 50 seeds, the RMS of the TRE the landmarks leave at a target
/// (not used to register) is Fitzpatrick's predicted RMS from the measured FLE, within
/// 0.8–1.25, at three targets: the cortical target near the landmarks, the deep tumour, and
/// a point behind the head far from them. The FLE is the hand's 2-D touch error along the
/// scalp plus the tracker's noise, so this checks the prediction on the room's own error,
/// not on the isotropic one it assumes.
#[test]
fn tre_over_fifty_seeds_is_fitzpatricks_prediction_at_three_targets() {
    let targets = ["[[-17.9, 66.0, 27.3]]", "[[20, 25, 15]]", "[[0, -60, -40]]"];
    let ratios: Vec<f64> = std::thread::scope(|s| {
        let handles: Vec<_> = targets
            .iter()
            .map(|target| {
                s.spawn(move || {
                    let (mut measured, mut predicted) = (0.0, 0.0);
                    for seed in 1..=50 {
                        let r = run_model(&load(
                            "tms_head.toml",
                            &[
                                &format!("scene.seed={seed}"),
                                "scene.duration_s=13",
                                &format!("task.0.point_registration.targets_mm={target}"),
                            ],
                        ));
                        measured += metric(&r, "elbow.cartesian_path.tre_landmarks_mm").powi(2);
                        predicted += metric(&r, "elbow.cartesian_path.tre_predicted_mm").powi(2);
                    }
                    (measured / predicted).sqrt()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (t, ratio) in targets.iter().zip(&ratios) {
        assert!((0.8..=1.25).contains(ratio), "{t}: ratio {ratio}");
    }
}

/// Hand-eye calibration in the room: 20 rest poses of the arm's plate; the direct solution
/// finds X and Y near the truth, the book's form is several times further off (errata
/// §13.16); three poses solve but leave Y off.
#[test]
fn handeye_room_solves_x_and_y_and_the_direct_form_beats_the_book() {
    let r = run_model(&load("handeye_room.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    assert_eq!(metric(&r, "handeye.poses"), 20.0);
    assert!(
        metric(&r, "handeye.book_y_translation_error_mm")
            > metric(&r, "handeye.y_translation_error_mm")
    );
    assert!(r.events.iter().any(|e| e.kind == "handeye_calibrated"));
    let r = run_model(&load(
        "handeye_room.toml",
        &["calibration.0.at_s=[2.5, 5.5, 8.5]"],
    ));
    assert!(!r.passed);
    assert_eq!(metric(&r, "handeye.poses"), 3.0);
}

/// Mode 2 without fiducials (control spec §4.4; spec registration §2.4): every stereo pair
/// is registered to the head's CT through the DRR library the scene compiled, each
/// registration pauses the plan (and the beam) for its modelled second, and the drifting head
/// is followed within criterion (c)'s bound while the beam is on.
#[test]
fn radiosurgery_head_follows_the_drifting_head_from_drr_registrations() {
    let r = run_model(&load("radiosurgery_head.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    let m = |k: &str| metric(&r, &format!("linac.cartesian_path.{k}"));
    // Images at 0, 5, …, 60 s, each registered and each a 1-s pause.
    assert_eq!(m("registrations"), 13.0);
    assert_eq!(m("registration_pause_s"), 13.0);
    // The registration's own error (against the CT where it truly was at the exposure),
    // the spec's σ of 0.2 mm / 0.2° as the order of magnitude.
    assert!(
        m("registration_error_rms_mm") < 0.3,
        "{}",
        m("registration_error_rms_mm")
    );
    assert!(m("registration_rotation_error_max_deg") < 0.6);
    // (a) Every correction comes when a registration's pause ends, never between.
    let registered: Vec<f64> = r
        .events
        .iter()
        .filter(|e| e.kind == "images_registered")
        .map(|e| e.t_s)
        .collect();
    let corrected: Vec<f64> = r
        .events
        .iter()
        .filter(|e| e.kind == "plan_corrected")
        .map(|e| e.t_s)
        .collect();
    assert!((2..=4).contains(&corrected.len()), "{corrected:?}");
    for t in &corrected {
        assert!(
            registered.iter().any(|r| (t - r - 1.0).abs() < 1e-6),
            "{t} {registered:?}"
        );
    }
    // The beam is off while a registration is computed.
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "beam_off" && e.message.contains("registering"))
    );
    // The drift never corrected: the target ends 3.5 mm off the beam axis.
    let off = run_model(&load(
        "radiosurgery_head.toml",
        &["task.0.drr_registration.threshold_mm=4"],
    ));
    assert_eq!(
        failed(&off),
        [
            "linac.cartesian_path.corrections",
            "linac.cartesian_path.beam_on_error_max_mm"
        ]
    );
    let end = metric(&off, "linac.cartesian_path.target_to_axis_final_mm");
    assert!((3.0..4.0).contains(&end), "{end}");
}

/// TV-40 B, C and D in the room (a step of the head at 12 s; images every 5 s, delivered
/// 0.2 s after the exposure and registered in 1 s): 3 mm is fixed at the 15-s image, 0.8 mm
/// is never corrected, 6 mm halts the plan at the 15-s image with the beam off from then on.
#[test]
fn radiosurgery_head_steps_are_fixed_ignored_or_halted_as_tv_40_says() {
    let step = |dx_mm: f64| {
        let x = 0.07 + dx_mm * 1e-3;
        run_model(&load(
            "radiosurgery_head.toml",
            &[
                "scene.duration_s=24",
                &format!(
                    "body.0.motion.points=[{{t_s=12.0, xyz_m=[0.07,0.015,0.855]}}, {{t_s=12.2, xyz_m=[{x},0.015,0.855]}}]"
                ),
            ],
        ))
    };
    let times = |r: &medrob::output::report::Report, kind: &str| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.t_s)
            .collect()
    };
    let axis = |r: &medrob::output::report::Report| {
        metric(r, "linac.cartesian_path.target_to_axis_final_mm")
    };
    // B: corrected once, when the 15-s image's registration ends; then back on the target.
    let b = step(3.0);
    let at = times(&b, "plan_corrected");
    assert_eq!(at.len(), 1, "{at:?}");
    assert!((at[0] - 16.201).abs() < 1e-6, "{at:?}");
    assert!(axis(&b) < 0.5, "{}", axis(&b));
    // Until then the beam was on 3 mm off: mode 2 sees nothing between images.
    assert!(metric(&b, "linac.cartesian_path.beam_on_error_max_mm") > 2.5);
    // C: below ε_t, never corrected; the error stays 0.8 mm.
    let c = step(0.8);
    assert!(times(&c, "plan_corrected").is_empty());
    assert!((axis(&c) - 0.8).abs() < 0.3, "{}", axis(&c));
    // D: beyond ε_stop, halted at the first image after the step; the beam stays off.
    let d = step(6.0);
    let halted = times(&d, "plan_halted");
    assert_eq!(halted, [16.201]);
    let beam_on = times(&d, "beam_on");
    assert!(beam_on.iter().all(|&t| t < 16.201), "{beam_on:?}");
    assert_eq!(metric(&d, "linac.cartesian_path.plan_halted"), 1.0);
}

/// Radiologic navigation (book §1.1.2): two C-arm shots, each placed by the C-arm's tracked
/// ring relative to the reference base at its exposure, registered to the femur's CT at once
/// in the base's frame; the drill
/// guide placed on the CT-planned axis and carried with the drifting bone. Without following
/// the base the guide stays where the bone was; with one shot the depth is undetermined.
#[test]
fn femur_navigation_registers_two_carm_shots_and_guides_the_drill() {
    let r = run_model(&load("femur_navigation.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    let m = |r: &medrob::output::report::Report, k: &str| {
        metric(r, &format!("elbow.cartesian_path.{k}"))
    };
    assert_eq!(m(&r, "registrations"), 1.0);
    // Registered once the second shot arrived (8 s, 50 ms latency), applied after the 2-s
    // pause; the arm waited for it.
    let at = |r: &medrob::output::report::Report, kind: &str| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.t_s)
            .collect()
    };
    assert_eq!(at(&r, "images_registered"), [8.061]);
    assert_eq!(at(&r, "plan_corrected"), [10.061]);
    assert_eq!(m(&r, "registration_pause_s"), 2.0);
    // The set-up error (1.9 mm, 0.9°) is found to a fraction of it.
    assert!(m(&r, "registration_error_max_mm") < 0.5);
    assert!(m(&r, "registration_rotation_error_max_deg") < 0.6);
    assert!(m(&r, "tool_to_target_final_mm") < 1.0);
    assert!(m(&r, "axis_angle_final_deg") < 1.0);
    let still = run_model(&load(
        "femur_navigation.toml",
        &["task.1.correctors=[\"drr_registration\"]"],
    ));
    assert_eq!(
        failed(&still),
        ["elbow.cartesian_path.tool_to_target_final_mm"]
    );
    assert!(m(&still, "tool_to_target_final_mm") > 2.0);
    // The intensifier's distortion left in the images (spec §2.7): several times the error.
    let raw = run_model(&load(
        "femur_navigation.toml",
        &["task.1.drr_registration.undistort=false"],
    ));
    assert_eq!(
        failed(&raw),
        ["elbow.cartesian_path.registration_error_max_mm"]
    );
    assert!(m(&raw, "registration_error_max_mm") > 2.0 * m(&r, "registration_error_max_mm"));
    // The focal length measured on the sphere phantom's shot (Ex. 5.9): within a millimetre
    // or two of the true 1 m where the data sheet says 0.98 m; the registration uses it.
    assert_eq!(metric(&r, "focal.calibrated"), 1.0);
    assert_eq!(metric(&r, "focal.shots"), 1.0);
    assert!(metric(&r, "focal.focal_error_mm") < 2.0, "{}", r.summary());
    assert_eq!(metric(&r, "focal.nominal_error_mm"), 20.0);
    assert!(metric(&r, "focal.residual_max_px") < 1.0);
    assert!(r.events.iter().any(|e| e.kind == "focal_calibrated"));
    // Without it the sources are 20 mm off and the registration millimetres off.
    let path = crate::common::scene_path("femur_navigation.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("carm_focal = \"focal\"\n"));
    let nominal = run_model(
        &medrob::scene::load_str(&text.replace("carm_focal = \"focal\"\n", ""), &path, &[])
            .unwrap(),
    );
    assert!(m(&nominal, "registration_error_max_mm") > 2.0);
    assert!(!nominal.passed);
    // The views come from the C-arm's tracked ring and its calibration: 0.3° off there puts
    // the source 1.1 m away 5.8 mm off, and the registration millimetres off.
    let miscalibrated = run_model(&load(
        "femur_navigation.toml",
        &["task.1.drr_registration.carm_calibration_error={rpy_deg=[0.3,0,0]}"],
    ));
    assert!(m(&miscalibrated, "registration_error_max_mm") > 2.0);
    assert!(!miscalibrated.passed);
    let one = run_model(&load(
        "femur_navigation.toml",
        &["task.1.drr_registration.shots=1"],
    ));
    assert!(m(&one, "registration_error_max_mm") > 1.0);
    assert!(!one.passed);
    // Set up 25 mm and 12° off, the search ends 20° away; its DRRs match the images too
    // little, so it is refused and the arm never moves.
    let far = run_model(&load(
        "femur_navigation.toml",
        &["body.0.setup_error={xyz_mm=[20,-12,10], rpy_deg=[8,-6,6]}"],
    ));
    assert_eq!(m(&far, "registrations"), 0.0);
    assert_eq!(m(&far, "registrations_refused"), 1.0);
    assert!(far.events.iter().any(|e| e.kind == "registration_failed"));
    assert_eq!(metric(&far, "elbow.flange_path_length_m"), 0.0);
    assert!(m(&r, "registration_similarity_min") > 0.998);
}

/// A user's own CT in the room (issue 19 item 3): the head phantom written as NIfTI by
/// `medrob phantom` is the head's CT; the stereo imager images the head through its voxels,
/// and `drr_registration` registers its images to it. A missing file or a CT given twice is
/// a problem naming the key.
#[test]
fn a_users_nifti_ct_is_imaged_and_registered_in_the_room() {
    use crate::common::{medrob, temp_dir};
    let dir = temp_dir("nifti-ct");
    let ct = dir.join("head.nii.gz");
    let out = medrob(&[
        "phantom",
        "--kind",
        "head",
        "--spacing-mm",
        "3",
        "--out",
        ct.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let set = format!("body.0.ct={{nifti=\"{}\"}}", ct.display());
    let r = run_model(&load(
        "radiosurgery_head.toml",
        &[&set, "scene.duration_s=12"],
    ));
    let m = |k: &str| metric(&r, &format!("linac.cartesian_path.{k}"));
    assert_eq!(m("registrations"), 3.0);
    assert!(metric(&r, "xray.images") >= 6.0);
    assert!(
        m("registration_error_max_mm") < 0.3,
        "{}",
        m("registration_error_max_mm")
    );
    for (set, key) in [
        ("body.0.ct={nifti=\"no/such.nii.gz\"}", "body[0].ct.nifti"),
        (
            "body.0.ct={nifti=\"x.nii\", phantom=\"head\"}",
            "body[0].ct.nifti",
        ),
        ("body.0.ct={spacing_mm=2}", "body[0].ct.phantom"),
    ] {
        let e = medrob::scene::load(
            &crate::common::scene_path("radiosurgery_head.toml"),
            &[set.to_string()],
        )
        .err()
        .unwrap_or_else(|| panic!("{set} loaded"));
        let text = e.to_string();
        assert!(text.contains(key), "{set}: {text}");
        // The body's problem is reported once, not again as an imager with nothing to see.
        assert!(!text.contains("an imager images"), "{set}: {text}");
    }
}

/// Mode 1 (issue 19; control spec §4.3, TV-39; spec registration.md §9.3): the N-localizer's
/// dots found in three tilted CT slices register the plan to the frame, the needle
/// mechanism's IK takes the needle to the tumour, and when the head slips 2 mm along x at
/// 5 s the fixation watchdog switches the tool off within one control period of the true
/// crossing of ε_fix. Mode 1 never compensates: the needle ends 2.0 mm off, and without
/// the watchdog the tool stays on there. With the slip removed (TV-39 (a)) the tool stays on
/// at the tumour to the end.
#[test]
fn stereotaxic_biopsy_registers_the_frame_and_the_watchdog_stops_the_tool_as_tv_39_says() {
    let r = run_model(&load("stereotaxic_biopsy.toml", &[]));
    assert!(r.passed, "{}", r.summary());
    let m = |r: &medrob::output::report::Report, k: &str| {
        metric(r, &format!("needle.cartesian_path.{k}"))
    };
    let at = |r: &medrob::output::report::Report, kind: &str| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.t_s)
            .collect()
    };
    assert_eq!(m(&r, "frame_slices_used"), 3.0);
    // Registered when the scan arrived, after its 0.5 s of reconstruction.
    assert_eq!(at(&r, "frame_registered"), [0.501]);
    let reg = m(&r, "frame_registration_error_max_mm");
    assert!(reg < 0.3, "{reg}");
    // The accuracy chain over the nine diagonal-rod dots: FLE from FRE, TRE at the tumour
    // beside Fitzpatrick's prediction, both a fraction of a voxel.
    let (fre, fle) = (m(&r, "frame_fre_mm"), m(&r, "frame_fle_est_mm"));
    assert!(fre > 0.0 && fle > fre && fle < 0.2, "{fre} {fle}");
    let (tre, predicted) = (
        m(&r, "frame_tre_target_mm"),
        m(&r, "frame_tre_predicted_mm"),
    );
    assert!(
        tre < 0.1 && predicted > 0.0 && predicted < 0.1,
        "{tre} {predicted}"
    );
    assert!((m(&r, "anatomy_share_final_mm") - 2.0).abs() < 1e-6);
    assert!(m(&r, "robot_share_final_mm") < 0.05);
    // TV-39, watchdog on: the frame crosses 0.5 mm at 5.05 s (2 mm over 0.2 s); the next
    // 100-Hz check holds the needle and the tool goes off with it.
    let crossing = m(&r, "fixation_crossing_s");
    assert!((crossing - 5.05).abs() < 2e-3, "{crossing}");
    let delay = m(&r, "fixation_delay_ms");
    assert!((0.0..=10.0).contains(&delay), "{delay}");
    let lost = at(&r, "fixation_lost");
    assert_eq!(lost.len(), 1);
    assert!(
        r.events
            .iter()
            .any(|e| e.kind == "beam_off" && e.t_s == lost[0] && e.message.contains("held"))
    );
    // The tool was on only at the tumour, settled, before the slip.
    assert!(m(&r, "tool_on_s") > 0.5);
    assert!(m(&r, "tool_on_error_max_mm") <= 0.5 + 0.1 + reg);
    // The error from the slip on is the slip (± the registration's error).
    assert!((m(&r, "tool_to_target_final_mm") - 2.0).abs() <= reg + 0.05);
    assert!((m(&r, "frame_displacement_max_mm") - 2.0).abs() < 1e-6);

    // Watchdog off: the tool stays on, 2.0 mm off the tumour.
    let off = run_model(&load(
        "stereotaxic_biopsy.toml",
        &["task.0.safety=[\"beam_enable\"]"],
    ));
    assert_eq!(
        failed(&off),
        [
            "needle.cartesian_path.tool_on_error_max_mm",
            "needle.cartesian_path.fixation_delay_ms"
        ]
    );
    assert!((m(&off, "tool_on_error_max_mm") - 2.0).abs() <= reg + 0.05);
    assert!(m(&off, "tool_on_s") > 9.0);
    assert!(at(&off, "fixation_lost").is_empty());

    // The anatomy fixed: on at the tumour to the end, the watchdog silent.
    let fixed = run_model(&load(
        "stereotaxic_biopsy.toml",
        &["body.0.motion.points=[{t_s=5.0, xyz_m=[0,0,1.0]}, {t_s=5.2, xyz_m=[0,0,1.0]}]"],
    ));
    assert!(fixed.passed || failed(&fixed) == ["needle.cartesian_path.fixation_delay_ms"]);
    assert!(m(&fixed, "tool_on_s") > 9.0);
    assert!(m(&fixed, "tool_on_error_max_mm") <= 0.1 + reg);
    assert!(at(&fixed, "fixation_lost").is_empty());

    // A parallel-rod check tighter than the slices' residuals: every slice refused, no
    // plan in the room, the needle never moves.
    let strict = run_model(&load(
        "stereotaxic_biopsy.toml",
        &["task.0.frame_registration.tolerance_mm=0.01"],
    ));
    assert_eq!(m(&strict, "frame_slices_used"), 0.0);
    assert_eq!(m(&strict, "frame_slices_refused"), 3.0);
    assert_eq!(at(&strict, "registration_failed").len(), 1);
    assert_eq!(metric(&strict, "needle.flange_path_length_m"), 0.0);
    assert_eq!(m(&strict, "tool_on_s"), 0.0);
}

/// A robot's instrument is radiopaque (issue 19 item 3): the C-arm's check shot at 21 s
/// sees the steel drill guide where the arm holds it, and a guide of soft tissue barely.
#[test]
fn the_check_shot_sees_the_drill_guide_on_the_arm() {
    use medrob::engine::Simulation;
    use medrob::sensors::Reading;
    let shot_at = |set: &[&str]| {
        let model = load("femur_navigation.toml", set);
        let fluoro = medrob::ids::SensorId::from_index(
            model.sensors.iter().position(|s| s.id == "fluoro").unwrap(),
        );
        let elbow = medrob::ids::RobotId::from_index(
            model.robots.iter().position(|r| r.id == "elbow").unwrap(),
        );
        let mut sim = Simulation::new(model.clone());
        while sim.state().tick < 22_000 {
            sim.step();
            let view = sim.view();
            if let Some(d) = view.delivered(fluoro)
                && d.measured_at > 20_000
                && let Reading::Xray(shot) = &d.value
            {
                // The guide's middle, 60 mm from the flange, where the room has it.
                let mid = view.world_from_flange(elbow) * nalgebra::Point3::new(0.0, 0.0, 0.06);
                let image = shot.images[0].clone();
                let [c, r] = image.projection.project(&(mid * 1e3)).unwrap();
                return (image, c, r);
            }
        }
        panic!("no check shot");
    };
    let (steel, c, r) = shot_at(&[]);
    let (soft, c2, r2) = shot_at(&["robot.1.instrument.radiopaque=\"soft_tissue\""]);
    assert!((c - c2).abs() < 1e-6 && (r - r2).abs() < 1e-6);
    let n = steel.attenuation.width as f64;
    assert!(
        c > 0.0 && c < n && r > 0.0 && r < n,
        "the guide is in the shot: {c} {r}"
    );
    let at = |i: &medrob::sensors::xray_image::XrayImage| {
        i.attenuation.data[r as usize * i.attenuation.width + c as usize] as f64
    };
    // The ray through the guide's axis crosses 10 mm of it (and the thigh): as metal it
    // attenuates about one more e-fold than as soft tissue; not imaged, the two were equal.
    assert!(at(&steel) - at(&soft) > 0.5, "{} {}", at(&steel), at(&soft));
}
