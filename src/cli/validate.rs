//! `medrob validate`: a scene checked and described without running it.

use std::path::PathBuf;
use std::process::ExitCode;

use super::answer::{bad_input, say};
use crate::bounds::fmt_bytes;
use crate::model::Model;

/// Check a scene without running it.
#[derive(clap::Args)]
pub struct Args {
    /// The scene file (TOML), or `shipped:NAME` for a shipped scene.
    scene: PathBuf,
    /// Override a scene value (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print the effective scene (after --set) too.
    #[arg(long)]
    print_resolved: bool,
}

/// Runs `medrob validate`.
pub fn main(a: Args) -> ExitCode {
    match crate::scene::load(&a.scene, &a.set) {
        Ok(model) => {
            say(&crate::text::escape_lines(&format!(
                "ok: {}\n",
                describe(&model)
            )));
            if a.print_resolved {
                // The scene as TOML, verbatim: a value with a line break stays the TOML
                // string it is (escaping would change the text).
                say(&format!("\n{}\n", model.effective_toml));
            }
            ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

/// What a scene asks for: its timing, tasks, robots, bodies, expectations and the work.
pub fn describe(model: &Model) -> String {
    let mut s = format!(
        "{}: \"{}\", {} ticks at {} Hz ({} s), seed {}, record {} Hz",
        model.file.display(),
        model.name,
        model.n_ticks,
        model.sim.physics_hz,
        model.duration_s,
        model.seed,
        model.record_hz
    );
    for t in &model.tasks {
        s.push_str(&format!(
            "\n  task {}: {} Hz (every {:.2} ticks)",
            t.id,
            t.rate_hz,
            t.schedule.period_ticks()
        ));
    }
    for r in &model.robots {
        s.push_str(&format!(
            "\n  robot {}: {} ({} joints), servo ω = {:.1} rad/s, latency {} ticks",
            r.id,
            r.description.file.display(),
            r.description.dof(),
            r.servo.omega_rad_s,
            r.servo.latency_ticks
        ));
    }
    for b in &model.bodies {
        let kind = match &b.kind {
            crate::model::BodyKind::Patient { structure } => format!(
                "kinematic, the patient's `{}`",
                model
                    .patient
                    .as_ref()
                    .and_then(|p| p.structures.get(*structure))
                    .map_or("?", |s| s.id.as_str())
            ),
            k => k.describe(),
        };
        s.push_str(&format!("\n  body {}: {kind}", b.id));
    }
    s.push_str(&format!("\n  {} expectation(s)", model.expectations.len()));
    let w = model.work();
    s.push_str(&format!(
        "\n  work: {} physics steps; with --record, {} samples at {} Hz, about {}",
        w.ticks,
        w.record_samples,
        model.record_hz,
        fmt_bytes(w.record_bytes)
    ));
    s
}
