//! The files a command writes: checked before anything runs, and written so that nothing a
//! user had is lost. An output may not be one of the command's inputs or another of its
//! outputs (the same file, also through a link or another spelling of the path), and a
//! regular file is written to a temporary file beside it and renamed over the target only
//! once it is complete, so a failed or interrupted write leaves the old file as it was.
//! Character devices (`/dev/null`, `/dev/stdout`) are written in place.

use std::path::{Path, PathBuf};

/// One output of a command: the flag that names it, and the path.
#[derive(Clone, Copy, Debug)]
pub struct Output<'a> {
    /// The flag, as the user wrote it (`--record`).
    pub flag: &'a str,
    /// The path given.
    pub path: &'a Path,
}

/// The outputs a command was given: each `(flag, path)` whose path is set.
pub fn given<'a>(flags: &[(&'a str, Option<&'a Path>)]) -> Vec<Output<'a>> {
    flags
        .iter()
        .filter_map(|&(flag, p)| p.map(|path| Output { flag, path }))
        .collect()
}

/// The identity of an existing file (device and inode on Unix), for "the same file".
#[cfg(unix)]
fn identity(p: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn identity(p: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(p).ok()
}

/// Whether `p` is a character device (`/dev/null`, a terminal, `/dev/stdout` on a terminal):
/// such outputs are written in place and may be named more than once.
pub fn is_char_device(p: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        std::fs::metadata(p).is_ok_and(|m| m.file_type().is_char_device())
    }
    #[cfg(not(unix))]
    {
        let _ = p;
        false
    }
}

/// The path with its folder made absolute (the file itself need not exist), for comparing
/// outputs that do not exist yet.
fn absolute(p: &Path) -> PathBuf {
    let parent = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let dir = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
    match p.file_name() {
        Some(name) => dir.join(name),
        None => dir,
    }
}

/// Checks one output path: its folder exists, and it is not a folder, FIFO, socket or block
/// device (a FIFO would block the end of the run until someone reads it).
pub fn check_output_path(p: &Path) -> Result<(), String> {
    let parent = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if p.as_os_str().is_empty() {
        return Err("an empty file name".into());
    }
    if !parent.is_dir() {
        return Err(format!(
            "{}: the folder {} does not exist",
            p.display(),
            parent.display()
        ));
    }
    if p.is_dir() {
        return Err(format!("{}: is a folder; give a file name", p.display()));
    }
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(p) {
        use std::os::unix::fs::FileTypeExt;
        let t = m.file_type();
        if t.is_fifo() || t.is_socket() || t.is_block_device() {
            return Err(format!(
                "{}: is a FIFO, socket or block device; give a file name",
                p.display()
            ));
        }
    }
    Ok(())
}

