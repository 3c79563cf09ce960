//! Scene files: parse, apply `--set` overrides, validate, and compile into a [`Model`].
//!
//! Every problem is reported at once, each with the file, the key path, the offending value
//! and the line/column where the text has it (shared/design.md §4 "Errors"); nothing runs.

mod compile;
pub mod keypath;
pub mod locate;
pub mod overrides;
pub mod schema;

use std::fmt;
use std::path::{Path, PathBuf};

use toml_edit::DocumentMut;

use crate::model::Model;
pub use keypath::KeyPath;
use locate::{Locator, line_col};
pub use overrides::{Override, OverrideError};
use schema::SceneFile;

/// One thing wrong with a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Where in the document.
    pub key_path: KeyPath,
    /// The offending value, as written (when there is one).
    pub value: Option<String>,
    /// What is wrong and what is expected.
    pub message: String,
    /// 1-based line and column, when the text has the key.
    pub line_col: Option<(usize, usize)>,
}

impl Problem {
    /// A problem at `key_path` with the value shown.
    pub fn at(key_path: KeyPath, value: impl fmt::Display, message: impl Into<String>) -> Self {
        Self {
            key_path,
            value: Some(value.to_string()),
            message: message.into(),
            line_col: None,
        }
    }

    /// A problem at `key_path` with no single value to show.
    pub fn missing(key_path: KeyPath, message: impl Into<String>) -> Self {
        Self {
            key_path,
            value: None,
            message: message.into(),
            line_col: None,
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
        match self {
            SceneError::Read { file, message } => write!(
                f,
                "{}: cannot read the scene file: {message}",
                file.display()
            ),
            SceneError::Override(e) => write!(f, "{e}"),
            SceneError::Invalid { file, problems } => {
                let n = problems.len();
                write!(
                    f,
                    "{}: {n} problem{} in the scene:",
                    file.display(),
                    if n == 1 { "" } else { "s" }
                )?;
                for p in problems {
                    write!(f, "\n  {}", file.display())?;
                    if let Some((l, c)) = p.line_col {
                        write!(f, ":{l}:{c}")?;
                    }
                    write!(f, ": {}", p.key_path)?;
                    if let Some(v) = &p.value {
                        write!(f, " = {v}")?;
                    }
                    write!(f, ": {}", p.message)?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for SceneError {}

/// Reads, overrides, validates and compiles the scene at `path`. `overrides` are `--set`
/// flags (`key.path=value`), applied in order.
pub fn load(path: &Path, overrides: &[String]) -> Result<Model, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::Read {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    load_str(&text, path, overrides)
}

/// As [`load`], with the text given; `path` names the file in messages and anchors relative
/// asset paths (tests use it for inline scenes, as MuJoCo's `LoadModelFromString`).
pub fn load_str(text: &str, path: &Path, overrides: &[String]) -> Result<Model, SceneError> {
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
                key_path: KeyPath::root(),
                value: None,
                message: format!("not valid TOML: {}", e.message().trim()),
                line_col: lc,
            }]));
        }
    };
    for flag in overrides {
        let o = Override::parse(flag).map_err(SceneError::Override)?;
        o.apply(&mut doc).map_err(SceneError::Override)?;
    }
    let effective = if overrides.is_empty() {
        text.to_string()
    } else {
        doc.to_string()
    };
    let locator = Locator::new(&effective);
    let locate = |mut problems: Vec<Problem>| {
        for p in &mut problems {
            if p.line_col.is_none() {
                p.line_col = locator.find(&p.key_path);
            }
        }
        // In file order; problems with no place in the text (defaults) last.
        problems.sort_by_key(|p| p.line_col.unwrap_or((usize::MAX, usize::MAX)));
        problems
    };

    let (file, mut problems) = parse_typed(&effective);
    let Some(file) = file else {
        return Err(invalid(locate(problems)));
    };
    let base_dir = path.parent().unwrap_or(Path::new("."));
    match compile::compile(&file, path, base_dir, &effective) {
        Ok(model) if problems.is_empty() => Ok(model),
        Ok(_) => Err(invalid(locate(problems))),
        Err(more) => {
            problems.extend(more);
            Err(invalid(locate(problems)))
        }
    }
}

/// Deserialises the effective text, collecting every unknown key and the first type error.
fn parse_typed(text: &str) -> (Option<SceneFile>, Vec<Problem>) {
    let mut problems = Vec::new();
    let de = match toml::Deserializer::parse(text) {
        Ok(d) => d,
        Err(e) => {
            problems.push(Problem {
                key_path: KeyPath::root(),
                value: None,
                message: format!("not valid TOML: {}", e.message().trim()),
                line_col: e.span().map(|s| line_col(text, s.start)),
            });
            return (None, problems);
        }
    };
    let mut unknown = Vec::new();
    let mut on_unknown = |p: serde_ignored::Path<'_>| unknown.push(KeyPath::from_ignored(&p));
    let ignored = serde_ignored::Deserializer::new(de, &mut on_unknown);
    let result: Result<SceneFile, _> = serde_path_to_error::deserialize(ignored);
    for k in unknown {
        problems.push(Problem::missing(
            k,
            "unknown key (a typo?); see the scene-file reference in README.md",
        ));
    }
    match result {
        Ok(f) => (Some(f), problems),
        Err(e) => {
            let key_path = KeyPath::from_serde_path(e.path());
            let inner = e.inner();
            problems.push(Problem {
                key_path,
                value: None,
                message: inner.message().trim().to_string(),
                line_col: inner.span().map(|s| line_col(text, s.start)),
            });
            (None, problems)
        }
    }
}
