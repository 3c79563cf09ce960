//! Compiling the sensed room: `[patient]` (anatomy file, breathing, shifts), `[[tool]]`,
//! `[[tracker]]` and `[[imager]]`, with the validators of [`super::compile`].

use nalgebra::{Isometry3, Point3, Vector3};
use rand::RngExt;
use serde::Deserialize;

use crate::assets::{Base, MAX_DATA_BYTES, PHANTOMS, TRACES};
use crate::bounds::{self, fmt_num};
use crate::clock::{Schedule, ticks_at};
use crate::ids::{BodyId, RobotId, ToolId};
use crate::math::pose_from_xyz_rpy;
use crate::model::{BodyKind, BodyModel, Carrier, RobotModel, ToolModel};
use crate::motion::{AxisTriple, Breathing, Preset, StructureMotion, Trace, TraceEnd};
use crate::registration::tracking::{CameraNoise, StereoRig, WorkingVolume};
use crate::rng::rng_for;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{FourDctSection, ShapeSpec, ToolSection};
use crate::sensors::four_d_ct::FourDct;
use crate::sensors::optical::{MarkerNoise, OpticalTracker};
use crate::sensors::xray::StereoXray;
use crate::sensors::{Dropout, SensorKind, SensorModel};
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
        out.push(Structure {
            id: s.id.clone(),
            role: s.role,
            shape,
            patient_from_rest: pose_from_xyz_rpy(s.position_m, s.rpy_deg.map(f64::to_radians)),
            motion,
            body: None,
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
        match tool(c, &tp, t, robots, bodies, ids) {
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
) -> Option<ToolModel> {
    c.id(tp.key("id"), &t.id, ids);
    let carrier = match (&t.robot, &t.body) {
        (Some(r), None) => match robots.iter().position(|x| &x.id == r) {
            Some(k) => Some(Carrier::Flange(RobotId::from_index(k))),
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
    if t.markers_mm.len() < 3 {
        c.problems.push(Problem::at(
            tp.key("markers_mm"),
            t.markers_mm.len(),
            "a tool needs at least 3 markers (Kabsch needs 3 non-collinear points)",
        ));
        return None;
    }
    if markers.len() == t.markers_mm.len()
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
fn pick_structures(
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

/// `[[tracker]]` entries → optical sensors.
pub(super) fn compile_trackers(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    patient: Option<&PatientModel>,
    tools: &[ToolModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    let mut out = Vec::new();
    for (i, t) in &file.tracker {
        let tp = KeyPath::root().key("tracker").index(*i);
        c.id(tp.key("id"), &t.id, ids);
        let world_from_camera = c.pose(tp.key("pose"), &t.pose);
        let mut ok = c.positive_max(tp.key("rate_hz"), t.rate_hz, 4000.0, "Hz");
        if ok && t.rate_hz > physics_hz {
            c.problems.push(Problem::num(
                tp.key("rate_hz"),
                t.rate_hz,
                format!("exceeds physics_hz = {}", fmt_num(physics_hz)),
            ));
            ok = false;
        }
        ok &= c.non_negative_max(tp.key("latency_ms"), t.latency_ms, 1e4, "ms");
        ok &= c.positive_max(tp.key("baseline_m"), t.baseline_m, 10.0, "m");
        ok &= c.positive_max(tp.key("convergence_m"), t.convergence_m, 100.0, "m");
        let depths_ok = c.positive_max(tp.key("near_m"), t.near_m, 100.0, "m")
            & c.positive_max(tp.key("far_m"), t.far_m, 100.0, "m");
        ok &= depths_ok;
        if depths_ok && t.far_m <= t.near_m {
            c.problems.push(Problem::num(
                tp.key("far_m"),
                t.far_m,
                format!("must be beyond near_m = {}", fmt_num(t.near_m)),
            ));
            ok = false;
        }
        ok &= c.positive_max(tp.key("half_angle_deg"), t.half_angle_deg, 89.0, "deg");
        ok &= c.non_negative_max(tp.key("noise_lateral_mm"), t.noise_lateral_mm, 100.0, "mm");
        ok &= c.non_negative_max(tp.key("noise_depth_mm"), t.noise_depth_mm, 100.0, "mm");
        ok &= c.positive_max(tp.key("facing_max_deg"), t.facing_max_deg, 180.0, "deg");
        ok &= c.non_negative_max(
            tp.key("dropout_probability"),
            t.dropout_probability,
            1.0,
            "",
        );
        ok &= c.positive_max(
            tp.key("dropout_mean_samples"),
            t.dropout_mean_samples,
            1e6,
            "samples",
        );
        if ok && t.dropout_mean_samples < 1.0 {
            c.problems.push(Problem::num(
                tp.key("dropout_mean_samples"),
                t.dropout_mean_samples,
                "must be at least 1 sample",
            ));
            ok = false;
        }
        let markers = pick_structures(
            c,
            tp.key("markers"),
            patient,
            file.patient.is_some() || file.patient_rejected,
            Role::SkinMarker,
            t.markers.as_ref(),
        );
        let tool_ids: Vec<ToolId> = match &t.tools {
            None => (0..tools.len()).map(ToolId::from_index).collect(),
            Some(list) => list
                .iter()
                .enumerate()
                .filter_map(|(k, n)| match tools.iter().position(|x| &x.id == n) {
                    Some(j) => Some(ToolId::from_index(j)),
                    None => {
                        c.problems.push(Problem::at(
                            tp.key("tools").index(k),
                            format!("\"{n}\""),
                            "no [[tool]] has this id",
                        ));
                        None
                    }
                })
                .collect(),
        };
        let camera_ok = c.positive_max(tp.key("focal_px"), t.focal_px, 1e6, "px")
            & c.positive_max(tp.key("image_px"), t.image_px, 1e6, "px");
        if let Some(px) = t.pixel_noise_px {
            ok &= c.non_negative_max(tp.key("pixel_noise_px"), px, 1e3, "px");
            if t.noise_model != crate::scene::schema::NoiseModelSpec::Pixel {
                c.problems.push(Problem::missing(
                    tp.key("pixel_noise_px"),
                    "applies only with noise_model = \"pixel\"",
                ));
                ok = false;
            }
        }
        if !(ok && camera_ok) {
            rejected.push(t.id.clone());
            continue;
        }
        let rig = StereoRig::new(t.baseline_m, t.convergence_m, t.focal_px, [t.image_px; 2]);
        let camera_noise = CameraNoise {
            sigma_lateral: t.noise_lateral_mm * 1e-3,
            sigma_depth: t.noise_depth_mm * 1e-3,
        };
        let noise = match t.noise_model {
            crate::scene::schema::NoiseModelSpec::CameraFrame => {
                MarkerNoise::CameraFrame(camera_noise)
            }
            crate::scene::schema::NoiseModelSpec::Pixel => {
                let at = Point3::new(0.0, 0.0, t.convergence_m);
                let sigma_px = match t.pixel_noise_px {
                    Some(px) => px,
                    None => {
                        match rig.pixel_sigma_for_rms(&at, camera_noise.rms()) {
                            Ok(px) => px,
                            Err(e) => {
                                c.problems.push(Problem::missing(
                                tp.key("convergence_m"),
                                format!("the cameras cannot triangulate their convergence point: {e}"),
                            ));
                                continue;
                            }
                        }
                    }
                };
                MarkerNoise::Pixel { rig, sigma_px }
            }
        };
        out.push(SensorModel {
            id: t.id.clone(),
            schedule: Schedule::new(t.rate_hz, physics_hz),
            latency_ticks: ticks_at(t.latency_ms * 1e-3, physics_hz),
            dropout: (t.dropout_probability > 0.0).then_some(Dropout {
                probability: t.dropout_probability,
                mean_samples: t.dropout_mean_samples,
            }),
            on_request: false,
            kind: SensorKind::Optical(Box::new(OpticalTracker {
                world_from_camera,
                eyes: rig.cameras.map(|cam| cam.centre()),
                volume: WorkingVolume {
                    near: t.near_m,
                    far: t.far_m,
                    half_angle_rad: t.half_angle_deg.to_radians(),
                },
                noise,
                facing_max_rad: t.facing_max_deg.to_radians(),
                markers,
                tools: tool_ids,
            })),
        });
    }
    out
}

/// The largest detector side an imager may image at (px).
const MAX_IMAGE_PX: usize = 2048;
/// The most pixels a periodic imager may render in a run (each a ray through the patient,
/// and a byte in the recording): about ten minutes of this machine, a gigabyte of images.
const MAX_IMAGE_RAYS: f64 = 1e9;

/// `[[imager]]` entries → x-ray sensors: stereo imagers localising fiducials (and imaging
/// when asked), C-arm imagers imaging along a C-arm robot's beam.
#[allow(clippy::too_many_arguments)]
pub(super) fn compile_imagers(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    duration_s: f64,
    patient: Option<&PatientModel>,
    robots: &[RobotModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    use crate::scene::schema::{self as sch, ImagerKindSpec};
    let mut out = Vec::new();
    for (i, x) in &file.imager {
        let xp = KeyPath::root().key("imager").index(*i);
        c.id(xp.key("id"), &x.id, ids);
        let mut ok = true;
        if x.on_request && x.period_s.is_some() {
            c.problems.push(Problem::missing(
                xp.key("period_s"),
                "an imager on request has no period: give period_s or on_request = true, not both",
            ));
            ok = false;
        }
        let period_s = x.period_s.unwrap_or(sch::DEFAULT_XRAY_PERIOD_S);
        ok &= c.positive_max(xp.key("period_s"), period_s, bounds::MAX_TIME_S, "s");
        if ok && !x.on_request && period_s > duration_s {
            c.problems.push(Problem::num(
                xp.key("period_s"),
                period_s,
                format!("is longer than the run (duration_s = {}): no image would be taken after the first", fmt_num(duration_s)),
            ));
            ok = false;
        }
        if ok && period_s * physics_hz < 1.0 {
            c.problems.push(Problem::num(
                xp.key("period_s"),
                period_s,
                format!(
                    "is shorter than one physics step (physics_hz = {})",
                    fmt_num(physics_hz)
                ),
            ));
            ok = false;
        }
        ok &= c.non_negative_max(xp.key("latency_ms"), x.latency_ms, 1e5, "ms");
        // Keys of the other kind would be silently ignored.
        let (kind_name, foreign): (&str, Vec<(&str, bool)>) = match x.kind {
            ImagerKindSpec::StereoXray => (
                "stereo_xray",
                vec![("robot", x.robot.is_some()), ("sid_m", x.sid_m.is_some())],
            ),
            ImagerKindSpec::CArm => (
                "c_arm",
                vec![
                    ("isocenter_m", x.isocenter_m.is_some()),
                    ("source_distance_m", x.source_distance_m.is_some()),
                    ("detector_distance_m", x.detector_distance_m.is_some()),
                    ("beam_angle_deg", x.beam_angle_deg.is_some()),
                    ("noise_mm", x.noise_mm.is_some()),
                    ("four_d_ct", x.four_d_ct.is_some()),
                ],
            ),
        };
        for (key, given) in foreign {
            if given {
                c.problems.push(Problem::missing(
                    xp.key(key),
                    format!("does not apply to a {kind_name} imager"),
                ));
                ok = false;
            }
        }
        let image = match (&x.image, x.kind) {
            (Some(img), _) => image_spec(c, &xp.key("image"), img),
            (None, ImagerKindSpec::CArm) => image_spec(c, &xp.key("image"), &Default::default()),
            (None, ImagerKindSpec::StereoXray) => None,
        };
        ok &= x.image.is_none() || image.is_some();
        if let Some(spec) = &image
            && ok
            && !x.on_request
        {
            let views = if x.kind == ImagerKindSpec::StereoXray {
                2.0
            } else {
                1.0
            };
            let rays =
                ((duration_s / period_s).floor() + 1.0) * views * (spec.size_px as f64).powi(2);
            if rays > MAX_IMAGE_RAYS {
                c.problems.push(Problem::num(
                    xp.key("period_s"),
                    period_s,
                    format!(
                        "images {} pixels over the run at image.size_px = {}: at most {} (lengthen the period, shrink the image, or image on request)",
                        fmt_num(rays),
                        spec.size_px,
                        fmt_num(MAX_IMAGE_RAYS)
                    ),
                ));
                ok = false;
            }
        }
        let default_detector = match x.kind {
            ImagerKindSpec::StereoXray => sch::DEFAULT_STEREO_DETECTOR_M,
            ImagerKindSpec::CArm => sch::DEFAULT_CARM_DETECTOR_M,
        };
        let detector_size_m = x.detector_size_m.unwrap_or(default_detector);
        ok &= c.positive_max(xp.key("detector_size_m"), detector_size_m, 10.0, "m");
        // Both kinds image (or localise in) the patient.
        if patient.is_none() {
            // The patient's own problems are reported; what follows from them is not.
            if !(file.patient.is_some() || file.patient_rejected) {
                c.problems.push(Problem::missing(
                    xp.clone(),
                    "an imager images the patient: the scene needs a [patient]",
                ));
            }
            rejected.push(x.id.clone());
            continue;
        }
        let kind = match x.kind {
            ImagerKindSpec::StereoXray => {
                stereo_imager(c, &xp, x, detector_size_m, image, patient, &mut ok)
            }
            ImagerKindSpec::CArm => {
                carm_imager(c, &xp, x, detector_size_m, image, robots, rejected, &mut ok)
            }
        };
        let Some(kind) = kind.filter(|_| ok) else {
            rejected.push(x.id.clone());
            continue;
        };
        out.push(SensorModel {
            id: x.id.clone(),
            schedule: Schedule::new(1.0 / period_s, physics_hz),
            on_request: x.on_request,
            latency_ticks: ticks_at(x.latency_ms * 1e-3, physics_hz),
            dropout: None,
            kind,
        });
    }
    out
}

/// An imager's `image` table, checked.
fn image_spec(
    c: &mut Checker,
    at: &KeyPath,
    img: &crate::scene::schema::ImageSection,
) -> Option<crate::sensors::xray_image::ImageSpec> {
    let mut ok = true;
    if !(1..=MAX_IMAGE_PX).contains(&img.size_px) {
        c.problems.push(Problem::num(
            at.key("size_px"),
            img.size_px as f64,
            format!("must be from 1 to {MAX_IMAGE_PX} pixels"),
        ));
        ok = false;
    }
    ok &= c.non_negative_max(
        at.key("photons_per_px"),
        img.photons_per_px,
        crate::imaging::exposure::MAX_PHOTONS_PER_PX,
        "photons",
    );
    ok &= c.non_negative_max(at.key("blur_px"), img.blur_px, 100.0, "px");
    ok &= c.positive_max(
        at.key("mu_water_per_mm"),
        img.mu_water_per_mm,
        10.0,
        "per mm",
    );
    ok.then_some(crate::sensors::xray_image::ImageSpec {
        size_px: img.size_px,
        photons_per_px: img.photons_per_px,
        blur_px: img.blur_px,
        mu_water_per_mm: img.mu_water_per_mm,
    })
}

/// A `stereo_xray` imager's pairs, fiducials and 4D CT.
fn stereo_imager(
    c: &mut Checker,
    xp: &KeyPath,
    x: &crate::scene::schema::ImagerSection,
    detector_size_m: f64,
    image: Option<crate::sensors::xray_image::ImageSpec>,
    patient: Option<&PatientModel>,
    ok: &mut bool,
) -> Option<SensorKind> {
    use crate::scene::schema as sch;
    let Some(isocenter) = x.isocenter_m else {
        c.problems.push(Problem::missing(
            xp.key("isocenter_m"),
            "a stereo_xray imager needs the point its beams cross: isocenter_m = [x, y, z]",
        ));
        *ok = false;
        return None;
    };
    *ok &= c.within(xp.key("isocenter_m"), &isocenter, bounds::MAX_LENGTH_M, "m");
    let source_distance_m = x
        .source_distance_m
        .unwrap_or(sch::DEFAULT_SOURCE_DISTANCE_M);
    let detector_distance_m = x
        .detector_distance_m
        .unwrap_or(sch::DEFAULT_DETECTOR_DISTANCE_M);
    let beam_angle_deg = x.beam_angle_deg.unwrap_or(sch::DEFAULT_BEAM_ANGLE_DEG);
    let noise_mm = x.noise_mm.unwrap_or(sch::DEFAULT_XRAY_NOISE_MM);
    *ok &= c.positive_max(xp.key("source_distance_m"), source_distance_m, 100.0, "m");
    *ok &= c.positive_max(
        xp.key("detector_distance_m"),
        detector_distance_m,
        100.0,
        "m",
    );
    let angle_ok = c.non_negative_max(xp.key("beam_angle_deg"), beam_angle_deg, 80.0, "deg");
    *ok &= angle_ok;
    *ok &= c.non_negative_max(xp.key("noise_mm"), noise_mm, 100.0, "mm");
    if angle_ok && beam_angle_deg < 5.0 {
        c.problems.push(Problem::num(
            xp.key("beam_angle_deg"),
            beam_angle_deg,
            "must be at least 5°: two nearly parallel beams cannot triangulate",
        ));
        *ok = false;
    }
    let p = patient?;
    let fiducials: Vec<usize> = if x.four_d_ct.is_none() {
        p.of_role(Role::Fiducial).collect()
    } else {
        Vec::new()
    };
    let four_d_ct = match &x.four_d_ct {
        Some(spec) => {
            let ct = four_d_ct(c, &xp.key("four_d_ct"), spec, p);
            *ok &= ct.is_some();
            ct
        }
        None => None,
    };
    Some(SensorKind::Xray(Box::new(StereoXray {
        pairs: StereoXray::pairs_about(
            Point3::from(isocenter),
            beam_angle_deg.to_radians(),
            source_distance_m,
            detector_distance_m,
            detector_size_m,
        ),
        noise_m: noise_mm * 1e-3,
        fiducials,
        four_d_ct,
        image,
    })))
}

/// A `c_arm` imager: the C-arm robot it rides on and its source–detector distance.
#[allow(clippy::too_many_arguments)]
fn carm_imager(
    c: &mut Checker,
    xp: &KeyPath,
    x: &crate::scene::schema::ImagerSection,
    detector_size_m: f64,
    image: Option<crate::sensors::xray_image::ImageSpec>,
    robots: &[RobotModel],
    rejected: &[String],
    ok: &mut bool,
) -> Option<SensorKind> {
    use crate::sim::urdf::AnalyticKind;
    let sid_m = x.sid_m.unwrap_or(crate::scene::schema::DEFAULT_CARM_SID_M);
    *ok &= c.positive_max(xp.key("sid_m"), sid_m, 100.0, "m");
    let carms: Vec<&str> = robots
        .iter()
        .filter(|r| {
            matches!(
                r.description.analytic.map(|a| a.kind),
                Some(AnalyticKind::CArm(_))
            )
        })
        .map(|r| r.id.as_str())
        .collect();
    let listed = if carms.is_empty() {
        "none".to_string()
    } else {
        carms.join(", ")
    };
    let Some(name) = &x.robot else {
        c.problems.push(Problem::missing(
            xp.key("robot"),
            format!("a c_arm imager rides on a C-arm robot: name it (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    };
    if rejected.iter().any(|r| r == name) {
        *ok = false;
        return None;
    }
    let Some(k) = robots.iter().position(|r| &r.id == name) else {
        c.problems.push(Problem::at(
            xp.key("robot"),
            format!("\"{name}\""),
            format!("is not a robot of this scene (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    };
    if !carms.contains(&name.as_str()) {
        c.problems.push(Problem::at(
            xp.key("robot"),
            format!("\"{name}\""),
            format!("is not a C-arm: its URDF declares no C-arm model (C-arms: {listed})"),
        ));
        *ok = false;
        return None;
    }
    Some(SensorKind::CArm(Box::new(
        crate::sensors::carm::CArmImager {
            robot: RobotId::from_index(k),
            sid_m,
            detector_m: detector_size_m,
            image: image?,
        },
    )))
}

/// An imager's `four_d_ct`: the cycle imaged (by default the generated breathing's second
/// cycle, its period and pause) in K phases.
fn four_d_ct(
    c: &mut Checker,
    at: &KeyPath,
    spec: &FourDctSection,
    patient: &PatientModel,
) -> Option<FourDct> {
    let mut ok = true;
    if !(2..=100).contains(&spec.phases) {
        c.problems.push(Problem::num(
            at.key("phases"),
            spec.phases as f64,
            "must be from 2 to 100",
        ));
        ok = false;
    }
    if let Some(v) = spec.start_s {
        ok &= c.non_negative_max(at.key("start_s"), v, bounds::MAX_TIME_S, "s");
    }
    if let Some(v) = spec.period_s {
        ok &= c.positive_max(at.key("period_s"), v, 60.0, "s");
    }
    let generated = match &patient.driver {
        Driver::Generator(b) => match b.cycles() {
            [] => Some((0.0, b.params().period_s)),
            cycles => {
                let k = cycles.get(1).unwrap_or(&cycles[0]);
                Some((k.start_s, k.period_s + k.pause_s))
            }
        },
        _ => None,
    };
    let (start_s, period_s) = match (spec.start_s, spec.period_s, generated) {
        (Some(s), Some(p), _) => (s, p),
        (s, p, Some((gs, gp))) => (s.unwrap_or(gs), p.unwrap_or(gp)),
        (s, _, None) => {
            c.problems.push(Problem::missing(
                at.key(if s.is_none() { "start_s" } else { "period_s" }),
                "the patient's breathing is a trace or a hold, not generated: give the cycle the 4D CT images (start_s and period_s)",
            ));
            return None;
        }
    };
    if let Driver::Generator(b) = &patient.driver
        && let Some(last) = b.cycles().last()
    {
        let end = last.start_s + last.period_s + last.pause_s;
        if ok && start_s + period_s > end {
            c.problems.push(Problem::num(
                at.key("start_s"),
                start_s,
                format!(
                    "with period_s = {} lies beyond the generated breathing, which ends at {} s",
                    fmt_num(period_s),
                    fmt_num(end)
                ),
            ));
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    match FourDct::acquire(patient, start_s, period_s, spec.phases) {
        Ok(ct) => Some(ct),
        Err(why) => {
            c.problems.push(Problem::missing(at.clone(), why));
            None
        }
    }
}
