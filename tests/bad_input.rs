//! Bad input: every file in tests/bad_scenes/ is rejected with exit code 2 and the messages
//! of its `.expected` file (each line must appear: file, line:column, key path, value and
//! reason), and nothing runs.

use crate::common::*;

#[test]
fn every_bad_scene_exits_2_with_its_message_and_runs_nothing() {
    let dir = root().join("tests/bad_scenes");
    let out_dir = temp_dir("bad-scenes");
    let mut checked = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for scene in entries
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
    {
        let name = scene.file_stem().unwrap().to_string_lossy().to_string();
        let expected_file = scene.with_extension("expected");
        let expected = std::fs::read_to_string(&expected_file)
            .unwrap_or_else(|_| panic!("{} has no .expected file", scene.display()));
        let rel = format!("tests/bad_scenes/{name}.toml");
        let report = out_dir.join(format!("{name}.json"));
        for args in [
            vec!["validate", rel.as_str()],
            vec!["run", rel.as_str(), "--report", report.to_str().unwrap()],
        ] {
            let out = medrob(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {args:?}: {stderr}");
            assert!(
                !stderr.chars().any(|c| c.is_control() && c != '\n'),
                "{name}: a control character reached the terminal: {stderr:?}"
            );
            for line in expected.lines().filter(|l| !l.trim().is_empty()) {
                assert!(
                    stderr.contains(line.trim()),
                    "{name}: expected\n  {line}\nin\n{stderr}"
                );
            }
            assert!(
                out.stdout.is_empty(),
                "{name}: something ran: {}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        assert!(
            !report.exists(),
            "{name}: a report was written for a bad scene"
        );
        checked += 1;
    }
    assert!(checked >= 15, "only {checked} bad scenes");
    let _ = std::fs::remove_dir_all(out_dir);
}

#[test]
fn every_problem_of_a_scene_is_reported_at_once() {
    let out = medrob(&["validate", "tests/bad_scenes/many_problems.toml"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("4 problems in the scene"), "{stderr}");
}

#[test]
fn inline_scenes_report_typed_problems() {
    use medrob::scene::{SceneError, load_str};
    let path = root().join("tests/inline.toml");
    let text = "[scene]\nname = \"x\"\nduration_s = 1.0\nseed = -4\n";
    match load_str(text, &path, &[]) {
        Err(SceneError::Invalid { problems, .. }) => {
            assert_eq!(problems.len(), 1);
            assert_eq!(problems[0].key_path.to_string(), "scene.seed");
            assert_eq!(problems[0].line_col, Some((4, 1)));
            assert_eq!(problems[0].value.as_deref(), Some("-4"));
        }
        other => panic!("expected an invalid scene, got {other:?}"),
    }
    // A good minimal scene compiles: defaults fill in the rest.
    let model = load_str(
        "[scene]\nname = \"empty room\"\nduration_s = 0.5\n",
        &path,
        &[],
    )
    .unwrap();
    assert_eq!(model.n_ticks, 500);
    assert_eq!(model.record_hz, 50.0);
    assert!(model.floor);
}

#[test]
fn a_bad_stack_parameter_is_the_one_problem_reported() {
    use medrob::scene::{SceneError, load};
    // Its task's metrics (corrections, target error, …) are follow-ons, not reported again.
    for (set, key, value) in [
        (
            "task.0.image_guided.threshold_mm=nan",
            "task[0].image_guided.threshold_mm",
            "NaN",
        ),
        (
            "task.0.image_guided.imager=\"camera\"",
            "task[0].image_guided.imager",
            "\"camera\"",
        ),
        (
            "task.0.hold_when_stale.max_age_ms=-1",
            "task[0].hold_when_stale.max_age_ms",
            "-1",
        ),
    ] {
        match load(&root().join("scenes/image_guided.toml"), &[set.to_string()]) {
            Err(SceneError::Invalid { problems, .. }) => {
                assert_eq!(problems.len(), 1, "{set}: {problems:?}");
                assert_eq!(problems[0].key_path.to_string(), key);
                assert_eq!(problems[0].value.as_deref(), Some(value));
            }
            other => panic!("{set}: expected an invalid scene, got {other:?}"),
        }
    }
}
