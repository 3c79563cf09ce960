use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use medrob::model::Model;
use medrob::output::report::Report;
use medrob::run::{RunOptions, run};

/// The repository root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped scene.
pub fn scene_path(name: &str) -> PathBuf {
    root().join("scenes").join(name)
}

/// Loads a shipped scene with overrides, panicking with the full message on error.
pub fn load(name: &str, overrides: &[&str]) -> Model {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match medrob::scene::load(&scene_path(name), &o) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

/// Runs a model headless without recording.
pub fn run_model(model: &Model) -> Report {
    run(model, &RunOptions::default()).expect("run")
}

/// A metric of a report (panics if absent or NaN).
pub fn metric(r: &Report, name: &str) -> f64 {
    r.metrics.get(name).copied().flatten().unwrap_or_else(|| {
        panic!(
            "metric {name} missing in {:?}",
            r.metrics.keys().collect::<Vec<_>>()
        )
    })
}

/// Runs the medrob binary.
pub fn medrob(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_medrob"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("spawn medrob")
}

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("medrob-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}
