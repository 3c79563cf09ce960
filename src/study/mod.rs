//! Studies: a base scene run over axes of `--set` overrides and seeds (`medrob sweep`).
//! A study file names the scene, the axes (a list of values, or a range with a step), how
//! they combine (grid, zip, or seeded random samples) and the seeds; it expands into
//! points, each with a stable index (its place in the expansion) and a stable id (a hash of
//! its overrides), so that a job array task, a resumed sweep and the merged table agree on
//! which run is which.

pub mod parquet;
pub mod table;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::math::fnv1a64;

/// The most points a study may have (a typo in a range's step must not start a billion
/// runs).
pub const MAX_POINTS: usize = 100_000;

/// The largest study file read (bytes).
const MAX_STUDY_BYTES: u64 = 1 << 20;

/// A study file (TOML).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// `[study]`: the scene and how the axes combine.
    pub study: StudySection,
    /// `[[axis]]`: the parameters swept.
    #[serde(default)]
    pub axis: Vec<AxisSection>,
}

/// `[study]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudySection {
    /// The study's name (default: the file's stem).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The base scene: a path relative to the study file, or `shipped:NAME`.
    pub scene: String,
    /// Overrides applied to every point before the axes' (`scene.duration_s=40`).
    #[serde(default)]
    pub set: Vec<String>,
    /// How the axes combine: `grid` (every combination, the first axis slowest), `zip` (the
    /// i-th value of every axis; all of one length) or `random` (`samples` draws).
    #[serde(default)]
    pub sampling: Sampling,
    /// `random`: how many parameter points to draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
    /// `random`: the seed of the draws (not the scenes' seeds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling_seed: Option<u64>,
    /// The scene seeds each parameter point runs with: a count `n` (seeds 1 … n) or a list.
    /// Absent: the scene's own seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<Seeds>,
    /// Write each run's recording (`<out>/<id>/run.rrd`).
    #[serde(default)]
    pub record: bool,
}

/// How the axes combine.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// Every combination; the first axis varies slowest.
    #[default]
    Grid,
    /// The i-th value of every axis together.
    Zip,
    /// Seeded random draws: a listed value or a level of a stepped range uniformly, a
    /// range without a step uniformly in [from, to].
    Random,
}

/// The seeds of a study.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(untagged, try_from = "toml::Value")]
pub enum Seeds {
    /// Seeds 1 … n.
    Count(u64),
    /// These seeds.
    List(Vec<u64>),
}

impl TryFrom<toml::Value> for Seeds {
    type Error = String;

    fn try_from(v: toml::Value) -> Result<Self, String> {
        let seed = |x: &toml::Value| match x {
            toml::Value::Integer(i) if *i >= 0 => Ok(*i as u64),
            other => Err(format!("{other} is not a seed (a whole number ≥ 0)")),
        };
        match &v {
            toml::Value::Integer(_) => seed(&v).map(Seeds::Count),
            toml::Value::Array(a) => a
                .iter()
                .map(seed)
                .collect::<Result<_, _>>()
                .map(Seeds::List),
            other => Err(format!(
                "{other} is neither a count of seeds (5: seeds 1 … 5) nor a list ([3, 7, 11])"
            )),
        }
    }
}

/// `[[axis]]`: one parameter.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisSection {
    /// The `--set` key path (`controller.prediction.method`, `robot[linac].servo.latency_ms`).
    pub key: String,
    /// The values, as TOML values (numbers, strings, booleans, arrays).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<toml::Value>>,
    /// A range instead of a list.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<RangeSection>,
}

/// `range = { from, to, step }`: from, from + step, … up to `to` (inclusive).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RangeSection {
    /// The first value.
    pub from: f64,
    /// The last value (reached if a whole number of steps away).
    pub to: f64,
    /// The step (> 0); only `random` sampling may leave it out (uniform in [from, to]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
}

/// A study that cannot be expanded: the file and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {message}")]
pub struct StudyError {
    /// The study file.
    pub file: String,
    /// What is wrong, naming the key and value.
    pub message: String,
}

/// One run of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Its place in the expansion: 0 … count − 1 (a job array's task index).
    pub index: usize,
    /// A hash of its overrides (16 hex digits): its folder in `<out>/`.
    pub id: String,
    /// The scene seed, if the study has a seed axis.
    pub seed: Option<u64>,
    /// The axes' values, in axis order: (key, TOML text of the value).
    pub params: Vec<(String, String)>,
    /// Every override, in the order applied: the study's `set`, the axes', the seed's.
    pub overrides: Vec<String>,
}

