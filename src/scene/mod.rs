//! Scene files: parse, apply `--set` overrides, validate, and compile into a [`Model`].
//!
//! Every problem is reported at once, each with the file, the key path, the offending value
//! and the line/column where the text has it (shared/design.md §4 "Errors"); nothing runs.

mod calibration;
mod check;
mod compile;
mod compile_room;
mod digitise;
mod hand;
pub mod json_schema;
pub mod keypath;
pub mod locate;
mod nifti;
pub mod overrides;
mod parse;
mod plan;
mod replication;
pub mod schema;
mod sensor;
mod stack;
mod wall;

use std::fmt;
use std::path::{Path, PathBuf};

use toml_edit::DocumentMut;

use crate::assets::{self, MAX_SCENE_BYTES, Source};
use crate::model::Model;
pub use keypath::KeyPath;
use locate::{Locator, line_col};
pub use overrides::{Override, OverrideError};

/// One thing wrong with a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Where in the document.
    pub key_path: KeyPath,
    /// The offending value, as written (when there is one).
    pub value: Option<String>,
    /// What is wrong and what is expected.
    pub message: String,
    /// 1-based line and column in the user's file, when the file has the key.
    pub line_col: Option<(usize, usize)>,
    /// The `--set` flag that wrote the value at fault, when one did (positions refer to the
    /// file as the user wrote it, so a flag's value has none).
    pub set_flag: Option<String>,
}

impl Problem {
    /// A problem at `key_path` with the value shown.
    pub fn at(key_path: KeyPath, value: impl fmt::Display, message: impl Into<String>) -> Self {
        Self {
            key_path,
            value: Some(value.to_string()),
            message: message.into(),
            line_col: None,
            set_flag: None,
        }
    }

    /// A problem at `key_path` with a number shown compactly (1e-300, not 300 digits).
    pub fn num(key_path: KeyPath, value: f64, message: impl Into<String>) -> Self {
        Self::at(key_path, crate::bounds::fmt_num(value), message)
    }

    /// A problem at `key_path` with no single value to show.
    pub fn missing(key_path: KeyPath, message: impl Into<String>) -> Self {
        Self {
            key_path,
            value: None,
            message: message.into(),
            line_col: None,
            set_flag: None,
        }
    }
}

