//! `medrob list`: the shipped scenes and robots (carried in the binary), or the scenes and
//! URDFs of folders, each validated; and the kinds a scene may name.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::answer::{bad_input, say};
use crate::assets::{self, PREFIX, Source};

/// List the shipped scenes and robot models (carried in the binary), or the scenes and
/// URDFs of folders.
#[derive(clap::Args)]
pub struct Args {
    /// A folder of scenes to list instead of the shipped ones.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// A folder of robot models to list instead of the shipped ones.
    #[arg(long)]
    robots: Option<PathBuf>,
}

fn sorted_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {}", dir.display(), crate::files::io_text(&e)))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    v.sort();
    Ok(v)
}

/// Runs `medrob list`.
pub fn main(a: Args) -> ExitCode {
    let (scenes, robots) = (a.scenes.as_deref(), a.robots.as_deref());
    let scene_list: Vec<PathBuf> = match scenes {
        Some(dir) => match sorted_files(dir, "toml") {
            Ok(v) => v,
            Err(e) => return bad_input(e),
        },
        None => assets::SCENES
            .iter()
            .map(|s| PathBuf::from(format!("{PREFIX}{}", s.name)))
            .collect(),
    };
    let robot_list: Vec<Source> = match robots {
        Some(dir) => match sorted_files(dir, "urdf") {
            Ok(v) => v.into_iter().map(Source::File).collect(),
            Err(e) => return bad_input(e),
        },
        None => assets::ROBOTS.iter().map(Source::Shipped).collect(),
    };
    let mut text = format!(
        "scenes ({}):\n",
        scenes.map_or(
            "shipped; run one with `medrob run shipped:NAME`".into(),
            |d| d.display().to_string()
        )
    );
    let mut any_bad = false;
    for f in scene_list {
        match crate::scene::load(&f, &[]) {
            Ok(m) => {
                let robots: Vec<&str> = m.robots.iter().map(|r| r.id.as_str()).collect();
                text.push_str(&format!(
                    "  {:32} {:>6} s  robots: {:16} {} expectation(s)  \"{}\"\n",
                    f.display(),
                    m.duration_s,
                    robots.join(", "),
                    m.expectations.len(),
                    crate::text::escape_capped(&m.name)
                ));
            }
            Err(e) => {
                any_bad = true;
                text.push_str(&format!(
                    "  {:32} INVALID: {}\n",
                    f.display(),
                    e.to_string().lines().next().unwrap_or("")
                ));
            }
        }
    }
    text.push_str(&format!(
        "robots ({}):\n",
        robots.map_or(
            "shipped; use `--robot NAME` or `urdf = \"shipped:NAME\"`".into(),
            |d| d.display().to_string()
        )
    ));
    for source in robot_list {
        let name = match &source {
            Source::Shipped(s) => s.name.to_string(),
            Source::File(p) => p.display().to_string(),
        };
        match crate::sim::urdf::RobotDescription::from_source(&source) {
            Ok(d) => text.push_str(&format!(
                "  {:32} {} joints: {}  ({})\n",
                name,
                d.dof(),
                d.joint_names.join(", "),
                source.display_path().display()
            )),
            Err(e) => {
                any_bad = true;
                text.push_str(&format!("  {:32} INVALID: {}\n", name, e.message));
            }
        }
    }
    text.push_str(&crate::scene::kinds_text());
    say(&crate::text::escape_lines(&text));
    if any_bad {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}
