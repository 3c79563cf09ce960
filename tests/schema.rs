//! `medrob schema`, checked by an independent validator (Python's `jsonschema`, in the
//! tests' own virtual environment, `tests/python/setup.sh`): every shipped scene is valid,
//! and every bad-scene fixture whose error is one a schema can state (an unknown key, a
//! wrong type, a missing key, a wrong count of numbers) is invalid.

use std::path::PathBuf;
use std::process::Command;

use crate::common::*;

/// The tests' Python (a virtual environment with jsonschema and pyigtl), created on first
/// use.
pub fn python() -> PathBuf {
    let out = Command::new(root().join("tests/python/setup.sh"))
        .output()
        .expect("tests/python/setup.sh");
    assert!(
        out.status.success(),
        "the tests' Python environment: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// The tests' Python as a command, without the `LD_LIBRARY_PATH` cargo sets for tests (its
/// build folders hold native libraries a Python package must not pick up).
pub fn python_command() -> Command {
    let mut c = Command::new(python());
    c.env_remove("LD_LIBRARY_PATH");
    c
}

/// A scene file as the JSON a schema validator reads (TOML datetimes as strings).
fn scene_json(text: &str) -> Option<serde_json::Value> {
    let v: toml::Value = toml::from_str(text).ok()?;
    serde_json::to_value(v).ok()
}

/// The messages of a fixture that a schema can state.
fn schema_errors(expected: &str) -> Vec<&str> {
    expected
        .lines()
        .filter(|l| {
            [
                "unknown key",
                "invalid type",
                "missing field",
                "expected 3 numbers",
            ]
            .iter()
            .any(|k| l.contains(k))
        })
        .collect()
}

#[test]
fn the_scene_schema_accepts_every_shipped_scene_and_rejects_schema_errors() {
    let dir = temp_dir("schema");
    let out = medrob(&["schema"]);
    assert_eq!(out.status.code(), Some(0));
    let schema: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        schema["$schema"],
        "https://json-schema.org/draft/2020-12/schema"
    );
    std::fs::write(dir.join("schema.json"), &out.stdout).expect("write");
    let mut cases: Vec<(String, bool)> = Vec::new();
    let mut write = |name: String, text: &str, valid: bool| {
        if let Some(j) = scene_json(text) {
            let file = format!("{}.json", cases.len());
            std::fs::write(dir.join(&file), j.to_string()).expect("write");
            cases.push((format!("{file} {name}"), valid));
        }
    };
    let mut shipped = 0;
    for e in std::fs::read_dir(root().join("scenes"))
        .expect("scenes")
        .flatten()
    {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "toml") {
            shipped += 1;
            write(
                p.display().to_string(),
                &std::fs::read_to_string(&p).expect("scene"),
                true,
            );
        }
    }
    let mut rejected = 0;
    for e in std::fs::read_dir(root().join("tests/bad_scenes"))
        .expect("fixtures")
        .flatten()
    {
        let p = e.path();
        if p.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let expected = std::fs::read_to_string(p.with_extension("expected")).unwrap_or_default();
        if schema_errors(&expected).is_empty() {
            continue;
        }
        rejected += 1;
        write(
            p.display().to_string(),
            &std::fs::read_to_string(&p).expect("fixture"),
            false,
        );
    }
    assert!(
        shipped >= 20 && rejected >= 7,
        "{shipped} scenes, {rejected} fixtures"
    );
    let list: String = cases
        .iter()
        .map(|(f, v)| format!("{} {}\n", u8::from(*v), f))
        .collect();
    std::fs::write(dir.join("cases.txt"), list).expect("write");
    let script = r#"
import json, sys, pathlib, jsonschema
d = pathlib.Path(sys.argv[1])
schema = json.loads((d / "schema.json").read_text())
jsonschema.Draft202012Validator.check_schema(schema)
v = jsonschema.Draft202012Validator(schema)
bad = 0
for line in (d / "cases.txt").read_text().splitlines():
    want, file, name = line.split(" ", 2)
    errors = list(v.iter_errors(json.loads((d / file).read_text())))
    if (not errors) != (want == "1"):
        bad += 1
        first = min(errors, key=lambda e: len(e.path)) if errors else None
        print(f"{name}: expected {'valid' if want == '1' else 'invalid'}:",
              first.message[:300] if first else "no error", "at", list(first.path) if first else "")
sys.exit(1 if bad else 0)
"#;
    let checked = python_command()
        .arg("-c")
        .arg(script)
        .arg(&dir)
        .output()
        .expect("python");
    assert!(
        checked.status.success(),
        "{}{}",
        String::from_utf8_lossy(&checked.stdout),
        String::from_utf8_lossy(&checked.stderr)
    );
    let _ = std::fs::remove_dir_all(dir);
}