/// A point as its run's report names it: the study, the point, and what was set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointRecord {
    /// The study's name.
    pub study: String,
    /// The study file, as given.
    pub file: String,
    /// The point's index.
    pub index: usize,
    /// The point's id.
    pub id: String,
    /// The scene seed the study set, if it has a seed axis.
    pub seed: Option<u64>,
    /// The axes' values: (key, TOML text).
    pub params: Vec<(String, String)>,
    /// Every override applied.
    pub overrides: Vec<String>,
}

impl Study {
    /// The record of point `p` for its report.
    pub fn record(&self, p: &Point) -> PointRecord {
        PointRecord {
            study: self.name.clone(),
            file: self.file.display().to_string(),
            index: p.index,
            id: p.id.clone(),
            seed: p.seed,
            params: p.params.clone(),
            overrides: p.overrides.clone(),
        }
    }
}

/// An axis's values: listed, stepped, or continuous (random sampling only).
#[derive(Clone, Debug, PartialEq)]
enum Levels {
    Listed(Vec<toml::Value>),
    Uniform { from: f64, to: f64 },
}

/// A study read and checked: its scene and its points.
#[derive(Clone, Debug)]
pub struct Study {
    /// The study file.
    pub file: PathBuf,
    /// The study's name.
    pub name: String,
    /// The base scene (resolved against the study's folder), or `shipped:NAME`.
    pub scene: PathBuf,
    /// Whether each run is recorded.
    pub record: bool,
    /// The axes' keys, in order.
    pub keys: Vec<String>,
    /// Every point, by index.
    pub points: Vec<Point>,
}

impl Study {
    /// Reads and expands the study at `path`.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        let file = path.display().to_string();
        let err = |message: String| StudyError {
            file: file.clone(),
            message,
        };
        let bytes = crate::assets::read_data_file(path, MAX_STUDY_BYTES).map_err(&err)?;
        let text = String::from_utf8(bytes).map_err(|e| err(format!("not UTF-8 text ({e})")))?;
        Self::parse(&text, path)
    }

    /// Expands a study given as text; `path` names it in messages and is where its scene
    /// path is resolved from.
    pub fn parse(text: &str, path: &Path) -> Result<Self, StudyError> {
        let file = path.display().to_string();
        let err = |message: String| StudyError {
            file: file.clone(),
            message,
        };
        let de = toml::Deserializer::parse(text).map_err(|e| err(e.to_string().trim().into()))?;
        let parsed: StudyFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let at = e.path().to_string();
            let inner = e.into_inner();
            let line = inner
                .span()
                .map(|sp| text[..sp.start.min(text.len())].matches('\n').count() + 1);
            let what = inner.message().trim().to_string();
            let what = match line {
                Some(l) => format!("{what} (line {l})"),
                None => what,
            };
            err(if at == "." {
                what
            } else {
                format!("{at}: {what}")
            })
        })?;
        let s = &parsed.study;
        let name = match &s.name {
            Some(n) if n.trim().is_empty() => return Err(err("study.name is empty".into())),
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|x| x.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into()),
        };
        let scene = if s.scene.starts_with("shipped:") {
            PathBuf::from(&s.scene)
        } else if s.scene.trim().is_empty() {
            return Err(err("study.scene is empty".into()));
        } else {
            path.parent().unwrap_or(Path::new(".")).join(&s.scene)
        };
        for (i, o) in s.set.iter().enumerate() {
            crate::scene::Override::parse(o)
                .map_err(|e| err(format!("study.set[{i}] = {o:?}: {}", e.message)))?;
        }
        let mut keys = Vec::new();
        let mut levels = Vec::new();
        for (i, a) in parsed.axis.iter().enumerate() {
            crate::scene::keypath::KeyPath::parse(&a.key)
                .map_err(|m| err(format!("axis[{i}].key = {:?}: {m}", a.key)))?;
            if a.key == "scene.seed" && s.seeds.is_some() {
                return Err(err(format!(
                    "axis[{i}].key = \"scene.seed\": the study has `seeds`; sweep the seed there"
                )));
            }
            if keys.contains(&a.key) {
                return Err(err(format!("axis[{i}].key = {:?}: swept twice", a.key)));
            }
            keys.push(a.key.clone());
            levels.push(axis_levels(a, s.sampling).map_err(|m| err(format!("axis[{i}]: {m}")))?);
        }
        let seeds: Vec<Option<u64>> = match &s.seeds {
            None => vec![None],
            Some(Seeds::Count(0)) => return Err(err("study.seeds = 0: give at least one".into())),
            Some(Seeds::Count(n)) if *n as usize > MAX_POINTS => {
                return Err(err(format!(
                    "study.seeds = {n}: more than {MAX_POINTS} runs"
                )));
            }
            Some(Seeds::Count(n)) => (1..=*n).map(Some).collect(),
            Some(Seeds::List(l)) if l.is_empty() => {
                return Err(err("study.seeds = []: give at least one".into()));
            }
            Some(Seeds::List(l)) => {
                let mut sorted = l.clone();
                sorted.sort_unstable();
                if sorted.windows(2).any(|w| w[0] == w[1]) {
                    return Err(err(format!("study.seeds = {l:?}: a seed is listed twice")));
                }
                l.iter().copied().map(Some).collect()
            }
        };
        let combos = combine(&levels, s).map_err(err)?;
        let total = combos.len().saturating_mul(seeds.len());
        if total > MAX_POINTS {
            return Err(err(format!(
                "{} parameter points × {} seeds = {total} runs, more than {MAX_POINTS}",
                combos.len(),
                seeds.len()
            )));
        }
        let mut points = Vec::with_capacity(total);
        for combo in &combos {
            for seed in &seeds {
                let params: Vec<(String, String)> = keys
                    .iter()
                    .zip(combo)
                    .map(|(k, v)| (k.clone(), v.to_string()))
                    .collect();
                let mut overrides = s.set.clone();
                overrides.extend(params.iter().map(|(k, v)| format!("{k}={v}")));
                if let Some(seed) = seed {
                    overrides.push(format!("scene.seed={seed}"));
                }
                let id = format!("{:016x}", mix64(fnv1a64(overrides.join("\n").as_bytes())));
                points.push(Point {
                    index: points.len(),
                    id,
                    seed: *seed,
                    params,
                    overrides,
                });
            }
        }
        Ok(Self {
            file: path.to_path_buf(),
            name,
            scene,
            record: s.record,
            keys,
            points,
        })
    }
}

