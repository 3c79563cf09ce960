//! The files medrob ships (robot URDFs and scenes), carried inside the binary so that an
//! installed or moved binary finds them without its source tree, and the one way files
//! named by users are read (regular files only, with a size cap).
//!
//! A shipped file is named `shipped:NAME`: `shipped:lbr7` (a robot, also `kin --robot lbr7`)
//! or `shipped:two_arms` (a scene). Inside a shipped scene, relative paths resolve among the
//! shipped files as they do in the source tree (`../assets/robots/lbr7.urdf`); a scene on
//! disk resolves its paths relative to itself, and may name a shipped robot as
//! `urdf = "shipped:lbr7"`. A file on disk never stands in for a shipped one.

use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// A file compiled into the binary.
#[derive(Debug, PartialEq, Eq)]
pub struct Shipped {
    /// Short name: `lbr7`, `two_arms`.
    pub name: &'static str,
    /// Path in the source tree: `assets/robots/lbr7.urdf`.
    pub path: &'static str,
    /// The file's text.
    pub text: &'static str,
}

/// The prefix naming a shipped file.
pub const PREFIX: &str = "shipped:";

macro_rules! shipped {
    ($name:literal, $path:literal) => {
        Shipped {
            name: $name,
            path: $path,
            text: include_str!(concat!("../", $path)),
        }
    };
}

/// The shipped robot models.
pub const ROBOTS: &[Shipped] = &[
    shipped!("carm", "assets/robots/carm.urdf"),
    shipped!("elbow6", "assets/robots/elbow6.urdf"),
    shipped!("elbow6_small", "assets/robots/elbow6_small.urdf"),
    shipped!("lbr7", "assets/robots/lbr7.urdf"),
    shipped!(
        "stereotaxic_needle",
        "assets/robots/stereotaxic_needle.urdf"
    ),
];

/// The shipped scenes.
pub const SCENES: &[Shipped] = &[
    shipped!("arm_cartesian", "scenes/arm_cartesian.toml"),
    shipped!("arm_trajectory", "scenes/arm_trajectory.toml"),
    shipped!("breathing_phantom", "scenes/breathing_phantom.toml"),
    shipped!("cardiac_replication", "scenes/cardiac_replication.toml"),
    shipped!("carm_positioning", "scenes/carm_positioning.toml"),
    shipped!("carm_xray", "scenes/carm_xray.toml"),
    shipped!("em_needle", "scenes/em_needle.toml"),
    shipped!("femur_navigation", "scenes/femur_navigation.toml"),
    shipped!("handeye_room", "scenes/handeye_room.toml"),
    shipped!("image_guided", "scenes/image_guided.toml"),
    shipped!("knee_virtual_wall", "scenes/knee_virtual_wall.toml"),
    shipped!("lung_plan", "scenes/lung_plan.toml"),
    shipped!("lung_plan_4d", "scenes/lung_plan_4d.toml"),
    shipped!("pointer_pivot", "scenes/pointer_pivot.toml"),
    shipped!("radiosurgery_head", "scenes/radiosurgery_head.toml"),
    shipped!("radiosurgery_lung", "scenes/radiosurgery_lung.toml"),
    shipped!(
        "radiosurgery_lung_calibrated",
        "scenes/radiosurgery_lung_calibrated.toml"
    ),
    shipped!(
        "radiosurgery_lung_markerless",
        "scenes/radiosurgery_lung_markerless.toml"
    ),
    shipped!(
        "radiosurgery_lung_occluded",
        "scenes/radiosurgery_lung_occluded.toml"
    ),
    shipped!(
        "radiosurgery_lung_trace",
        "scenes/radiosurgery_lung_trace.toml"
    ),
    shipped!("replication_contact", "scenes/replication_contact.toml"),
    shipped!("replication_tremor", "scenes/replication_tremor.toml"),
    shipped!("stereotaxic_biopsy", "scenes/stereotaxic_biopsy.toml"),
    shipped!("tms_head", "scenes/tms_head.toml"),
    shipped!("two_arms", "scenes/two_arms.toml"),
];

/// The shipped phantom anatomies.
pub const PHANTOMS: &[Shipped] = &[
    shipped!("chest", "assets/phantoms/chest.toml"),
    shipped!("heart", "assets/phantoms/heart.toml"),
];

