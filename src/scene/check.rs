//! The validators a scene's compilation shares (range, id, pose and shape checks), each
//! pushing its problem and carrying on, and the log of the assets a scene reads.

use crate::assets::Source;
use crate::bounds::{self, fmt_num, fmt_nums};
use crate::math::pose_from_xyz_rpy;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::*;
use crate::sim::shape::Shape;
use nalgebra::Isometry3;

/// The files a scene read besides itself (robots, anatomy, traces): their text goes into
/// the scene's hash, and those on disk are the run's inputs, which no output may overwrite.
#[derive(Debug, Default)]
pub(super) struct AssetLog {
    /// The bytes hashed: the effective scene text, then each asset's.
    pub hash: Vec<u8>,
    /// The assets read from disk.
    pub files: Vec<std::path::PathBuf>,
}

impl AssetLog {
    /// Records a binary asset (a CT volume), read from disk at `path` or shipped.
    pub fn add_bytes(&mut self, path: Option<&std::path::Path>, bytes: &[u8]) {
        self.hash.extend_from_slice(bytes);
        if let Some(p) = path
            && !self.files.iter().any(|f| f == p)
        {
            self.files.push(p.to_path_buf());
        }
    }

    /// Records an asset read from `source`.
    pub fn add(&mut self, source: &Source, text: &str) {
        self.hash.extend_from_slice(text.as_bytes());
        if let Source::File(p) = source
            && !self.files.contains(p)
        {
            self.files.push(p.clone());
        }
    }
}

/// Collects problems; each check pushes and carries on, so one run reports them all.
#[derive(Default)]
pub(super) struct Checker {
    pub(super) problems: Vec<Problem>,
    /// Ids refused by [`Checker::id`]: what names them is not reported again, and they
    /// feed no "did you mean".
    pub(super) rejected_ids: Vec<String>,
}

impl Checker {
    pub(super) fn positive(&mut self, p: KeyPath, v: f64) -> bool {
        if v > 0.0 && v.is_finite() {
            true
        } else {
            self.problems
                .push(Problem::num(p, v, "must be a positive number"));
            false
        }
    }

    /// A count (pixels, phases, pairs) within `range`; else the problem `message` at `p`.
    pub(super) fn count_within(
        &mut self,
        p: KeyPath,
        v: usize,
        range: std::ops::RangeInclusive<usize>,
        message: impl Into<String>,
    ) -> bool {
        let ok = range.contains(&v);
        if !ok {
            self.problems.push(Problem::num(p, v as f64, message));
        }
        ok
    }

    /// 0 < v ≤ max.
    pub(super) fn positive_max(&mut self, p: KeyPath, v: f64, max: f64, unit: &str) -> bool {
        if v > 0.0 && v <= max {
            true
        } else {
            self.problems.push(Problem::num(
                p,
                v,
                format!("must be a positive number up to {} {unit}", fmt_num(max))
                    .trim_end()
                    .to_string(),
            ));
            false
        }
    }

    pub(super) fn non_negative(&mut self, p: KeyPath, v: f64) -> bool {
        self.non_negative_max(p, v, f64::MAX, "")
    }

    /// 0 ≤ v ≤ max.
    pub(super) fn non_negative_max(&mut self, p: KeyPath, v: f64, max: f64, unit: &str) -> bool {
        if v >= 0.0 && v <= max {
            true
        } else {
            let m = if max < f64::MAX {
                format!("must be zero or positive, up to {} {unit}", fmt_num(max))
                    .trim_end()
                    .to_string()
            } else {
                "must be zero or positive".to_string()
            };
            self.problems.push(Problem::num(p, v, m));
            false
        }
    }

    /// lo ≤ v ≤ hi.
    pub(super) fn within_range(
        &mut self,
        p: KeyPath,
        v: f64,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> bool {
        if v >= lo && v <= hi {
            true
        } else {
            self.problems.push(Problem::num(
                p,
                v,
                format!("must be from {} to {} {unit}", fmt_num(lo), fmt_num(hi))
                    .trim_end()
                    .to_string(),
            ));
            false
        }
    }

    /// A time of a plan or motion: 0 ≤ t ≤ MAX_TIME_S.
    pub(super) fn time(&mut self, p: KeyPath, v: f64) -> bool {
        self.non_negative_max(p, v, bounds::MAX_TIME_S, "s")
    }

    pub(super) fn finite(&mut self, p: KeyPath, v: &[f64]) -> bool {
        if v.iter().all(|x| x.is_finite()) {
            true
        } else {
            self.problems
                .push(Problem::at(p, fmt_nums(v), "must be finite numbers"));
            false
        }
    }

    /// Every element finite with |x| ≤ max (positions, lengths, angles).
    pub(super) fn within(&mut self, p: KeyPath, v: &[f64], max: f64, unit: &str) -> bool {
        if bounds::all_within(v, max) {
            true
        } else {
            let shown = if v.len() == 1 {
                fmt_num(v[0])
            } else {
                fmt_nums(v)
            };
            self.problems.push(Problem::at(
                p,
                shown,
                format!(
                    "must be finite and within ±{} {unit} (the physical range medrob simulates)",
                    fmt_num(max)
                ),
            ));
            false
        }
    }

    pub(super) fn id(&mut self, p: KeyPath, id: &str, seen: &mut Vec<String>) {
        if id.is_empty()
            || !id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            self.problems.push(Problem::at(
                p,
                format!("\"{id}\""),
                "ids must be non-empty and use only letters, digits, `_` and `-` (they name metrics and recording entities)",
            ));
            self.rejected_ids.push(id.to_string());
        } else if seen.iter().any(|s| s == id) {
            self.problems.push(Problem::at(
                p,
                format!("\"{id}\""),
                "this id is already used by another robot or body",
            ));
        } else {
            seen.push(id.to_string());
        }
    }

