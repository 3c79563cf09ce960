//! Compiling the sensed room: `[patient]` (anatomy file, breathing, shifts), `[[tool]]`,
//! `[[tracker]]` and `[[imager]]`, with the validators of [`super::compile`].

use nalgebra::{Isometry3, Point3, Vector3};
use rand::RngExt;
use serde::Deserialize;

use crate::assets::{Base, MAX_DATA_BYTES, PHANTOMS, TRACES};
use crate::bounds::{self, fmt_num};
use crate::ids::{BodyId, RobotId};
use crate::math::pose_from_xyz_rpy;
use crate::model::{BodyKind, BodyModel, Carrier, RobotModel, ToolModel};
use crate::motion::{AxisTriple, Breathing, Preset, StructureMotion, Trace, TraceEnd};
use crate::rng::rng_for;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{ShapeSpec, ToolSection};
use crate::sources::patient::{Driver, PatientModel, Role, Shift, Structure};

use super::check::{AssetLog, Checker, compile_shape};

/// An anatomy file (`assets/phantoms/*.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AnatomyFile {
    name: String,
    #[serde(default)]
    structure: Vec<StructureSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StructureSpec {
    id: String,
    role: Role,
    #[serde(default)]
    shape: Option<ShapeSpec>,
    position_m: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
    #[serde(default)]
    motion: Option<MotionSpec>,
    #[serde(default)]
    moves_with: Option<String>,
    /// What the CT paints it as (skin, organs and targets; default: the role's).
    #[serde(default)]
    tissue: Option<crate::imaging::attenuation::Tissue>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MotionSpec {
    amplitude_mm: [f64; 3],
    #[serde(default)]
    lag_s: [f64; 3],
    #[serde(default = "one")]
    spine_factor: f64,
    #[serde(default)]
    cardiac_mm: [f64; 3],
}

fn one() -> f64 {
    1.0
}

/// Largest structure excursion accepted (mm).
const MAX_EXCURSION_MM: f64 = 200.0;
/// Largest lag (s).
const MAX_LAG_S: f64 = 10.0;

/// Reads and checks the anatomy file; its problems are reported at `patient.anatomy`, with
/// the file and the key inside it.
fn anatomy(
    c: &mut Checker,
    at: &KeyPath,
    written: &str,
    base: &Base,
    assets: &mut AssetLog,
) -> Option<(String, Vec<Structure>)> {
    let fail = |c: &mut Checker, msg: String| {
        c.problems
            .push(Problem::at(at.clone(), format!("\"{written}\""), msg));
    };
    let source = match base.resolve(written, PHANTOMS, "phantom") {
        Ok(s) => s,
        Err(e) => {
            fail(c, e);
            return None;
        }
    };
    let shown = source.display_path().display().to_string();
    let text = match source.read(MAX_DATA_BYTES) {
        Ok(t) => t,
        Err(e) => {
            fail(c, format!("{shown}: {e}"));
            return None;
        }
    };
    assets.add(&source, &text);
    let file: AnatomyFile = match toml::from_str(&text) {
        Ok(f) => f,
        Err(e) => {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
            fail(
                c,
                format!(
                    "{shown}{}: {}",
                    line.map(|l| format!(":{l}")).unwrap_or_default(),
                    e.message().trim()
                ),
            );
            return None;
        }
    };
    if file.structure.is_empty() {
        fail(c, format!("{shown}: the anatomy has no [[structure]]"));
        return None;
    }
    let mut out: Vec<Structure> = Vec::new();
    let mut ok = true;
    for (k, s) in file.structure.iter().enumerate() {
        let mut bad = |what: &str, value: String, why: &str| {
            ok = false;
            fail(
                c,
                format!(
                    "{shown}: structure[{k}] (`{}`).{what} = {value} {why}",
                    s.id
                ),
            );
        };
        if s.id.is_empty()
            || !s
                .id
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        {
            bad(
                "id",
                format!("\"{}\"", s.id),
                "must use letters, digits and `_`",
            );
        }
        if out.iter().any(|o| o.id == s.id) {
            bad("id", format!("\"{}\"", s.id), "is used twice");
        }
        if !bounds::all_within(&s.position_m, bounds::MAX_LENGTH_M) {
            bad(
                "position_m",
                crate::bounds::fmt_nums(&s.position_m),
                "must be finite and within ±1000 m",
            );
        }
        if !bounds::all_within(&s.rpy_deg, bounds::MAX_ANGLE_DEG) {
            bad(
                "rpy_deg",
                crate::bounds::fmt_nums(&s.rpy_deg),
                "must be finite angles",
            );
        }
        let mut motion = StructureMotion::fixed();
        match (&s.motion, &s.moves_with) {
            (Some(_), Some(_)) => bad("moves_with", "…".into(), "and motion exclude each other"),
            (Some(m), None) => {
                for (key, v) in [
                    ("motion.amplitude_mm", &m.amplitude_mm),
                    ("motion.cardiac_mm", &m.cardiac_mm),
                ] {
                    if !bounds::all_within(v, MAX_EXCURSION_MM) {
                        bad(
                            key,
                            crate::bounds::fmt_nums(v),
                            "amplitudes must be finite, within ±200 mm",
                        );
                    }
                }
                if !m.lag_s.iter().all(|l| (0.0..=MAX_LAG_S).contains(l)) {
                    bad(
                        "motion.lag_s",
                        crate::bounds::fmt_nums(&m.lag_s),
                        "lags must be 0 to 10 s",
                    );
                }
                if !(0.0..=1.0).contains(&m.spine_factor) {
                    bad(
                        "motion.spine_factor",
                        fmt_num(m.spine_factor),
                        "must be in [0, 1]",
                    );
                }
                motion = StructureMotion {
                    amplitude: AxisTriple::new(m.amplitude_mm),
                    lag_s: AxisTriple::new(m.lag_s),
                    spine_factor: m.spine_factor,
                    cardiac: AxisTriple::new(m.cardiac_mm),
                };
            }
            (None, Some(other)) => match out.iter().find(|o| &o.id == other) {
                Some(o) => motion = o.motion.clone(),
                None => bad(
                    "moves_with",
                    format!("\"{other}\""),
                    "names no structure listed before it",
                ),
            },
            (None, None) => {}
        }
        let shape = match (&s.shape, s.role.is_point()) {
            (Some(spec), false) => {
                let mut inner = Checker::default();
                let shape = compile_shape(&mut inner, &KeyPath::root().key("shape"), spec);
                for p in inner.problems {
                    bad(
                        &p.key_path.to_string(),
                        p.value.unwrap_or_default(),
                        &p.message,
                    );
                }
                shape
            }
            (None, false) => {
                bad(
                    "shape",
                    "(none)".into(),
                    "is needed: only fiducials and skin markers are points",
                );
                None
            }
            (Some(_), true) => {
                bad(
                    "shape",
                    "…".into(),
                    "is not used: fiducials and skin markers are points",
                );
                None
            }
            (None, true) => None,
        };
        if let Some(t) = s
            .tissue
            .filter(|_| !matches!(s.role, Role::Skin | Role::Organ | Role::Target))
        {
            bad(
                "tissue",
                serde_json::to_string(&t).unwrap_or_default(),
                "is only for skin, organs and targets (bones are cortex over cancellous bone; points are not painted)",
            );
        }
        out.push(Structure {
            id: s.id.clone(),
            role: s.role,
            shape,
            patient_from_rest: pose_from_xyz_rpy(s.position_m, s.rpy_deg.map(f64::to_radians)),
            motion,
            body: None,
            tissue: s.tissue,
        });
    }
    ok.then_some((file.name, out))
}

/// `[patient]` → the patient model; its structures with shapes are appended to `bodies`
/// (kinematic, posed by the patient source).
#[allow(clippy::too_many_arguments)]
pub(super) fn compile_patient(
    c: &mut Checker,
    file: &Parsed,
    base: &Base,
    seed: u64,
    duration_s: f64,
    bodies: &mut Vec<BodyModel>,
    ids: &mut Vec<String>,
    assets: &mut AssetLog,
) -> Option<PatientModel> {
    let p = file.patient.as_ref()?;
    let pp = KeyPath::root().key("patient");
    let world_from_patient = c.pose(pp.key("pose"), &p.pose);
    c.non_negative_max(pp.key("heart_rate_hz"), p.heart_rate_hz, 5.0, "Hz");
    let bp = pp.key("breathing");
    let b = &p.breathing;
    // A trace, when given, replaces the preset (so `--set patient.breathing.trace=…` works
    // on a scene written with a preset).
    let driver = match (&b.trace, b.preset) {
        _ if b.hold => Some(Driver::Hold),
        (Some(written), _) => {
            let at = bp.key("trace");
            let source = base.resolve(written, TRACES, "trace");
            let read = source.and_then(|s| {
                let shown = s.display_path().display().to_string();
                s.read(MAX_DATA_BYTES)
                    .map(|t| {
                        assets.add(&s, &t);
                        (shown.clone(), t)
                    })
                    .map_err(|e| format!("{shown}: {e}"))
            });
            match read {
                Err(e) => {
                    c.problems
                        .push(Problem::at(at, format!("\"{written}\""), e));
                    None
                }
                Ok((shown, text)) => {
                    match Trace::parse(&text, b.trace_end.unwrap_or(TraceEnd::Loop)) {
                        Err(e) => {
                            c.problems.push(Problem::at(
                                at,
                                format!("\"{written}\""),
                                format!("{shown}:{}: {}", e.line, e.kind),
                            ));
                            None
                        }
                        Ok(trace) => {
                            let (lo, hi) = trace.range(0);
                            let nominal = b.trace_nominal_mm.unwrap_or(hi - lo);
                            let samples = trace.times().len();
                            if samples < 2 {
                                c.problems.push(Problem::at(
                                    at,
                                    format!("\"{written}\""),
                                    format!("{shown}: has {samples} sample; a breathing trace needs at least two"),
                                ));
                                None
                            } else if b.trace_nominal_mm.is_none() && !(nominal > 0.0) {
                                c.problems.push(Problem::at(
                                    at,
                                    format!("\"{written}\""),
                                    format!("{shown}: is flat (every sample {} mm): give trace_nominal_mm, the excursion the structures' amplitudes are per", fmt_num(lo)),
                                ));
                                None
                            } else if !(nominal > 0.0 && nominal.is_finite()) {
                                c.problems.push(Problem::num(
                                    bp.key("trace_nominal_mm"),
                                    nominal,
                                    "must be a positive excursion (mm)",
                                ));
                                None
                            } else {
                                Some(Driver::Trace {
                                    trace,
                                    nominal_mm: nominal,
                                })
                            }
                        }
                    }
                }
            }
        }
        (None, preset) => {
            for (key, given) in [
                ("trace_end", b.trace_end.is_some()),
                ("trace_nominal_mm", b.trace_nominal_mm.is_some()),
            ] {
                if given {
                    c.problems.push(Problem::missing(
                        bp.key(key),
                        "applies only with a trace (breathing.trace = \"…\")",
                    ));
                }
            }
            let preset = preset.unwrap_or(Preset::R1);
            let mut rng = rng_for(seed, "patient/breathing");
            match Breathing::preset(preset, duration_s, &mut rng) {
                Ok(g) => Some(Driver::Generator(g)),
                Err(e) => {
                    c.problems.push(Problem::at(
                        bp.key("preset"),
                        format!("{preset:?}"),
                        e.to_string(),
                    ));
                    None
                }
            }
        }
    };
    let mut shifts = Vec::new();
    for (k, s) in p.shift.iter().enumerate() {
        let sp = pp.key("shift").index(k);
        let ok = c.time(sp.key("t_s"), s.t_s)
            & c.non_negative_max(sp.key("duration_s"), s.duration_s, bounds::MAX_TIME_S, "s")
            & c.within(sp.key("xyz_mm"), &s.xyz_mm, 1e3, "mm");
        if ok {
            shifts.push(Shift {
                t_s: s.t_s,
                duration_s: s.duration_s,
                offset_m: Vector3::from(s.xyz_mm) * 1e-3,
            });
        }
    }
    if let Some(r) = &p.random_shifts {
        let rp = pp.key("random_shifts");
        let ok = c.non_negative_max(rp.key("per_minute"), r.per_minute, 60.0, "per minute")
            & c.non_negative_max(rp.key("max_mm"), r.max_mm, 100.0, "mm");
        if ok && r.per_minute > 0.0 {
            // Poisson times (exponential gaps) and uniform offsets, from the seed.
            let mut rng = rng_for(seed, "patient/random_shifts");
            let mut t = 0.0;
            loop {
                let u: f64 = rng.random();
                t += -(1.0 - u).ln() * 60.0 / r.per_minute;
                if !(t < duration_s) {
                    break;
                }
                let d: [f64; 3] =
                    std::array::from_fn(|_| (2.0 * rng.random::<f64>() - 1.0) * r.max_mm);
                shifts.push(Shift {
                    t_s: t,
                    duration_s: 0.2,
                    offset_m: Vector3::from(d) * 1e-3,
                });
            }
        }
    }
    shifts.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let (name, mut structures) = anatomy(c, &pp.key("anatomy"), &p.anatomy, base, assets)?;
    let driver = driver?;
    let mut model = PatientModel {
        anatomy: name,
        world_from_patient,
        structures: Vec::new(),
        driver,
        heart_hz: p.heart_rate_hz,
        shifts,
    };
    for s in &mut structures {
        if let Some(shape) = s.shape {
            let id = format!("patient_{}", s.id);
            if ids.contains(&id) {
                c.problems.push(Problem::at(
                    pp.key("anatomy"),
                    format!("\"{}\"", p.anatomy),
                    format!(
                        "structure `{}` would be body `{id}`, an id already in use",
                        s.id
                    ),
                ));
            }
            ids.push(id.clone());
            s.body = Some(BodyId::from_index(bodies.len()));
            bodies.push(BodyModel {
                id,
                shape,
                world_from_body: Isometry3::identity(),
                kind: BodyKind::Patient { structure: 0 },
                friction: 0.5,
                metal: None,
                ct: None,
                radiopaque: None,
                start_from_planned: Isometry3::identity(),
                stereotaxic_frame: None,
                xray_spheres: Vec::new(),
                stiffness: None,
                removable: None,
            });
        }
    }
    model.structures = structures;
    for (i, s) in model.structures.iter().enumerate() {
        if let Some(b) = s.body {
            let start = model.world_from_structure(i, 0.0);
            let body = &mut bodies[b.index()];
            body.world_from_body = start;
            // The couch carries the patient and never moves: a static body.
            body.kind = if s.role == Role::Couch {
                BodyKind::Static
            } else {
                BodyKind::Patient { structure: i }
            };
        }
    }
    Some(model)
}

/// `[[tool]]` entries.
pub(super) fn compile_tools(
    c: &mut Checker,
    file: &Parsed,
    robots: &[RobotModel],
    bodies: &[BodyModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<ToolModel> {
    let mut out = Vec::new();
    for (i, t) in &file.tool {
        let tp = KeyPath::root().key("tool").index(*i);
        match tool(c, &tp, t, robots, bodies, ids, rejected) {
            Some(m) => out.push(m),
            None => rejected.push(t.id.clone()),
        }
    }
    out
}

fn tool(
    c: &mut Checker,
    tp: &KeyPath,
    t: &ToolSection,
    robots: &[RobotModel],
    bodies: &[BodyModel],
    ids: &mut Vec<String>,
    rejected: &[String],
) -> Option<ToolModel> {
    c.id(tp.key("id"), &t.id, ids);
    let carrier = match (&t.robot, &t.body) {
        (Some(r), None) => match robots.iter().position(|x| &x.id == r) {
            Some(k) => Some(Carrier::Flange(RobotId::from_index(k))),
            // Its robot was rejected: said once, there.
            None if rejected.contains(r) => None,
            None => {
                c.problems.push(Problem::at(
                    tp.key("robot"),
                    format!("\"{r}\""),
                    "no robot has this id",
                ));
                None
            }
        },
        (None, Some(b)) => match bodies.iter().position(|x| &x.id == b) {
            Some(k) => Some(Carrier::Body(BodyId::from_index(k))),
            None if rejected.contains(b) => None,
            None => {
                c.problems.push(Problem::at(
                    tp.key("body"),
                    format!("\"{b}\""),
                    "no body has this id",
                ));
                None
            }
        },
        _ => {
            c.problems.push(Problem::missing(
                tp.clone(),
                "a tool is carried by a robot's flange (robot = \"…\") or a body (body = \"…\"): give one",
            ));
            None
        }
    };
    let carrier_from_tool = c.pose(tp.key("pose"), &t.pose);
    let mut markers = Vec::new();
    for (k, m) in t.markers_mm.iter().enumerate() {
        if c.within(tp.key("markers_mm").index(k), &m.0, 1e4, "mm") {
            markers.push(Point3::from(Vector3::from(m.0) * 1e-3));
        }
    }
    if matches!(t.markers_mm.len(), 1 | 2) {
        c.problems.push(Problem::at(
            tp.key("markers_mm"),
            t.markers_mm.len(),
            "a tool needs at least 3 markers (Kabsch needs 3 non-collinear points), or none for a tool only a magnetic tracker follows",
        ));
        return None;
    }
    if !markers.is_empty()
        && markers.len() == t.markers_mm.len()
        && crate::registration::kabsch(&markers, &markers).is_err()
    {
        c.problems.push(Problem::missing(
            tp.key("markers_mm"),
            "the markers are collinear or coincide: the tool's orientation could not be measured",
        ));
        return None;
    }
    c.within(tp.key("tip_mm"), &t.tip_mm, 1e4, "mm");
    Some(ToolModel {
        id: t.id.clone(),
        carrier: carrier?,
        carrier_from_tool,
        markers_in_tool: markers,
        tip_in_tool: Point3::from(Vector3::from(t.tip_mm) * 1e-3),
    })
}

/// The patient structures of `role` named in `names` (all of them when None).
pub(super) fn pick_structures(
    c: &mut Checker,
    at: KeyPath,
    patient: Option<&PatientModel>,
    patient_written: bool,
    role: Role,
    names: Option<&Vec<String>>,
) -> Vec<usize> {
    let Some(p) = patient else {
        if names.is_some_and(|n| !n.is_empty()) && !patient_written {
            c.problems.push(Problem::missing(
                at,
                "the scene has no [patient] whose markers it could watch",
            ));
        }
        return Vec::new();
    };
    match names {
        None => p.of_role(role).collect(),
        Some(list) => list
            .iter()
            .enumerate()
            .filter_map(
                |(k, n)| match p.find(n).filter(|&i| p.structures[i].role == role) {
                    // Listed twice, a marker would count twice in every mean and metric.
                    Some(_) if list[..k].contains(n) => {
                        c.problems.push(Problem::at(
                            at.index(k),
                            format!("\"{n}\""),
                            "is listed twice",
                        ));
                        None
                    }
                    Some(i) => Some(i),
                    None => {
                        let known: Vec<&str> = p
                            .of_role(role)
                            .map(|i| p.structures[i].id.as_str())
                            .collect();
                        c.problems.push(Problem::at(
                            at.index(k),
                            format!("\"{n}\""),
                            format!(
                                "is not a marker of the anatomy (markers: {})",
                                known.join(", ")
                            ),
                        ));
                        None
                    }
                },
            )
            .collect(),
    }
}