/// The shipped breathing traces.
pub const TRACES: &[Shipped] = &[
    shipped!("irregular_seed3", "assets/traces/irregular_seed3.csv"),
    shipped!("r1_seed7", "assets/traces/r1_seed7.csv"),
];

/// A binary file compiled into the binary (a CT volume).
#[derive(Debug, PartialEq, Eq)]
pub struct ShippedBytes {
    /// Short name: `femur_ct`.
    pub name: &'static str,
    /// Path in the source tree.
    pub path: &'static str,
    /// The file's bytes.
    pub bytes: &'static [u8],
}

/// The shipped CT volumes (`drr --ct shipped:femur_ct`).
pub const VOLUMES: &[ShippedBytes] = &[ShippedBytes {
    name: "femur_ct",
    path: "assets/phantoms/femur_ct.nii.gz",
    bytes: include_bytes!("../assets/phantoms/femur_ct.nii.gz"),
}];

/// A shipped volume by name (`femur_ct`, `femur_ct.nii.gz`, or its source-tree path).
pub fn volume(name: &str) -> Option<&'static ShippedBytes> {
    VOLUMES.iter().find(|s| {
        s.name == name
            || s.path == name
            || Path::new(s.path).file_name().and_then(|f| f.to_str()) == Some(name)
    })
}

/// Largest anatomy or trace file read (bytes).
pub const MAX_DATA_BYTES: u64 = 64 << 20;

/// Largest scene file read (bytes).
pub const MAX_SCENE_BYTES: u64 = 4 << 20;
/// Largest URDF file read (bytes).
pub const MAX_URDF_BYTES: u64 = 16 << 20;

impl Shipped {
    /// `shipped:assets/robots/lbr7.urdf`: how messages and reports name it.
    pub fn display_path(&self) -> PathBuf {
        PathBuf::from(format!("{PREFIX}{}", self.path))
    }
}

/// Finds a shipped file of `list` by `name`, `name.ext`, or its source-tree path.
fn find(list: &'static [Shipped], name: &str) -> Option<&'static Shipped> {
    list.iter().find(|s| {
        s.name == name
            || s.path == name
            || Path::new(s.path).file_name().and_then(|f| f.to_str()) == Some(name)
    })
}

/// A shipped robot by name (`lbr7`, `lbr7.urdf`, `assets/robots/lbr7.urdf`).
pub fn robot(name: &str) -> Option<&'static Shipped> {
    find(ROBOTS, name)
}

/// A shipped scene by name (`two_arms`, `two_arms.toml`, `scenes/two_arms.toml`).
pub fn scene(name: &str) -> Option<&'static Shipped> {
    find(SCENES, name)
}

/// The text after `shipped:`, if `s` names a shipped file.
pub fn shipped_name(s: &str) -> Option<&str> {
    s.strip_prefix(PREFIX)
}

/// Where a file comes from: the disk, or the binary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A file on disk.
    File(PathBuf),
    /// A shipped file.
    Shipped(&'static Shipped),
}

impl Source {
    /// The path messages name.
    pub fn display_path(&self) -> PathBuf {
        match self {
            Source::File(p) => p.clone(),
            Source::Shipped(s) => s.display_path(),
        }
    }

    /// The text, for a file on disk read by [`read_text_file`] with `max_bytes`.
    pub fn read(&self, max_bytes: u64) -> Result<String, String> {
        match self {
            Source::File(p) => read_text_file(p, max_bytes),
            Source::Shipped(s) => Ok(s.text.to_string()),
        }
    }

    /// The folder relative paths inside this file resolve against.
    pub fn base(&self) -> Base {
        match self {
            Source::File(p) => Base::Dir(
                p.parent()
                    .filter(|d| !d.as_os_str().is_empty())
                    .unwrap_or(Path::new("."))
                    .to_path_buf(),
            ),
            Source::Shipped(s) => Base::Shipped(
                Path::new(s.path)
                    .parent()
                    .unwrap_or(Path::new(""))
                    .to_path_buf(),
            ),
        }
    }
}

/// What relative paths inside a file resolve against.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Base {
    /// A folder on disk.
    Dir(PathBuf),
    /// A folder of the source tree, inside the shipped files.
    Shipped(PathBuf),
}

impl Base {
    /// Resolves a robot path written in a scene: `shipped:NAME`, or a path relative to
    /// this base. Inside a shipped scene only shipped files can be named.
    pub fn resolve_robot(&self, written: &str) -> Result<Source, String> {
        self.resolve(written, ROBOTS, "robot")
    }

