//! `medrob schema`: the scene file's JSON Schema on stdout, for editors and CI.

use std::process::ExitCode;

use super::answer::{json_text, say};

/// Print the JSON Schema of scene files (draft 2020-12), for editors and linters.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `medrob schema`.
pub fn main(_: Args) -> ExitCode {
    say(&json_text(&crate::scene::json_schema::scene_schema()));
    ExitCode::SUCCESS
}