    /// A problem at `at`: `id` is not one of `bodies` (the scene's body ids, listed).
    pub(super) fn unknown_body<'a>(
        &mut self,
        at: KeyPath,
        id: &str,
        bodies: impl Iterator<Item = &'a str>,
    ) {
        let known: Vec<&str> = bodies.collect();
        self.problems.push(Problem::at(
            at,
            format!("\"{id}\""),
            format!(
                "is not a body of the scene (bodies: {})",
                if known.is_empty() {
                    "none".into()
                } else {
                    crate::text::backticked(&known)
                }
            ),
        ));
    }

    pub(super) fn pose(&mut self, p: KeyPath, pose: &PoseSpec) -> Isometry3<f64> {
        self.within(p.key("xyz_m"), &pose.xyz_m, bounds::MAX_LENGTH_M, "m");
        self.within(
            p.key("rpy_deg"),
            &pose.rpy_deg,
            bounds::MAX_ANGLE_DEG,
            "deg",
        );
        pose_from_xyz_rpy(pose.xyz_m, pose.rpy_deg.map(f64::to_radians))
    }
}

pub(super) fn compile_shape(c: &mut Checker, p: &KeyPath, s: &ShapeSpec) -> Option<Shape> {
    let unused = |c: &mut Checker, key: &str, present: bool, kind: &str| {
        if present {
            c.problems.push(Problem::missing(
                p.key(key),
                format!("is not used by a {kind}"),
            ));
        }
    };
    let need = |c: &mut Checker, key: &str, v: Option<f64>, kind: &str| -> Option<f64> {
        match v {
            None => {
                c.problems.push(Problem::missing(
                    p.key(key),
                    format!("a {kind} needs {key}"),
                ));
                None
            }
            Some(x) if bounds::is_size(x) => Some(x),
            Some(x) => {
                c.problems.push(Problem::num(
                    p.key(key),
                    x,
                    format!(
                        "must be between {} and {} m",
                        fmt_num(bounds::MIN_SIZE_M),
                        fmt_num(bounds::MAX_LENGTH_M)
                    ),
                ));
                None
            }
        }
    };
    match s.kind {
        ShapeKindSpec::Box => {
            unused(c, "radius_m", s.radius_m.is_some(), "box");
            unused(c, "length_m", s.length_m.is_some(), "box");
            let Some(size) = s.size_m else {
                c.problems.push(Problem::missing(
                    p.key("size_m"),
                    "a box needs size_m = [x, y, z]",
                ));
                return None;
            };
            if size.iter().all(|v| bounds::is_size(*v)) {
                Some(Shape::Box {
                    half_extents_m: size.map(|v| v / 2.0),
                })
            } else {
                c.problems.push(Problem::at(
                    p.key("size_m"),
                    fmt_nums(&size),
                    format!(
                        "sizes must be between {} and {} m",
                        fmt_num(bounds::MIN_SIZE_M),
                        fmt_num(bounds::MAX_LENGTH_M)
                    ),
                ));
                None
            }
        }
        ShapeKindSpec::Sphere => {
            unused(c, "size_m", s.size_m.is_some(), "sphere");
            unused(c, "length_m", s.length_m.is_some(), "sphere");
            need(c, "radius_m", s.radius_m, "sphere").map(|r| Shape::Sphere { radius_m: r })
        }
        ShapeKindSpec::Capsule | ShapeKindSpec::Cylinder => {
            let kind = if s.kind == ShapeKindSpec::Capsule {
                "capsule"
            } else {
                "cylinder"
            };
            unused(c, "size_m", s.size_m.is_some(), kind);
            let r = need(c, "radius_m", s.radius_m, kind);
            let l = need(c, "length_m", s.length_m, kind);
            let (r, l) = (r?, l?);
            Some(if s.kind == ShapeKindSpec::Capsule {
                Shape::Capsule {
                    half_length_m: l / 2.0,
                    radius_m: r,
                }
            } else {
                Shape::Cylinder {
                    half_length_m: l / 2.0,
                    radius_m: r,
                }
            })
        }
    }
}
