//! Every command the README shows, run as written in a fresh copy of the repository (the
//! files git tracks, nothing built or left by other tests), with the exit code the README
//! gives it: 0, or 1 where its comment says `exit 1`. `cargo run --release --` is the
//! medrob binary; `cargo …` lines name targets that must exist; shell redirections work as
//! in a terminal.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;

/// A README command: its line number, the text, and the exit code it should end with.
struct Shown {
    line: usize,
    text: String,
    exit: i32,
}

/// The commands in the README's code blocks: lines starting `cargo ` or `medrob `.
fn readme_commands() -> Vec<Shown> {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let mut inside = false;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            inside = !inside;
            continue;
        }
        let l = line.trim();
        if inside && (l.starts_with("cargo ") || l.starts_with("medrob ")) {
            let exit = if l.contains("# exit 1") { 1 } else { 0 };
            out.push(Shown {
                line: k + 1,
                text: l.to_string(),
                exit,
            });
        }
    }
    out
}

/// A fresh copy of the files git tracks.
fn fresh_clone() -> PathBuf {
    let dir = temp_dir("readme-clone");
    let files = Command::new("git")
        .args(["ls-files", "-z"])
        .current_dir(root())
        .output()
        .expect("git ls-files");
    for f in files.stdout.split(|b| *b == 0).filter(|f| !f.is_empty()) {
        let rel = Path::new(std::str::from_utf8(f).unwrap());
        let to = dir.join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(root().join(rel), &to).unwrap();
    }
    dir
}

#[test]
fn every_readme_command_runs_as_written_with_its_exit_code() {
    let commands = readme_commands();
    assert!(commands.len() > 30, "found {} commands", commands.len());
    let dir = fresh_clone();
    let binary = env!("CARGO_BIN_EXE_medrob");
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let mut failures = Vec::new();
    for c in &commands {
        if let Some(rest) = c.text.strip_prefix("cargo bench --bench ") {
            let target = rest.split_whitespace().next().unwrap_or("");
            if !manifest.contains(&format!("[[bench]]\nname = \"{target}\"")) {
                failures.push(format!("README:{}: no bench target `{target}`", c.line));
            }
            continue;
        }
        if c.text.starts_with("cargo test") || c.text.starts_with("cargo build") {
            // This is that command.
            continue;
        }
        let Some(args) = c
            .text
            .strip_prefix("cargo run --release -- ")
            .or_else(|| c.text.strip_prefix("medrob "))
        else {
            failures.push(format!(
                "README:{}: not a medrob command: {}",
                c.line, c.text
            ));
            continue;
        };
        let out = Command::new("sh")
            .arg("-c")
            .arg(format!("'{binary}' {args}"))
            .current_dir(&dir)
            .output()
            .expect("sh");
        if out.status.code() != Some(c.exit) {
            failures.push(format!(
                "README:{}: `{}` exited {:?}, the README says {}:\n{}",
                c.line,
                c.text,
                out.status.code(),
                c.exit,
                String::from_utf8_lossy(&out.stderr)
                    .lines()
                    .take(6)
                    .collect::<Vec<_>>()
                    .join("\n")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    let _ = std::fs::remove_dir_all(dir);
}