/// SplitMix64's finaliser: FNV-1a alone leaves hashes of texts that differ in one
/// character alike in most digits, and ids are read by people.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The levels of one axis, checked.
fn axis_levels(a: &AxisSection, sampling: Sampling) -> Result<Levels, String> {
    match (&a.values, &a.range) {
        (Some(_), Some(_)) => Err(format!(
            "key {:?} has both `values` and `range`; give one",
            a.key
        )),
        (None, None) => Err(format!("key {:?} has neither `values` nor `range`", a.key)),
        (Some(v), None) if v.is_empty() => {
            Err(format!("values = []: key {:?} has no values", a.key))
        }
        (Some(v), None) => {
            for x in v {
                if let toml::Value::Float(f) = x
                    && !f.is_finite()
                {
                    return Err(format!("values: {f} is not a finite number"));
                }
            }
            Ok(Levels::Listed(v.clone()))
        }
        (None, Some(r)) => {
            if !(r.from.is_finite() && r.to.is_finite()) || r.to < r.from {
                return Err(format!(
                    "range = {{ from = {}, to = {} }}: needs finite numbers with from ≤ to",
                    r.from, r.to
                ));
            }
            match r.step {
                None if sampling == Sampling::Random => Ok(Levels::Uniform {
                    from: r.from,
                    to: r.to,
                }),
                None => Err(
                    "range has no step: only `sampling = \"random\"` draws from a range without one"
                        .into(),
                ),
                Some(step) if !(step > 0.0 && step.is_finite()) => {
                    Err(format!("range.step = {step}: must be a finite number > 0"))
                }
                Some(step) => {
                    let n = ((r.to - r.from) / step + 1e-9).floor() + 1.0;
                    if n > MAX_POINTS as f64 {
                        return Err(format!(
                            "range from {} to {} by {step} has {n} values, more than {MAX_POINTS}",
                            r.from, r.to
                        ));
                    }
                    let whole = [r.from, r.to, step]
                        .iter()
                        .all(|x| x.fract() == 0.0 && x.abs() < 2f64.powi(53));
                    Ok(Levels::Listed(
                        (0..n as usize)
                            .map(|k| {
                                let x = r.from + k as f64 * step;
                                if whole {
                                    toml::Value::Integer(x as i64)
                                } else {
                                    // 12 significant digits: 0.1 · 3 is 0.3, not 0.30000000000000004.
                                    toml::Value::Float(format!("{x:.12e}").parse().unwrap_or(x))
                                }
                            })
                            .collect(),
                    ))
                }
            }
        }
    }
}