    /// Resolves a file of a shipped `list` (robots, phantoms, traces) written in a scene:
    /// `shipped:NAME`, or a path relative to this base. Inside a shipped scene only shipped
    /// files can be named.
    pub fn resolve(
        &self,
        written: &str,
        list: &'static [Shipped],
        what: &str,
    ) -> Result<Source, String> {
        if let Some(name) = shipped_name(written) {
            return find(list, name).map(Source::Shipped).ok_or_else(|| {
                format!(
                    "no shipped {what} `{name}` (shipped: {})",
                    names(list).join(", ")
                )
            });
        }
        match self {
            Base::Dir(d) => Ok(Source::File(d.join(written))),
            Base::Shipped(d) => {
                let path = normalize(&d.join(written));
                let key = path.to_string_lossy().replace('\\', "/");
                list.iter()
                    .find(|s| s.path == key)
                    .map(Source::Shipped)
                    .ok_or_else(|| format!("{PREFIX}{key} is not a shipped file"))
            }
        }
    }
}

/// The names of a list of shipped files.
pub fn names(list: &[Shipped]) -> Vec<&'static str> {
    list.iter().map(|s| s.name).collect()
}

/// `a/b/../c` → `a/c`, without touching the disk.
/// `a/b/../c` → `a/c`, as a shipped file's key (`/`-separated).
pub fn normalize_shipped(key: &str) -> String {
    normalize(Path::new(key))
        .to_string_lossy()
        .replace('\\', "/")
}

fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// Reads a UTF-8 text file that a user named. Only regular files are read (a device or
/// FIFO such as `/dev/zero` would be read until memory runs out, or block), and at most
/// `max_bytes`. The error says what the path is instead.
pub fn read_text_file(path: &Path, max_bytes: u64) -> Result<String, String> {
    let bytes = read_data_file(path, max_bytes)?;
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

/// Reads a file a user named as bytes, with the guards of [`read_text_file`].
pub fn read_data_file(path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if meta.is_dir() {
        return Err("is a folder, not a file".into());
    }
    if !meta.is_file() {
        return Err("is not a regular file (a device, FIFO or socket); give a file".into());
    }
    let too_big =
        || format!("is larger than {max_bytes} bytes, the most medrob reads for this kind of file");
    if meta.len() > max_bytes {
        return Err(too_big());
    }
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big());
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_files_are_found_by_name_file_name_and_path() {
        for n in ["lbr7", "lbr7.urdf", "assets/robots/lbr7.urdf"] {
            assert_eq!(robot(n).map(|s| s.name), Some("lbr7"));
        }
        assert_eq!(scene("two_arms.toml").map(|s| s.name), Some("two_arms"));
        assert!(robot("kuka").is_none());
        // Shipped scenes resolve their relative URDF paths among the shipped files only.
        let base = Source::Shipped(scene("two_arms").unwrap()).base();
        assert_eq!(
            base.resolve_robot("../assets/robots/elbow6.urdf"),
            Ok(Source::Shipped(robot("elbow6").unwrap()))
        );
        assert!(base.resolve_robot("../../etc/passwd").is_err());
        assert_eq!(
            Base::Dir(PathBuf::from("/x")).resolve_robot("shipped:carm"),
            Ok(Source::Shipped(robot("carm").unwrap()))
        );
        assert!(
            Base::Dir(PathBuf::from("/x"))
                .resolve_robot("shipped:kuka")
                .unwrap_err()
                .contains("lbr7")
        );
    }

    #[test]
    fn only_regular_files_are_read() {
        assert!(
            read_text_file(Path::new("/"), 10)
                .unwrap_err()
                .contains("folder")
        );
        if Path::new("/dev/zero").exists() {
            assert!(
                read_text_file(Path::new("/dev/zero"), 10)
                    .unwrap_err()
                    .contains("not a regular file")
            );
        }
        let dir = std::env::temp_dir().join(format!("medrob-assets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("big.txt");
        std::fs::write(&f, "x".repeat(100)).unwrap();
        assert!(read_text_file(&f, 99).unwrap_err().contains("larger"));
        assert_eq!(read_text_file(&f, 100).unwrap().len(), 100);
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_text_file(&f, 100).unwrap_err().contains("UTF-8"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