/// Why a scene cannot be run. Maps to exit code 2.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneError {
    /// The file cannot be read.
    Read {
        /// The scene file.
        file: PathBuf,
        /// The OS error.
        message: String,
    },
    /// A `--set` flag is malformed or does not fit the document.
    Override(OverrideError),
    /// The scene has problems.
    Invalid {
        /// The scene file.
        file: PathBuf,
        /// Every problem found.
        problems: Vec<Problem>,
    },
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Every part that comes from the user is escaped: an id with a carriage return or a
        // bidi override cannot rewrite the line it is quoted in.
        // Every part is capped too: a 100-kB id would otherwise be echoed in full in each
        // message that names it.
        let e = |s: &str| crate::text::escape_within(s, 4 * crate::text::ECHO_CHARS);
        match self {
            SceneError::Read { file, message } => write!(
                f,
                "{}: cannot read the scene file: {}",
                e(&file.display().to_string()),
                e(message)
            ),
            SceneError::Override(o) => write!(f, "{}", e(&o.to_string())),
            SceneError::Invalid { file, problems } => {
                let n = problems.len();
                let file = e(&file.display().to_string());
                write!(
                    f,
                    "{file}: {n} problem{} in the scene:",
                    if n == 1 { "" } else { "s" }
                )?;
                for p in problems {
                    write!(f, "\n  {file}")?;
                    if let Some(flag) = &p.set_flag {
                        write!(f, " (--set {})", e(flag))?;
                    } else if let Some((l, c)) = p.line_col {
                        write!(f, ":{l}:{c}")?;
                    }
                    write!(f, ": {}", e(&p.key_path.to_string()))?;
                    if let Some(v) = &p.value {
                        write!(f, " = {}", e(v))?;
                    }
                    write!(f, ": {}", e(&p.message))?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for SceneError {}

/// Reads, overrides, validates and compiles the scene at `path`. `overrides` are `--set`
/// flags (`key.path=value`), applied in order. `shipped:NAME` names a scene carried in the
/// binary (`medrob list` shows them); anything else is a file, read only if it is a regular
/// file of at most 4 MiB.
pub fn load(path: &Path, overrides: &[String]) -> Result<Model, SceneError> {
    let source = scene_source(path)?;
    let file = source.display_path();
    let text = source
        .read(MAX_SCENE_BYTES)
        .map_err(|message| SceneError::Read {
            file: file.clone(),
            message,
        })?;
    load_text(&text, &file, &source.base(), overrides)
}

/// The scene a command line names: `shipped:NAME` or a file.
pub fn scene_source(path: &Path) -> Result<Source, SceneError> {
    let written = path.to_string_lossy();
    match assets::shipped_name(&written) {
        Some(name) => assets::scene(name)
            .map(Source::Shipped)
            .ok_or_else(|| SceneError::Read {
                file: path.to_path_buf(),
                message: format!(
                    "no shipped scene `{name}` (shipped: {})",
                    assets::names(assets::SCENES).join(", ")
                ),
            }),
        None => Ok(Source::File(path.to_path_buf())),
    }
}

/// As [`load`], with the text given; `path` names the file in messages and anchors relative
/// asset paths (tests use it for inline scenes, as MuJoCo's `LoadModelFromString`).
pub fn load_str(text: &str, path: &Path, overrides: &[String]) -> Result<Model, SceneError> {
    load_text(
        text,
        path,
        &Source::File(path.to_path_buf()).base(),
        overrides,
    )
}

fn load_text(
    text: &str,
    path: &Path,
    base: &assets::Base,
    overrides: &[String],
) -> Result<Model, SceneError> {
    let invalid = |problems: Vec<Problem>| SceneError::Invalid {
        file: path.to_path_buf(),
        problems,
    };
    let mut doc: DocumentMut = match text.parse() {
        Ok(d) => d,
        Err(e) => {
            let e: toml_edit::TomlError = e;
            let lc = e.span().map(|s| line_col(text, s.start));
            return Err(invalid(vec![Problem {
                line_col: lc,
                ..Problem::missing(
                    KeyPath::root(),
                    format!("not valid TOML: {}", e.message().trim()),
                )
            }]));
        }
    };
    let mut applied = Vec::new();
    for flag in overrides {
        let o = Override::parse(flag).map_err(SceneError::Override)?;
        let written = o.apply(&mut doc).map_err(SceneError::Override)?;
        applied.push((o.flag, written));
    }
    let effective = if overrides.is_empty() {
        text.to_string()
    } else {
        doc.to_string()
    };
    // Positions are looked up in the file as written, so a --set that adds a line does not
    // shift them; a problem in a value a --set wrote names the flag instead.
    let locator = Locator::new(text);
    let locate = |mut problems: Vec<Problem>| {
        for p in &mut problems {
            if let Some((flag, _)) = applied
                .iter()
                .rev()
                .find(|(_, written)| p.key_path.starts_with(written))
            {
                p.set_flag = Some(flag.clone());
                p.line_col = None;
            } else if p.line_col.is_none() {
                p.line_col = locator.find(&p.key_path);
            }
        }
        // In file order; problems from --set flags and defaults last.
        problems.sort_by_key(|p| p.line_col.unwrap_or((usize::MAX, usize::MAX)));
        problems
    };

    let (parsed, mut problems) = parse::parse(&effective);
    let Some(parsed) = parsed else {
        return Err(invalid(locate(problems)));
    };
    let clean = problems.is_empty();
    match compile::compile(&parsed, path, base, &effective) {
        Ok(model) if clean => Ok(model),
        Ok(_) => Err(invalid(locate(problems))),
        Err(more) => {
            problems.extend(more);
            Err(invalid(locate(problems)))
        }
    }
}

/// The kinds a scene may name, as `medrob list` shows them.
pub fn kinds_text() -> String {
    format!(
        "task executors: {}\ncorrectors: {}\nsafety checks: {}\nbody kinds: static, kinematic (motion: sinusoid, waypoints, pivot), dynamic\ntracker kinds: optical, magnetic\n",
        crate::control::TaskKind::NAMES.join(", "),
        crate::control::stack::CorrectorKind::NAMES.join(", "),
        crate::control::stack::SafetyKind::NAMES.join(", ")
    )
}