/// The parameter points: one value per axis each.
fn combine(levels: &[Levels], s: &StudySection) -> Result<Vec<Vec<toml::Value>>, String> {
    let listed = |l: &Levels| match l {
        Levels::Listed(v) => Some(v.clone()),
        Levels::Uniform { .. } => None,
    };
    if s.sampling != Sampling::Random && (s.samples.is_some() || s.sampling_seed.is_some()) {
        return Err("study.samples and study.sampling_seed are for `sampling = \"random\"`".into());
    }
    match s.sampling {
        Sampling::Grid => {
            let mut out: Vec<Vec<toml::Value>> = vec![Vec::new()];
            for l in levels {
                let values = listed(l).unwrap_or_default();
                if out.len().saturating_mul(values.len()) > MAX_POINTS {
                    return Err(format!("the grid has more than {MAX_POINTS} points"));
                }
                out = out
                    .iter()
                    .flat_map(|p| {
                        values.iter().map(move |v| {
                            let mut q = p.clone();
                            q.push(v.clone());
                            q
                        })
                    })
                    .collect();
            }
            Ok(out)
        }
        Sampling::Zip => {
            let lists: Vec<Vec<toml::Value>> = levels.iter().filter_map(listed).collect();
            let n = lists.first().map_or(1, Vec::len);
            if let Some((i, l)) = lists.iter().enumerate().find(|(_, l)| l.len() != n) {
                return Err(format!(
                    "sampling = \"zip\": axis[{i}] has {} values, axis[0] has {n}; zipped axes need one length",
                    l.len()
                ));
            }
            Ok((0..n)
                .map(|k| lists.iter().map(|l| l[k].clone()).collect())
                .collect())
        }
        Sampling::Random => {
            use rand::RngExt;
            let Some(n) = s.samples else {
                return Err("sampling = \"random\" needs study.samples (how many draws)".into());
            };
            if n == 0 || n > MAX_POINTS {
                return Err(format!("study.samples = {n}: must be 1 … {MAX_POINTS}"));
            }
            let mut rng = crate::rng::rng_for(s.sampling_seed.unwrap_or(0), "study/sampling");
            Ok((0..n)
                .map(|_| {
                    levels
                        .iter()
                        .map(|l| match l {
                            Levels::Listed(v) => v[rng.random_range(0..v.len())].clone(),
                            Levels::Uniform { from, to } => {
                                let x = from + (to - from) * rng.random::<f64>();
                                toml::Value::Float(format!("{x:.12e}").parse().unwrap_or(x))
                            }
                        })
                        .collect()
                })
                .collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(text: &str) -> Result<Study, StudyError> {
        Study::parse(text, Path::new("/studies/s.toml"))
    }

    #[test]
    fn a_grid_runs_every_combination_first_axis_slowest_seeds_innermost() -> Result<(), StudyError>
    {
        let s = study(
            r#"
[study]
scene = "../scenes/x.toml"
set = ["scene.duration_s=4"]
seeds = 2
[[axis]]
key = "controller.prediction.method"
values = ["none", "wlms"]
[[axis]]
key = "robot[linac].servo.latency_ms"
range = { from = 0, to = 10, step = 5 }
"#,
        )?;
        assert_eq!(s.name, "s");
        assert_eq!(s.scene, Path::new("/studies/../scenes/x.toml"));
        assert_eq!(s.points.len(), 2 * 3 * 2);
        let p = &s.points[3];
        assert_eq!(p.index, 3);
        assert_eq!(p.seed, Some(2));
        assert_eq!(
            p.overrides,
            [
                "scene.duration_s=4",
                "controller.prediction.method=\"none\"",
                "robot[linac].servo.latency_ms=5",
                "scene.seed=2"
            ]
        );
        assert_eq!(s.points[6].params[0].1, "\"wlms\"");
        // Ids are hashes of the overrides: distinct, and the same on every expansion.
        let mut ids: Vec<&str> = s.points.iter().map(|p| p.id.as_str()).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 12);
        Ok(())
    }

    #[test]
    fn zip_pairs_values_and_random_draws_are_seeded() -> Result<(), StudyError> {
        let z = study(
            "[study]\nscene = \"x.toml\"\nsampling = \"zip\"\n[[axis]]\nkey = \"a.b\"\nvalues = [1, 2, 3]\n[[axis]]\nkey = \"a.c\"\nrange = { from = 0.1, to = 0.3, step = 0.1 }\n",
        )?;
        assert_eq!(z.points.len(), 3);
        assert_eq!(z.points[2].overrides, ["a.b=3", "a.c=0.3"]);
        assert_eq!(z.points[0].seed, None);
        let text = "[study]\nscene = \"x.toml\"\nsampling = \"random\"\nsamples = 5\nsampling_seed = 3\nseeds = [4, 9]\n[[axis]]\nkey = \"a.b\"\nrange = { from = 0, to = 1 }\n";
        let (r1, r2) = (study(text)?, study(text)?);
        assert_eq!(r1.points, r2.points);
        assert_eq!(r1.points.len(), 10);
        assert_eq!(r1.points[1].seed, Some(9));
        for p in &r1.points {
            let x: f64 = p.params[0].1.parse().unwrap_or(-1.0);
            assert!((0.0..=1.0).contains(&x), "{x}");
        }
        Ok(())
    }

    #[test]
    fn bad_studies_name_the_key_and_value() {
        let bad = [
            ("[study]\nscene = \"x\"\nseeds = 0\n", "study.seeds = 0"),
            ("[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\n", "neither"),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nvalues = []\n",
                "no values",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nrange = { from = 0, to = 1 }\n",
                "no step",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nrange = { from = 0, to = 1, step = 0 }\n",
                "range.step = 0",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nrange = { from = 0, to = 1e9, step = 1 }\n",
                "more than",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nrange = { from = 0, to = nan, step = 1 }\n",
                "finite",
            ),
            (
                "[study]\nscene = \"x\"\nsampling = \"zip\"\n[[axis]]\nkey = \"a\"\nvalues = [1]\n[[axis]]\nkey = \"b\"\nvalues = [1, 2]\n",
                "one length",
            ),
            (
                "[study]\nscene = \"x\"\nsampling = \"random\"\n[[axis]]\nkey = \"a\"\nvalues = [1]\n",
                "needs study.samples",
            ),
            (
                "[study]\nscene = \"x\"\nsamples = 3\n",
                "for `sampling = \"random\"`",
            ),
            (
                "[study]\nscene = \"x\"\nseeds = 2\n[[axis]]\nkey = \"scene.seed\"\nvalues = [1]\n",
                "sweep the seed there",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a..b\"\nvalues = [1]\n",
                "axis[0].key",
            ),
            (
                "[study]\nscene = \"x\"\nset = [\"nokey\"]\n",
                "study.set[0]",
            ),
            ("[study]\nscene = \"x\"\nscenes = 1\n", "unknown field"),
            ("[study]\nscene = \"x\"\nseeds = [1, 1]\n", "listed twice"),
            (
                "[study]\nscene = \"x\"\nseeds = \"a\"\n",
                "study.seeds: \"a\" is neither a count",
            ),
            (
                "[study]\nscene = \"x\"\nseeds = [2, -1]\n",
                "-1 is not a seed",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nvalues = [1]\n[[axis]]\nkey = \"a\"\nvalues = [2]\n",
                "swept twice",
            ),
            (
                "[study]\nscene = \"x\"\n[[axis]]\nkey = \"a\"\nvalues = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n[[axis]]\nkey = \"b\"\nrange = { from = 0, to = 99999, step = 1 }\n",
                "more than 100000",
            ),
        ];
        for (text, want) in bad {
            match study(text) {
                Ok(_) => panic!("accepted {text}"),
                Err(e) => {
                    assert!(e.to_string().contains(want), "{text}: {e}");
                    assert!(e.to_string().starts_with("/studies/s.toml: "), "{e}");
                }
            }
        }
    }
}
