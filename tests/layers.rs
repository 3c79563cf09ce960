//! The layers of shared/design.md §2, checked on the source: the algorithm modules use
//! nalgebra (and small numeric crates) only, and controllers never reach into the world.

use std::path::{Path, PathBuf};

use crate::common::root;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Lines of the files of `modules` (folders or `name.rs` under src/) that name one of
/// `forbidden`, comments left out.
fn offending(modules: &[&str], forbidden: &[&str]) -> Vec<String> {
    let src = root().join("src");
    let mut files = Vec::new();
    for m in modules {
        rust_files(&src.join(m), &mut files);
        let single = src.join(format!("{m}.rs"));
        if single.is_file() {
            files.push(single);
        }
    }
    let mut hits = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for word in forbidden {
                if code.contains(word) {
                    hits.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
                }
            }
        }
    }
    hits
}

#[test]
fn algorithm_modules_import_neither_the_simulation_nor_rapier_nor_rerun() {
    let algorithms = [
        "math",
        "kinematics",
        "imaging",
        "registration",
        "motion",
        "planning",
    ];
    let forbidden = [
        "rapier3d",
        "rerun",
        "crate::sim",
        "crate::record",
        "crate::run",
        "crate::scene",
        "crate::control",
        "crate::output",
        "crate::model",
        "crate::engine",
        "crate::sensors",
        "crate::events",
        "crate::ids",
    ];
    let hits = offending(&algorithms, &forbidden);
    assert!(
        hits.is_empty(),
        "algorithm modules reach up a layer:\n{}",
        hits.join("\n")
    );
}

#[test]
fn controllers_read_only_their_inbox() {
    let hits = offending(
        &["control"],
        &[
            "rapier3d",
            "rerun",
            "crate::sim",
            "crate::run",
            "crate::engine",
            "WorldView",
            "crate::output",
        ],
    );
    assert!(
        hits.is_empty(),
        "a controller reads the simulation:\n{}",
        hits.join("\n")
    );
}

/// Ground truth belongs to the probes (and the recorder): a measurement, a controller or a
/// motion algorithm that read the breathing driver's state (its inhale flag, its signal) or
/// a `*_true` quantity would make every figure built on it optimistic. Sensors sample the
/// room as it is (a structure's pose, through the view); what drives it stays hidden.
#[test]
fn no_measurement_controller_or_motion_algorithm_reads_ground_truth() {
    let hits = offending(
        &["sensors", "control", "motion"],
        &[".driver.", "_true", "inhaling("],
    );
    // The generator G is the driver: its own module defines it.
    let hits: Vec<String> = hits
        .into_iter()
        .filter(|h| !h.contains("src/motion/breathing.rs"))
        .collect();
    assert!(
        hits.is_empty(),
        "ground truth read outside the probes:\n{}",
        hits.join("\n")
    );
}
