//! A recording is read back and holds what a person opening it needs.

use std::collections::BTreeMap;

use medrob::run::{RunOptions, run};

use crate::common::*;

/// Runs `model` recording to `rrd`.
fn record(model: &medrob::model::Model, rrd: &std::path::Path) -> medrob::output::report::Report {
    run(
        model.clone(),
        &RunOptions {
            record: Some(rrd.to_path_buf()),
            ..RunOptions::default()
        },
    )
    .expect("run")
}

/// The recording store of an `.rrd` file, verified as `rerun rrd verify` does.
fn recording(rrd: &std::path::Path) -> rerun::ChunkStore {
    rrd_recording(rrd)
}

/// Entity paths of a store.
fn entities(store: &rerun::ChunkStore) -> Vec<String> {
    store
        .all_entities_sorted()
        .iter()
        .map(|e| e.to_string())
        .collect()
}

/// Rows on the time lines of `path`.
fn temporal_rows(store: &rerun::ChunkStore, path: &str) -> usize {
    store
        .iter_physical_chunks()
        .filter(|c| !c.is_static() && c.entity_path().to_string() == path)
        .map(|c| c.num_rows())
        .sum()
}

/// Fails naming the first of `expected` that `entities` lacks.
fn assert_entities(entities: &[String], expected: &[&str]) {
    for e in expected {
        assert!(
            entities.iter().any(|x| x == e),
            "{e} missing from {entities:?}"
        );
    }
}