/// Checks a command's outputs against its inputs and each other: each output path is
/// usable ([`check_output_path`]), none is an input, and no two name the same file. One
/// message per problem, naming the flags.
pub fn check_outputs(inputs: &[(&str, &Path)], outputs: &[Output<'_>]) -> Result<(), String> {
    let mut problems = Vec::new();
    for (k, o) in outputs.iter().enumerate() {
        if let Err(m) = check_output_path(o.path) {
            problems.push(format!("{} {m}", o.flag));
            continue;
        }
        if is_char_device(o.path) {
            continue;
        }
        let id = identity(o.path);
        for (flag, input) in inputs {
            let same = match (&id, identity(input)) {
                (Some(a), Some(b)) => *a == b,
                _ => absolute(o.path) == absolute(input),
            };
            if same {
                problems.push(format!(
                    "{} {}: is the input {flag} {}; writing it would destroy the input",
                    o.flag,
                    o.path.display(),
                    input.display()
                ));
            }
        }
        for earlier in &outputs[..k] {
            if is_char_device(earlier.path) {
                continue;
            }
            let same = match (&id, identity(earlier.path)) {
                (Some(a), Some(b)) => *a == b,
                _ => absolute(o.path) == absolute(earlier.path),
            };
            if same {
                problems.push(format!(
                    "{} {} and {} {} are the same file: one would overwrite the other",
                    earlier.flag,
                    earlier.path.display(),
                    o.flag,
                    o.path.display()
                ));
            }
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("\n"))
    }
}

/// A file being written: a temporary file beside the target (same folder, so the rename is
/// atomic), renamed over it by [`PendingFile::commit`]. Dropped without a commit, the
/// temporary file is removed and the target is untouched. A character device is written in
/// place.
#[derive(Debug)]
pub struct PendingFile {
    target: PathBuf,
    temporary: Option<PathBuf>,
}

impl PendingFile {
    /// Prepares to write `target`. `suffix` is kept at the end of the temporary name, for
    /// writers that choose the format by the name (`.nii.gz`).
    pub fn new(target: &Path, suffix: &str) -> Self {
        if is_char_device(target) {
            return Self {
                target: target.to_path_buf(),
                temporary: None,
            };
        }
        // No dots before the suffix: writers that name by extension (the NIfTI writer
        // replaces the last one) then keep the name as given.
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().replace('.', "_"))
            .unwrap_or_default();
        let dir = target
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let temporary = dir.join(format!(
            ".{name}-medrob-{}-{}{suffix}",
            std::process::id(),
            unique()
        ));
        Self {
            target: target.to_path_buf(),
            temporary: Some(temporary),
        }
    }

    /// Where to write now.
    pub fn path(&self) -> &Path {
        self.temporary.as_deref().unwrap_or(&self.target)
    }

    /// The file the user named.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves the finished file onto the target.
    pub fn commit(mut self) -> Result<(), String> {
        if let Some(tmp) = self.temporary.take() {
            std::fs::rename(&tmp, &self.target).map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                format!("{}: cannot write: {}", self.target.display(), io_text(&e))
            })?;
        }
        Ok(())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if let Some(tmp) = &self.temporary {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// A number distinct per call in this process (two pending files of one command).
fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// Writes `bytes` to `path` through a [`PendingFile`].
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), String> {
    let pending = PendingFile::new(path, "");
    std::fs::write(pending.path(), bytes)
        .map_err(|e| format!("{}: cannot write: {}", path.display(), io_text(&e)))?;
    pending.commit()
}

/// An I/O error as a person reads it: the system's message without Rust's debug text
/// (`Os { code: 2, kind: NotFound, … }`).
pub fn io_text(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(_) => {
            let s = e.to_string();
            // "No such file or directory (os error 2)" → without the code.
            match s.rfind(" (os error") {
                Some(i) => s[..i].to_string(),
                None => s,
            }
        }
        None => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("medrob-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn out<'a>(flag: &'a str, path: &'a Path) -> Output<'a> {
        Output { flag, path }
    }

    #[test]
    fn an_output_that_is_an_input_or_another_output_is_refused() {
        let d = dir("same");
        let input = d.join("scene.toml");
        std::fs::write(&input, "x").unwrap();
        let e = check_outputs(&[("SCENE", &input)], &[out("--record", &input)]).unwrap_err();
        assert!(
            e.contains("--record") && e.contains("destroy the input"),
            "{e}"
        );
        // Through another spelling of the path.
        let dotted = d.join(".").join("scene.toml");
        assert!(check_outputs(&[("SCENE", &input)], &[out("--report", &dotted)]).is_err());
        // Two outputs on one (not yet existing) path.
        let f = d.join("f.json");
        let e = check_outputs(&[], &[out("--record", &f), out("--report", &f)]).unwrap_err();
        assert!(e.contains("same file"), "{e}");
        // Through a link.
        #[cfg(unix)]
        {
            let link = d.join("link.toml");
            std::os::unix::fs::symlink(&input, &link).unwrap();
            assert!(check_outputs(&[("SCENE", &input)], &[out("--out", &link)]).is_err());
        }
        // /dev/null twice is fine.
        #[cfg(unix)]
        check_outputs(
            &[],
            &[
                out("--record", Path::new("/dev/null")),
                out("--report", Path::new("/dev/null")),
            ],
        )
        .unwrap();
        check_outputs(&[("SCENE", &input)], &[out("--report", &d.join("r.json"))]).unwrap();
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_pending_file_replaces_the_target_only_on_commit() {
        let d = dir("pending");
        let target = d.join("keep.txt");
        std::fs::write(&target, "old").unwrap();
        {
            let p = PendingFile::new(&target, "");
            std::fs::write(p.path(), "half").unwrap();
            // Dropped without a commit: the target is as it was, no temporary is left.
        }
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        write(&target, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn io_errors_read_as_text_not_debug() {
        let e = std::fs::read("/no/such/file").unwrap_err();
        let t = io_text(&e);
        assert!(!t.contains("Os {") && !t.contains("os error"), "{t}");
    }
}