#[test]
fn arm_trajectory_recording_has_the_entity_tree_and_one_row_per_record_tick() {
    let dir = temp_dir("recording");
    let rrd = dir.join("arm.rrd");
    let model = load(
        "arm_trajectory.toml",
        &[
            "scene.duration_s=4.0",
            "task[0].waypoints=[{ t_s = 2.0, q_deg = [0, 45, 0, 60, 0, -45, 0], hold_s = 0.5 }]",
        ],
    );
    let report = record(&model, &rrd);
    assert!(report.passed, "{}", report.summary());

    let all = rrd_stores(&rrd);
    assert!(
        all.keys()
            .any(|id| id.kind() == rerun::StoreKind::Blueprint),
        "default blueprint missing"
    );
    let store = recording(&rrd);
    assert_entities(
        &entities(&store),
        &[
            "/world",
            "/world/floor",
            "/world/robots/lbr/base",
            "/world/robots/lbr/link_3",
            "/world/robots/lbr/link_3/collision_0",
            "/world/robots/lbr/flange",
            "/world/robots/lbr/flange_path",
            "/world/bodies/table",
            "/world/bodies/table/shape",
            "/metrics/tracking_error_rad/lbr",
            "/metrics/contacts_robot_body",
            // One entity per quantity, a value per joint.
            "/metrics/joints/lbr/q_rad",
            "/metrics/joints/lbr/q_ref_rad",
        ],
    );

    // Rows on the time lines per entity: 4 s at 50 Hz from t = 0 to t = 4 s inclusive.
    let mut temporal_rows: BTreeMap<String, usize> = BTreeMap::new();
    let mut timelines = std::collections::BTreeSet::new();
    for chunk in store.iter_physical_chunks() {
        if chunk.is_static() {
            continue;
        }
        for t in chunk.timelines().keys() {
            timelines.insert(t.to_string());
        }
        *temporal_rows
            .entry(chunk.entity_path().to_string())
            .or_default() += chunk.num_rows();
    }
    assert!(
        timelines.contains("sim_time") && timelines.contains("step"),
        "{timelines:?}"
    );
    let expected_rows = (model.duration_s * model.record_hz) as usize + 1;
    for e in [
        "/world/robots/lbr/link_3",
        "/world/robots/lbr/flange",
        "/metrics/tracking_error_rad/lbr",
        "/metrics/joints/lbr/q_rad",
    ] {
        assert_eq!(
            temporal_rows.get(e).copied(),
            Some(expected_rows),
            "{e}: {temporal_rows:?}"
        );
    }
    // The static table is logged once, not per tick.
    assert_eq!(temporal_rows.get("/world/bodies/table"), None);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn recording_off_writes_nothing_and_does_not_change_the_result() {
    let dir = temp_dir("recording-off");
    let rrd = dir.join("two.rrd");
    let model = load("two_arms.toml", &["scene.duration_s=2.0"]);
    let with = run(
        model.clone(),
        &RunOptions {
            record: Some(rrd.clone()),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let without = run(model.clone(), &RunOptions::default()).unwrap();
    assert_eq!(with.deterministic_part(), without.deterministic_part());
    verify_rrd(&rrd);
    // Only the recording: its temporary file was renamed onto it.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn carm_recording_shows_the_beam_axis_and_the_targets() {
    let dir = temp_dir("recording-carm");
    let rrd = dir.join("carm.rrd");
    record(
        &load("carm_positioning.toml", &["scene.duration_s=5.0"]),
        &rrd,
    );
    let store = recording(&rrd);
    assert_entities(
        &entities(&store),
        &[
            "/world/robots/carm/beam_axis",
            "/world/targets/carm",
            "/world/robots/carm/link_5/collision_0",
            "/metrics/beam_axis_distance_mm/carm",
            "/metrics/joints/carm/q_cmd_rad",
        ],
    );
    assert_eq!(
        temporal_rows(&store, "/world/robots/carm/beam_axis"),
        5 * 50 + 1
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The sensed room in the recording: patient bodies, markers and fiducials, the tracker with
/// its working volume and lines of sight (blocked ones during the occlusion), the measured
/// markers, x-ray rays at each acquisition, and the breathing and tracking series.
#[test]
fn breathing_phantom_recording_shows_the_sensed_room() {
    let dir = temp_dir("recording-phantom");
    let rrd = dir.join("phantom.rrd");
    record(
        &load("breathing_phantom.toml", &["scene.duration_s=22.0"]),
        &rrd,
    );
    let store = recording(&rrd);
    assert_entities(
        &entities(&store),
        &[
            "/world/bodies/patient_tumour",
            "/world/bodies/patient_torso/shape",
            "/world/patient/skin_markers",
            "/world/patient/fiducials",
            "/world/trackers/camera",
            "/world/trackers/camera/body",
            "/world/trackers/camera/working_volume",
            "/world/trackers/camera/lines_of_sight",
            "/world/trackers/camera/measured",
            "/world/imagers/xray/sources",
            "/world/imagers/xray/detectors",
            "/world/imagers/xray/rays",
            "/metrics/patient/breathing_signal_mm",
            "/metrics/patient/tumour_si_mm",
            "/metrics/tracking/camera/marker_error_mm",
            "/metrics/tool_staleness/camera/probe_ms",
            "/metrics/imaging/xray/fiducial_error_mm",
            "/events",
        ],
    );
    // One acquisition at 0, 5, 10, 15 and 20 s; lines of sight at every record sample.
    assert_eq!(temporal_rows(&store, "/world/imagers/xray/rays"), 5);
    assert_eq!(
        temporal_rows(&store, "/world/trackers/camera/lines_of_sight"),
        22 * 30 + 1
    );
    assert_eq!(
        temporal_rows(&store, "/world/bodies/patient_tumour"),
        22 * 30 + 1
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn radiosurgery_recording_shows_the_beam_the_target_and_the_fit_at_each_xray() {
    let dir = temp_dir("recording-radiosurgery");
    let rrd = dir.join("lung.rrd");
    let report = record(
        &load("radiosurgery_lung.toml", &["scene.duration_s=40.0"]),
        &rrd,
    );
    let store = recording(&rrd);
    // Each x-ray's pair (the target it shows, the model there) is shown for a moment after
    // it: as many runs of samples on `xray_si_mm` as the model took x-rays.
    let updates = report
        .events
        .iter()
        .filter(|e| e.kind == "correlation_updated")
        .count();
    assert!(updates >= 6, "{updates} x-ray pairs in 40 s");
    let entity = "/metrics/motion_target/linac.cartesian_path/xray_si_mm";
    let mut rows: Vec<(i64, bool)> = Vec::new();
    for c in store
        .iter_physical_chunks()
        .filter(|c| !c.is_static() && c.entity_path().to_string() == entity)
    {
        let steps = c
            .timelines()
            .get(&rerun::TimelineName::from("step"))
            .expect("the step timeline");
        let id = c
            .components_identifiers()
            .find(|i| i.to_string().contains("scalars"))
            .expect("scalars");
        for (t, v) in steps.times_raw().iter().zip(c.iter_slices::<f64>(id)) {
            rows.push((*t, v.first().is_some_and(|x| x.is_finite())));
        }
    }
    rows.sort();
    let runs = rows
        .iter()
        .enumerate()
        .filter(|(k, (_, shown))| *shown && (*k == 0 || !rows[k - 1].1))
        .count();
    assert_eq!(runs, updates, "one run of the pair per x-ray");
    let task = "linac.cartesian_path";
    assert_entities(
        &entities(&store),
        &[
            "/world/robots/linac/beam_axis",
            &format!("/metrics/motion_target/{task}/target_si_mm"),
            &format!("/metrics/motion_target/{task}/xray_si_mm"),
            &format!("/metrics/motion_target/{task}/surrogate_ap_mm"),
            &format!("/metrics/motion_error/{task}/tracking_error_mm"),
            &format!("/metrics/motion_error/{task}/beam_on"),
            &format!("/metrics/motion_error/{task}/residual_mm"),
        ],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The x-ray images in the recording (issue 9): the C-arm's view is a pinhole at the source
/// (its frustum the beam to the detector), posed per image, with each image on it.
#[test]
fn carm_xray_recording_has_each_image_on_its_beams_pinhole() {
    let dir = temp_dir("recording-xray");
    let rrd = dir.join("xray.rrd");
    let report = record(&load("carm_xray.toml", &[]), &rrd);
    assert!(report.passed, "{}", report.summary());
    let store = recording(&rrd);
    let view = "/world/imagers/fluoro/view0";
    let image = format!("{view}/image");
    assert_entities(&entities(&store), &[view, &image]);
    // Per image: the pose of the source, then the pinhole and the image.
    assert_eq!(temporal_rows(&store, view), 3);
    let components: Vec<String> = store
        .iter_physical_chunks()
        .filter(|c| c.entity_path().to_string() == image)
        .flat_map(|c| {
            c.component_descriptors()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
        })
        .collect();
    for want in [
        "Image:buffer",
        "Pinhole:image_from_camera",
        "Pinhole:image_plane_distance",
    ] {
        assert!(
            components.iter().any(|c| c.contains(want)),
            "{want} missing from {components:?}"
        );
    }
    assert_eq!(temporal_rows(&store, &image), 6);
    let _ = std::fs::remove_dir_all(dir);
}
