//! Semantic checks of a parsed scene and its compilation into a [`Model`].

use std::path::Path;
use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, Unit, Vector3};
use rand::RngExt;

use super::check::{AssetLog, Checker, compile_shape};
use crate::assets::{Base, Source};
use crate::bounds::{self, fmt_num, fmt_nums};
use crate::clock::Schedule;
use crate::control::cartesian::PathTarget;
use crate::ids::RobotId;
use crate::kinematics::{CubicTrajectory, JointKind, Knot};
use crate::math::fnv1a64;
use crate::model::{
    Aim, AimPlan, BodyKind, BodyModel, BodyMotion, CartesianPlan, Expectation, JointPlan, Model,
    RobotModel, SettleCheck, TaskKind, TaskModel,
};
use crate::rng::rng_for;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::*;
use crate::sensors::SensorModel;
use crate::sim::SimParams;
use crate::sim::servo::ServoModel;
use crate::sim::urdf::RobotDescription;

/// Control rate when the scene gives none (Hz), capped at the physics rate.
pub const DEFAULT_CONTROL_HZ: f64 = 250.0;

fn check_joint_values(
    c: &mut Checker,
    p: &KeyPath,
    desc: &RobotDescription,
    written: &[f64],
    robot_id: &str,
) -> Option<Vec<f64>> {
    if written.len() != desc.dof() {
        c.problems.push(Problem::at(
            p.clone(),
            fmt_nums(written),
            format!(
                "robot `{robot_id}` has {} joints, {} values given",
                desc.dof(),
                written.len()
            ),
        ));
        return None;
    }
    if !c.within(
        p.clone(),
        written,
        bounds::MAX_ANGLE_DEG,
        "deg (m for prismatic joints)",
    ) {
        return None;
    }
    let q = desc.q_from_scene_units(written);
    let mut ok = true;
    for (i, ((qi, lim), j)) in q
        .iter()
        .zip(&desc.limits)
        .zip(desc.tree.moving_joints())
        .enumerate()
    {
        if *qi < lim.lower - 1e-12 || *qi > lim.upper + 1e-12 {
            let (lo, hi, unit) = if j.kind == JointKind::Prismatic {
                (lim.lower, lim.upper, "m")
            } else {
                (lim.lower.to_degrees(), lim.upper.to_degrees(), "deg")
            };
            c.problems.push(Problem::num(
                p.index(i),
                written[i],
                format!(
                    "outside the limits of joint `{}` in {}: [{lo:.3}, {hi:.3}] {unit}",
                    j.name,
                    desc.file.display()
                ),
            ));
            ok = false;
        }
    }
    ok.then_some(q)
}

/// Compiles a parsed scene into the model, one function per section sharing the
/// validators of [`Checker`]: `[scene]` timing, robots, bodies, the patient, control tasks,
/// sensors (encoders, trackers, imagers), tools and expectations. Every problem of every
/// section is collected; what depends on a rejected entry is not reported again.
pub(super) fn compile(
    file: &Parsed,
    scene_path: &Path,
    base: &Base,
    effective: &str,
) -> Result<Model, Vec<Problem>> {
    let mut c = Checker::default();
    let s = &file.scene;
    // Ids of robots and bodies that were rejected, and robots whose task was: expectations
    // and controller entries that refer to them are not reported again.
    let mut rejected: Vec<String> = file.rejected_ids.clone();
    let timing = scene_timing(&mut c, s);
    let Timing {
        hz_ok,
        dur_ok,
        n_ticks,
        ..
    } = timing;

    let mut assets = AssetLog {
        hash: effective.as_bytes().to_vec(),
        files: vec![scene_path.to_path_buf()],
    };
    let mut ids = Vec::new();
    let mut robots = compile_robots(
        &mut c,
        file,
        base,
        &timing,
        &mut ids,
        &mut rejected,
        &mut assets,
    );
    let mut bodies = compile_bodies(&mut c, file, base, &mut assets, &mut ids, &mut rejected);
    let patient = super::compile_room::compile_patient(
        &mut c,
        file,
        base,
        s.seed,
        if dur_ok { s.duration_s } else { 0.0 },
        &mut bodies,
        &mut ids,
        &mut assets,
    );
    if file.patient_rejected || (file.patient.is_some() && patient.is_none()) {
        rejected.push("patient".into());
    }

    let mut tasks = compile_tasks(&mut c, file, &timing, &mut robots, &bodies, &mut rejected);
    let sensors = encoder_sensors(&robots, s.physics_hz, hz_ok);
    let mut robots: Vec<RobotModel> = robots.into_iter().map(|(_, r)| r).collect();
    let first_hand_source = 1 + usize::from(patient.is_some());
    let (hands, mut input_channels) = super::hand::compile_hands(
        &mut c,
        file,
        s.seed,
        if dur_ok { s.duration_s } else { 0.0 },
        &mut robots,
        &bodies,
        first_hand_source,
        &mut ids,
        &mut rejected,
    );
    resolve_targets(
        &mut c,
        file,
        &mut tasks,
        &robots,
        &mut input_channels,
        &mut ids,
    );
    let tools =
        super::compile_room::compile_tools(&mut c, file, &robots, &bodies, &mut ids, &mut rejected);
    let mut sensors = sensors;
    sensors.extend(super::sensor::optical::compile_trackers(
        &mut c,
        file,
        s.physics_hz,
        patient.as_ref(),
        &tools,
        &mut ids,
        &mut rejected,
    ));
    sensors.extend(super::sensor::magnetic::compile_magnetic(
        &mut c,
        file,
        s.physics_hz,
        &tools,
        &bodies,
        &mut ids,
        &mut rejected,
    ));
    sensors.extend(super::sensor::stereotaxy::frame_contacts(
        &bodies,
        s.physics_hz,
    ));
    sensors.extend(super::sensor::force::compile_force_sensors(
        &mut c,
        file,
        s.physics_hz,
        s.gravity_z_mps2,
        &robots,
        &mut ids,
        &mut rejected,
    ));
    sensors.extend(super::sensor::imager::compile_imagers(
        &mut c,
        file,
        s.physics_hz,
        s.duration_s,
        patient.as_ref(),
        &robots,
        &bodies,
        &mut ids,
        &mut rejected,
    ));
    super::wall::resolve(
        &mut c,
        file,
        &mut tasks,
        &robots,
        &bodies,
        &tools,
        &sensors,
        base,
        &mut assets,
        if hz_ok { s.physics_hz } else { 1.0 },
        &mut rejected,
    );
    super::replication::resolve(
        &mut c,
        file,
        &mut tasks,
        &robots,
        &sensors,
        &input_channels,
        s.gravity_z_mps2,
        &mut rejected,
    );
    let robot_ids: Vec<&str> = robots.iter().map(|r| r.id.as_str()).collect();
    let inputs_rejected = rejected.clone();
    let inputs = super::stack::StackInputs {
        sensors: &sensors,
        tools: &tools,
        robot_ids: &robot_ids,
        robots: &robots,
        patient: patient.as_ref(),
        physics_hz: if hz_ok { s.physics_hz } else { 1.0 },
        rejected: &inputs_rejected,
    };
    let mut calibrations =
        super::calibration::compile_calibrations(&mut c, file, &inputs, &mut ids, &mut rejected);
    let digitisers = super::digitise::compile_digitisers(
        &mut c,
        file,
        &inputs,
        &mut bodies,
        &mut calibrations,
        &mut ids,
        &mut rejected,
    );
    let stacks_rejected = super::stack::compile_stacks(
        &mut c,
        file,
        &mut tasks,
        &inputs,
        &super::stack::Navigation {
            digitisers: &digitisers,
            bodies: &bodies,
            stages: &calibrations,
            rejected: &rejected,
        },
    );
    rejected.extend(stacks_rejected);
    let plan = super::plan::compile_plan(
        &mut c,
        file.plan.as_ref(),
        &robots,
        patient.as_ref(),
        &rejected,
    );
    let mut sources = vec![crate::sources::SourceKind::Scripted];
    if patient.is_some() {
        sources.push(crate::sources::SourceKind::Patient);
    }
    sources.extend((0..hands.len()).map(crate::sources::SourceKind::Hand));
    let mut model = Model {
        name: s.name.clone(),
        file: scene_path.to_path_buf(),
        scene_hash: fnv1a64(&assets.hash),
        inputs: assets.files,
        seed: s.seed,
        sim: SimParams {
            physics_hz: s.physics_hz,
            gravity_z_mps2: s.gravity_z_mps2,
            length_unit_m: s.length_unit_m,
        },
        duration_s: s.duration_s,
        n_ticks,
        record_hz: s.record_hz,
        floor: s.floor,
        robots,
        bodies,
        tasks,
        sensors,
        sources,
        hands,
        input_channels,
        patient,
        tools,
        stages: calibrations,
        expectations: Vec::new(),
        effective_toml: effective.to_string(),
        plan,
    };

    rejected.append(&mut c.rejected_ids);
    model.expectations = check_expectations(&mut c, file, &model, &rejected);

    if c.problems.is_empty() {
        Ok(model)
    } else {
        Err(c.problems)
    }
}

/// `[scene]`'s timing, checked: physics rate, duration as whole steps, record rate.
#[derive(Clone, Copy, Debug)]
struct Timing {
    hz_ok: bool,
    dur_ok: bool,
    ticks_ok: bool,
    n_ticks: u64,
    dt: f64,
}

/// Checks `[scene]` (name, rates, duration, gravity).
fn scene_timing(c: &mut Checker, s: &SceneSection) -> Timing {
    let sp = KeyPath::root().key("scene");
    if s.name.trim().is_empty() {
        c.problems
            .push(Problem::at(sp.key("name"), "\"\"", "must not be empty"));
    }
    let hz_ok = c.positive_max(
        sp.key("physics_hz"),
        s.physics_hz,
        bounds::MAX_PHYSICS_HZ,
        "Hz",
    );
    let dur_ok = c.positive_max(sp.key("duration_s"), s.duration_s, bounds::MAX_TIME_S, "s");
    c.positive(sp.key("record_hz"), s.record_hz);
    c.positive_max(sp.key("length_unit_m"), s.length_unit_m, 100.0, "m");
    c.within(
        sp.key("gravity_z_mps2"),
        &[s.gravity_z_mps2],
        bounds::MAX_GRAVITY_MPS2,
        "m/s²",
    );
    let mut n_ticks = 0;
    let mut ticks_ok = false;
    if hz_ok && dur_ok {
        let steps = s.duration_s * s.physics_hz;
        if steps < 0.5 {
            c.problems.push(Problem::num(
                sp.key("duration_s"),
                s.duration_s,
                format!(
                    "is shorter than one physics step ({} s at physics_hz = {})",
                    fmt_num(1.0 / s.physics_hz),
                    fmt_num(s.physics_hz)
                ),
            ));
        } else if steps > bounds::MAX_TICKS as f64 {
            c.problems.push(Problem::num(
                sp.key("duration_s"),
                s.duration_s,
                format!(
                    "asks for {} physics steps at physics_hz = {}; a run may take at most {} (hours of computing)",
                    fmt_num(steps.round()),
                    fmt_num(s.physics_hz),
                    fmt_num(bounds::MAX_TICKS as f64)
                ),
            ));
        } else if (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
            c.problems.push(Problem::num(
                sp.key("duration_s"),
                s.duration_s,
                format!(
                    "is not a whole number of physics steps (duration_s × physics_hz = {}); use a multiple of {} s",
                    fmt_num(steps),
                    fmt_num(1.0 / s.physics_hz)
                ),
            ));
        } else {
            // Checked above to be a whole number of steps, so this is that number exactly.
            n_ticks = steps.round() as u64;
            ticks_ok = true;
        }
    }
    if hz_ok && s.record_hz > s.physics_hz {
        c.problems.push(Problem::num(
            sp.key("record_hz"),
            s.record_hz,
            format!("exceeds physics_hz = {}", fmt_num(s.physics_hz)),
        ));
    }
    let dt = 1.0 / s.physics_hz;
    Timing {
        hz_ok,
        dur_ok,
        ticks_ok,
        n_ticks,
        dt,
    }
}

/// `[[robot]]` entries: URDF, base, initial joints, servo (with their scene index).
fn compile_robots(
    c: &mut Checker,
    file: &Parsed,
    base: &Base,
    timing: &Timing,
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
    assets: &mut AssetLog,
) -> Vec<(usize, RobotModel)> {
    let root = KeyPath::root();
    let s = &file.scene;
    let Timing {
        hz_ok,
        ticks_ok,
        dt,
        ..
    } = *timing;
    let mut robots = Vec::new();
    for (i, r) in &file.robot {
        let i = *i;
        let rp = root.key("robot").index(i);
        c.id(rp.key("id"), &r.id, ids);
        let desc = match base.resolve_robot(&r.urdf) {
            Err(m) => {
                c.problems
                    .push(Problem::at(rp.key("urdf"), format!("\"{}\"", r.urdf), m));
                None
            }
            Ok(Source::File(p)) if !p.exists() => {
                c.problems.push(Problem::at(
                    rp.key("urdf"),
                    format!("\"{}\"", r.urdf),
                    format!(
                        "file not found: {} (paths are relative to the scene file; shipped robots are `shipped:lbr7`, `shipped:elbow6`, `shipped:carm`)",
                        p.display()
                    ),
                ));
                None
            }
            Ok(source) => match RobotDescription::from_source(&source) {
                Ok(d) => {
                    if let Ok(text) = source.read(crate::assets::MAX_URDF_BYTES) {
                        assets.add(&source, &text);
                    }
                    Some(Arc::new(d))
                }
                Err(e) => {
                    c.problems.push(Problem::at(
                        rp.key("urdf"),
                        format!("\"{}\"", r.urdf),
                        format!("bad URDF: {}", e.message),
                    ));
                    None
                }
            },
        };
        let world_from_base = c.pose(rp.key("base"), &r.base);
        let flange_from_tool = c.pose(rp.key("tool"), &r.tool);
        let instrument = r.instrument.as_ref().and_then(|i| {
            let ip = rp.key("instrument");
            let shape = compile_shape(c, &ip.key("shape"), &i.shape);
            let flange_from_instrument = c.pose(ip.key("pose"), &i.pose);
            Some(crate::room::robot::Instrument {
                shape: shape?,
                flange_from_instrument,
                tissue: i.radiopaque.tissue(),
            })
        });
        let effector = r.effector.and_then(|e| {
            use crate::scene::schema::EffectorSpec;
            let ep = rp.key("effector");
            match e {
                EffectorSpec::BurRadiusMm(v) => c
                    .positive_max(ep.key("bur_radius_mm"), v, 100.0, "mm")
                    .then_some(crate::room::robot::Effector::Bur { radius_m: v * 1e-3 }),
                EffectorSpec::ProbeRadiusMm(v) => c
                    .positive_max(ep.key("probe_radius_mm"), v, 100.0, "mm")
                    .then_some(crate::room::robot::Effector::Probe { radius_m: v * 1e-3 }),
            }
        });
        let bw_ok = c.positive(rp.key("servo").key("bandwidth_hz"), r.servo.bandwidth_hz);
        let lat_ok = c.non_negative(rp.key("servo").key("latency_ms"), r.servo.latency_ms);
        if lat_ok && ticks_ok && r.servo.latency_ms * 1e-3 >= s.duration_s {
            // A latency of 1e20 ms saturated to u64::MAX ticks and then acted as none.
            c.problems.push(Problem::num(
                rp.key("servo").key("latency_ms"),
                r.servo.latency_ms,
                format!(
                    "is not shorter than the run (duration_s = {}): no command would ever reach the arm",
                    fmt_num(s.duration_s)
                ),
            ));
        }
        if bw_ok && hz_ok && r.servo.bandwidth_hz * std::f64::consts::TAU * dt >= 1.0 {
            c.problems.push(Problem::num(
                rp.key("servo").key("bandwidth_hz"),
                r.servo.bandwidth_hz,
                format!(
                    "is too high for physics_hz = {}: the discrete lag needs bandwidth_hz < physics_hz / 2π = {:.1}",
                    fmt_num(s.physics_hz),
                    s.physics_hz / std::f64::consts::TAU
                ),
            ));
        }
        let Some(desc) = desc else {
            rejected.push(r.id.clone());
            continue;
        };
        let initial_q = match &r.initial_q_deg {
            Some(v) => check_joint_values(c, &rp.key("initial_q_deg"), &desc, v, &r.id),
            None => {
                let zero = vec![0.0; desc.dof()];
                check_joint_values(c, &rp.key("initial_q_deg"), &desc, &zero, &r.id)
            }
        };
        let Some(initial_q) = initial_q else {
            rejected.push(r.id.clone());
            continue;
        };
        let latency_ticks = if r.servo.latency_ms > 0.0 && hz_ok {
            crate::clock::ticks_at(r.servo.latency_ms * 1e-3, s.physics_hz)
        } else {
            0
        };
        robots.push((
            i,
            RobotModel {
                id: r.id.clone(),
                world_from_base,
                initial_q,
                servo: ServoModel {
                    limits: desc.limits.clone(),
                    omega_rad_s: std::f64::consts::TAU * r.servo.bandwidth_hz,
                    latency_ticks,
                    // Filled in once the controller's period is known.
                    interpolation_ticks: 1,
                    dt_s: dt,
                },
                description: desc,
                flange_from_tool,
                instrument,
                effector,
                // Set by the hand that holds it.
                guided_by: None,
            },
        ));
    }

    robots
}

/// `[[body]]` entries.
fn compile_bodies(
    c: &mut Checker,
    file: &Parsed,
    base: &Base,
    assets: &mut AssetLog,
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<BodyModel> {
    let root = KeyPath::root();
    let mut bodies = Vec::new();
    for (i, b) in &file.body {
        let bp = root.key("body").index(*i);
        c.id(bp.key("id"), &b.id, ids);
        let world_from_body = c.pose(bp.key("pose"), &b.pose);
        c.non_negative_max(bp.key("friction"), b.friction, bounds::MAX_FRICTION, "");
        let shape = compile_shape(c, &bp.key("shape"), &b.shape);
        let kind = match b.kind {
            BodyKindSpec::Dynamic => match b.mass_kg {
                Some(m) if (bounds::MASS_RANGE_KG.0..=bounds::MASS_RANGE_KG.1).contains(&m) => {
                    Some(BodyKind::Dynamic { mass_kg: m })
                }
                Some(m) => {
                    c.problems.push(Problem::num(
                        bp.key("mass_kg"),
                        m,
                        format!(
                            "must be a mass between {} and {} kg",
                            fmt_num(bounds::MASS_RANGE_KG.0),
                            fmt_num(bounds::MASS_RANGE_KG.1)
                        ),
                    ));
                    None
                }
                None => {
                    c.problems.push(Problem::missing(
                        bp.key("mass_kg"),
                        "a dynamic body needs mass_kg",
                    ));
                    None
                }
            },
            _ if b.mass_kg.is_some() => {
                c.problems.push(Problem::num(
                    bp.key("mass_kg"),
                    b.mass_kg.unwrap_or_default(),
                    "only dynamic bodies have a mass (set kind = \"dynamic\" or remove mass_kg)",
                ));
                None
            }
            BodyKindSpec::Static => Some(BodyKind::Static),
            BodyKindSpec::Kinematic => Some(BodyKind::Kinematic(BodyMotion::Still)),
        };
        if b.motion.is_some() && b.kind != BodyKindSpec::Kinematic {
            c.problems.push(Problem::missing(
                bp.key("motion"),
                "only kinematic bodies have a scripted motion",
            ));
        }
        let kind = match (kind, &b.motion) {
            (Some(BodyKind::Kinematic(_)), Some(m)) => compile_motion(
                c,
                &bp.key("motion"),
                m,
                &world_from_body,
                file.scene.seed,
                &b.id,
            )
            .map(BodyKind::Kinematic),
            (k, _) => k,
        };
        let metal_ok = b.metal.as_ref().is_none_or(|m| {
            let mp = bp.key("metal");
            c.non_negative_max(mp.key("bias_mm"), m.bias_mm, 1e3, "mm")
                & c.positive_max(mp.key("reach_mm"), m.reach_mm, 1e4, "mm")
        });
        let ct =
            b.ct.as_ref()
                .map(|ct| compile_body_ct(c, &bp.key("ct"), ct, base, assets));
        let ct_ok = !matches!(ct, Some(None));
        let ct = ct.flatten();
        if ct.is_some() && b.radiopaque.is_some() {
            c.problems.push(Problem::missing(
                bp.key("radiopaque"),
                "a body with a ct is imaged as its CT: remove radiopaque, or the ct",
            ));
        }
        let ct_ok = ct_ok && !(ct.is_some() && b.radiopaque.is_some());
        let mut start_from_planned = Isometry3::identity();
        let setup_ok = b.setup_error.as_ref().is_none_or(|e| {
            let sp = bp.key("setup_error");
            let ok = c.within(sp.key("xyz_mm"), &e.xyz_mm, 1e3, "mm")
                & c.within(sp.key("rpy_deg"), &e.rpy_deg, 90.0, "deg");
            start_from_planned = e.isometry();
            ok
        });
        let ct_ok = ct_ok && setup_ok;
        let stereotaxic_frame = b.stereotaxic_frame.as_ref().map(|f| {
            let fp = bp.key("stereotaxic_frame");
            let body_from_frame = c.pose(fp.key("pose"), &f.pose);
            let ok = c.positive_max(fp.key("rod_radius_mm"), f.rod_radius_mm, 10.0, "mm")
                & c.positive_max(
                    fp.key("contact_rate_hz"),
                    f.contact_rate_hz,
                    bounds::MAX_PHYSICS_HZ,
                    "Hz",
                )
                & c.non_negative_max(fp.key("contact_noise_mm"), f.contact_noise_mm, 100.0, "mm");
            ok.then(|| crate::room::frame::StereotaxicFrameModel {
                body_from_frame,
                localizers: crate::registration::nlocalizer::leksell_box().to_vec(),
                rod_radius_mm: f.rod_radius_mm,
                contact_rate_hz: f.contact_rate_hz,
                contact_noise_m: f.contact_noise_mm * 1e-3,
            })
        });
        let mut xray_spheres = Vec::new();
        let spheres_ok = b.xray_spheres.as_ref().is_none_or(|x| {
            let sp = bp.key("xray_spheres");
            let mut ok = c.positive_max(sp.key("radius_mm"), x.radius_mm, 50.0, "mm")
                & c.count_within(
                    sp.key("centres_mm"),
                    x.centres_mm.len(),
                    1..=64,
                    "places 1 to 64 spheres",
                );
            for (k, p) in x.centres_mm.iter().enumerate() {
                ok &= c.within(sp.key("centres_mm").index(k), &p.0, 1e3, "mm");
            }
            xray_spheres = x
                .centres_mm
                .iter()
                .map(|p| (nalgebra::Point3::from(p.0), x.radius_mm))
                .collect();
            ok
        });
        let stiffness = b.stiffness.and_then(|k| {
            let kp = bp.key("stiffness");
            let ok = c.positive_max(kp.key("n_per_mm"), k.n_per_mm, 1e6, "N/mm")
                & c.non_negative_max(
                    kp.key("damping_ns_per_mm"),
                    k.damping_ns_per_mm,
                    1e6,
                    "N·s/mm",
                );
            ok.then_some(crate::room::load::Stiffness {
                stiffness_n_per_m: k.n_per_mm * 1e3,
                damping_ns_per_m: k.damping_ns_per_mm * 1e3,
            })
        });
        let spheres_ok = spheres_ok && (b.stiffness.is_none() || stiffness.is_some());
        let removable = b.removable.as_ref().map(|r| {
            let rp = bp.key("removable");
            let mut ok = c.within(rp.key("centre_mm"), &r.centre_mm.0, 1e4, "mm")
                & c.positive_max(rp.key("spacing_mm"), r.spacing_mm, 10.0, "mm");
            for (k, h) in r.half_mm.0.iter().enumerate() {
                ok &= c.positive_max(rp.key("half_mm").index(k), *h, 1e3, "mm");
            }
            let solid = shape.as_ref().map(|s| s.solid_mm());
            match (ok, solid) {
                (true, Some(solid)) => {
                    let dims = r
                        .half_mm
                        .0
                        .map(|h| (2.0 * h / r.spacing_mm).round() as usize + 1);
                    let origin = nalgebra::Point3::from(
                        nalgebra::Vector3::from(r.centre_mm.0)
                            - nalgebra::Vector3::from(r.half_mm.0),
                    );
                    match crate::imaging::removal::BoneVoxels::new(
                        origin,
                        r.spacing_mm,
                        dims,
                        |p| solid.contains(&p.coords),
                    ) {
                        Ok(v) if v.bone_count() > 0 => Some(std::sync::Arc::new(v)),
                        Ok(_) => {
                            c.problems.push(Problem::missing(
                                rp.clone(),
                                "the box holds no bone: it must overlap the body's shape",
                            ));
                            None
                        }
                        Err(e) => {
                            c.problems.push(Problem::missing(rp.clone(), e.to_string()));
                            None
                        }
                    }
                }
                _ => None,
            }
        });
        let spheres_ok = spheres_ok && !matches!(removable, Some(None));
        let removable = removable.flatten();
        let ct_ok = ct_ok && spheres_ok && !matches!(stereotaxic_frame, Some(None));
        let stereotaxic_frame = stereotaxic_frame.flatten();
        if shape.is_none() || kind.is_none() || !metal_ok || !ct_ok {
            rejected.push(b.id.clone());
        }
        if let (Some(shape), Some(kind), true, true) = (shape, kind, metal_ok, ct_ok) {
            bodies.push(BodyModel {
                id: b.id.clone(),
                shape,
                world_from_body,
                kind,
                friction: b.friction,
                ct,
                radiopaque: b.radiopaque.map(|r| r.tissue()),
                start_from_planned,
                stereotaxic_frame,
                xray_spheres,
                stiffness,
                removable,
                metal: b.metal.as_ref().map(|m| crate::room::body::Metal {
                    strength_m: m.bias_mm * 1e-3,
                    reach_m: m.reach_mm * 1e-3,
                }),
            });
        }
    }

    bodies
}

/// The voxel sizes a body's CT may have (mm): finer would not fit the budget of a run, coarser
/// would not show the anatomy.
const CT_SPACING_MM: (f64, f64) = (0.5, 5.0);

/// The box a body's femur CT scans (mm): the thigh of [`crate::imaging::phantom::femur_parts`]
/// whole (x from −55 to 85, y from −200 to 80, z ±70 about the neck's top).
const FEMUR_THIGH_MM: [f64; 3] = [172.0, 404.0, 144.0];

/// `ct = { phantom, spacing_mm }` or `ct = { nifti }` of a `[[body]]`.
fn compile_body_ct(
    c: &mut Checker,
    at: &KeyPath,
    s: &crate::scene::schema::BodyCtSection,
    base: &Base,
    assets: &mut AssetLog,
) -> Option<crate::room::body::BodyCt> {
    use crate::imaging::phantom;
    let phantom = match (s.phantom, &s.nifti) {
        (Some(p), None) => p,
        (None, Some(written)) => {
            return super::nifti::nifti_ct(c, &at.key("nifti"), written, base, assets);
        }
        (Some(_), Some(_)) => {
            c.problems.push(Problem::missing(
                at.key("nifti"),
                "a CT is a phantom or a NIfTI volume: give phantom or nifti, not both",
            ));
            return None;
        }
        (None, None) => {
            c.problems.push(Problem::missing(
                at.key("phantom"),
                "a CT needs phantom = \"head\" | \"femur\", or nifti = \"<file>.nii.gz\" (your own CT)",
            ));
            return None;
        }
    };
    if !(s.spacing_mm >= CT_SPACING_MM.0 && s.spacing_mm <= CT_SPACING_MM.1) {
        c.problems.push(Problem::num(
            at.key("spacing_mm"),
            s.spacing_mm,
            format!(
                "must be a voxel size from {} to {} mm",
                fmt_num(CT_SPACING_MM.0),
                fmt_num(CT_SPACING_MM.1)
            ),
        ));
        return None;
    }
    let (name, parts, extent_mm) = match phantom {
        crate::scene::schema::PhantomSpec::Head => {
            ("head", phantom::head_parts(), phantom::HEAD_EXTENT_MM)
        }
        // The whole thigh the parts model, not the femur's box alone: x-rays of the leg see
        // all of it, and DRRs of a CT cut short of their field would miss the rest.
        crate::scene::schema::PhantomSpec::Femur => {
            ("femur", phantom::femur_parts(), FEMUR_THIGH_MM)
        }
    };
    Some(crate::room::body::BodyCt {
        phantom: name.to_string(),
        parts,
        volume: None,
        extent_mm,
        spacing_mm: s.spacing_mm,
    })
}

/// `[[task]]`: one task per entry, naming its device, and a hold task for every robot
/// without one; each device's servo interpolates over its task's control period. One
/// executor per device (the corrector stack of style.md §6 comes with the first correctors).
fn compile_tasks(
    c: &mut Checker,
    file: &Parsed,
    timing: &Timing,
    robots: &mut [(usize, RobotModel)],
    bodies: &[BodyModel],
    rejected: &mut Vec<String>,
) -> Vec<TaskModel> {
    let root = KeyPath::root();
    let s = &file.scene;
    let Timing {
        hz_ok, ticks_ok, ..
    } = *timing;
    let physics_hz = if hz_ok { s.physics_hz } else { 1.0 };
    let default_rate = if hz_ok {
        DEFAULT_CONTROL_HZ.min(s.physics_hz)
    } else {
        DEFAULT_CONTROL_HZ
    };
    let mut slots: Vec<Option<(TaskKind, f64)>> = vec![None; robots.len()];
    let mut claimed: Vec<&str> = Vec::new();
    for (i, entry, _) in &file.task {
        let tp = root.key("task").index(*i);
        let device = entry.device();
        let rate_hz = entry.rate_hz().unwrap_or(default_rate);
        let mut rate_ok = c.positive(tp.key("rate_hz"), rate_hz);
        if rate_ok && hz_ok && rate_hz > s.physics_hz {
            c.problems.push(Problem::num(
                tp.key("rate_hz"),
                rate_hz,
                format!("exceeds physics_hz = {}", fmt_num(s.physics_hz)),
            ));
            rate_ok = false;
        }
        if rate_ok && ticks_ok && rate_hz * s.duration_s < 1.0 {
            // The control period is also the servo's interpolation period: longer than the
            // run, every set-point would be spread over more ticks than there are.
            c.problems.push(Problem::num(
                tp.key("rate_hz"),
                rate_hz,
                format!(
                    "gives a control period longer than the run (duration_s = {}); use at least {} Hz",
                    fmt_num(s.duration_s),
                    fmt_num(1.0 / s.duration_s)
                ),
            ));
            rate_ok = false;
        }
        let Some(scene_index) = file
            .robot
            .iter()
            .find(|(_, r)| r.id == device)
            .map(|(i, _)| *i)
        else {
            if rejected.iter().any(|r| r == device) {
                // That robot was rejected already; its task is not checked.
                continue;
            }
            let known: Vec<&str> = file.robot.iter().map(|(_, r)| r.id.as_str()).collect();
            c.problems.push(Problem::at(
                tp.key("device"),
                format!("\"{device}\""),
                format!(
                    "no robot has this id (robots: {})",
                    if known.is_empty() {
                        "none".into()
                    } else {
                        known.join(", ")
                    }
                ),
            ));
            continue;
        };
        if claimed.contains(&device) {
            c.problems.push(Problem::at(
                tp.key("device"),
                format!("\"{device}\""),
                "this robot already has a task: one executor per device",
            ));
            continue;
        }
        claimed.push(device);
        let Some(slot) = robots.iter().position(|(i, _)| *i == scene_index) else {
            rejected.push(device.to_string());
            continue;
        };
        let robot = &robots[slot].1;
        let task = match entry {
            TaskSection::Joint(t) => {
                compile_plan(c, &tp, t, robot, s.duration_s).map(TaskKind::Joint)
            }
            TaskSection::Path(p) => {
                compile_path(c, &tp, p, robot, bodies, &file.scanners(), rejected)
                    .map(TaskKind::Cartesian)
            }
            TaskSection::Aim(a) => compile_aim(c, &tp, a, robot).map(TaskKind::Aim),
            TaskSection::Wall(_) => Some(TaskKind::VirtualWall(Box::new(
                super::wall::placeholder(1.0 / rate_hz),
            ))),
            TaskSection::Console(_) => Some(TaskKind::Console(Box::new(
                super::replication::console_placeholder(),
            ))),
            TaskSection::Replication(_) => Some(TaskKind::Replication(Box::new(
                super::replication::replication_placeholder(1.0 / rate_hz),
            ))),
        };
        match task {
            Some(t) if rate_ok => slots[slot] = Some((t, rate_hz)),
            _ => rejected.push(device.to_string()),
        }
    }
    // Every robot gets a task: its own, or holding still at its initial joints.
    robots
        .iter_mut()
        .zip(slots)
        .enumerate()
        .map(|(i, ((_, r), slot))| {
            let (kind, rate_hz) = slot.unwrap_or_else(|| {
                (
                    TaskKind::Joint(hold_plan(&r.initial_q, s.duration_s)),
                    default_rate,
                )
            });
            r.servo.interpolation_ticks = if hz_ok {
                crate::clock::ticks_at(1.0 / rate_hz, s.physics_hz).max(1)
            } else {
                1
            };
            let name = kind.name();
            TaskModel {
                id: format!("{}.{name}", r.id),
                device: RobotId::from_index(i),
                rate_hz,
                schedule: Schedule::new(rate_hz, physics_hz),
                kind,
                correctors: Vec::new(),
                safety: Vec::new(),
            }
        })
        .collect()
}

/// Each device's joint encoders: read every tick, delivered in the same tick.
fn encoder_sensors(
    robots: &[(usize, RobotModel)],
    physics_hz: f64,
    hz_ok: bool,
) -> Vec<SensorModel> {
    let hz = if hz_ok { physics_hz } else { 1.0 };
    super::sensor::encoders(robots.iter().map(|(_, r)| r), hz)
}

/// `[[expect]]` entries, against the metric names of the probes `model` will run.
fn check_expectations(
    c: &mut Checker,
    file: &Parsed,
    model: &Model,
    rejected: &[String],
) -> Vec<Expectation> {
    let root = KeyPath::root();
    let mut out = Vec::new();
    // Expectations are checked against the metrics this model will produce, so a typo in
    // a metric name fails validation instead of failing the run.
    // A metric names its parts (`camera.probe.tip_error_rms_mm`): any rejected part makes
    // it a follow-on, as does a rejected prefix (a task `elbow.cartesian_path`).
    let of_rejected = |metric: &str| {
        metric
            .split('.')
            .any(|part| rejected.iter().any(|r| r == part))
            || rejected
                .iter()
                .any(|r| r.contains('.') && metric.starts_with(&format!("{r}.")))
    };
    let names = crate::output::probes::metric_names(model);
    // Hints come only from entries that were accepted.
    let hints: Vec<&str> = names
        .iter()
        .map(String::as_str)
        .filter(|n| !of_rejected(n))
        .collect();
    for (i, e) in &file.expect {
        let ep = root.key("expect").index(*i);
        if !of_rejected(&e.metric) && !names.iter().any(|n| n == &e.metric) {
            let message = match crate::text::closest(&e.metric, hints.iter().copied()) {
                Some(near) => format!("unknown metric; did you mean `{near}`?"),
                None => format!("unknown metric; this scene reports: {}", hints.join(", ")),
            };
            c.problems.push(Problem::at(
                ep.key("metric"),
                format!("\"{}\"", e.metric),
                message,
            ));
        }
        match (e.min, e.max) {
            (None, None) => c.problems.push(Problem::missing(
                ep.clone(),
                "an expectation needs min, max or both",
            )),
            (Some(lo), Some(hi)) if lo > hi => {
                c.problems.push(Problem::num(
                    ep.key("min"),
                    lo,
                    format!("is above max = {}", fmt_num(hi)),
                ));
            }
            _ => {}
        }
        if let Some(v) = e.min {
            c.finite(ep.key("min"), &[v]);
        }
        if let Some(v) = e.max {
            c.finite(ep.key("max"), &[v]);
        }
        out.push(Expectation {
            metric: e.metric.clone(),
            min: e.min,
            max: e.max,
        });
    }

    out
}

fn compile_motion(
    c: &mut Checker,
    p: &KeyPath,
    m: &MotionSpec,
    initial: &Isometry3<f64>,
    seed: u64,
    body_id: &str,
) -> Option<BodyMotion> {
    let before = c.problems.len();
    let delay_ok = c.time(p.key("jitter_start_s"), m.jitter_start_s);
    c.non_negative_max(p.key("jitter_m"), m.jitter_m, bounds::MAX_LENGTH_M, "m");
    c.within(
        p.key("phase_deg"),
        &[m.phase_deg],
        bounds::MAX_ANGLE_DEG,
        "deg",
    );
    let mut rng = rng_for(seed, &format!("bodies/{body_id}/motion"));
    let delay_s = if delay_ok && m.jitter_start_s > 0.0 {
        rng.random_range(0.0..=m.jitter_start_s)
    } else {
        0.0
    };
    let motion = match m.kind {
        MotionKindSpec::Sinusoid => {
            for (key, present) in [
                ("points", m.points.is_some()),
                ("about_m", m.about_m.is_some()),
                ("tilt_deg", m.tilt_deg.is_some()),
                ("twist_deg", m.twist_deg != 0.0),
            ] {
                if present {
                    c.problems
                        .push(Problem::missing(p.key(key), "is not used by a sinusoid"));
                }
            }
            let axis = match m.axis {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("axis"),
                        "a sinusoid needs axis = [x, y, z]",
                    ));
                    None
                }
                Some(a) => {
                    let u = crate::math::unit_direction(&Vector3::from(a)).map(Unit::new_unchecked);
                    if u.is_none() {
                        c.problems.push(Problem::at(
                            p.key("axis"),
                            fmt_nums(&a),
                            "must be a non-zero direction of finite numbers",
                        ));
                    }
                    u
                }
            };
            let amplitude_m = match m.amplitude_m {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("amplitude_m"),
                        "a sinusoid needs amplitude_m",
                    ));
                    None
                }
                Some(a) => c
                    .within(p.key("amplitude_m"), &[a], bounds::MAX_LENGTH_M, "m")
                    .then_some(a),
            };
            let period_s = match m.period_s {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("period_s"),
                        "a sinusoid needs period_s",
                    ));
                    None
                }
                Some(t) => c
                    .positive_max(p.key("period_s"), t, bounds::MAX_TIME_S, "s")
                    .then_some(t),
            };
            if m.jitter_m != 0.0 {
                c.problems.push(Problem::num(
                    p.key("jitter_m"),
                    m.jitter_m,
                    "applies to waypoints only",
                ));
            }
            let phase_rad = m.phase_deg.to_radians()
                - std::f64::consts::TAU * delay_s / period_s.unwrap_or(1.0);
            BodyMotion::Sinusoid {
                axis: axis?,
                amplitude_m: amplitude_m?,
                period_s: period_s?,
                phase_rad,
            }
        }
        MotionKindSpec::Waypoints => {
            for (key, present) in [
                ("axis", m.axis.is_some()),
                ("amplitude_m", m.amplitude_m.is_some()),
                ("period_s", m.period_s.is_some()),
                ("about_m", m.about_m.is_some()),
                ("tilt_deg", m.tilt_deg.is_some()),
                ("twist_deg", m.twist_deg != 0.0),
            ] {
                if present {
                    c.problems.push(Problem::missing(
                        p.key(key),
                        "is not used by a waypoint motion",
                    ));
                }
            }
            let Some(points) = &m.points else {
                c.problems.push(Problem::missing(
                    p.key("points"),
                    "a waypoint motion needs points = [{ t_s, xyz_m }, ..]",
                ));
                return None;
            };
            if points.is_empty() {
                c.problems.push(Problem::at(
                    p.key("points"),
                    "[]",
                    "needs at least one point",
                ));
            }
            let mut out = Vec::with_capacity(points.len());
            let jitter = if m.jitter_m > 0.0 && m.jitter_m <= bounds::MAX_LENGTH_M {
                m.jitter_m
            } else {
                0.0
            };
            for (i, pt) in points.iter().enumerate() {
                let pp = p.key("points").index(i);
                let t_ok = c.time(pp.key("t_s"), pt.t_s);
                if t_ok && i > 0 && !(pt.t_s > points[i - 1].t_s) {
                    c.problems.push(Problem::num(
                        pp.key("t_s"),
                        pt.t_s,
                        format!(
                            "must be after the previous point's t_s = {}",
                            fmt_num(points[i - 1].t_s)
                        ),
                    ));
                }
                let pose = c.pose(
                    pp.clone(),
                    &PoseSpec {
                        xyz_m: pt.xyz_m,
                        rpy_deg: pt.rpy_deg,
                    },
                );
                let offset = Vector3::new(
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                ) * jitter;
                out.push((pt.t_s + delay_s, Translation3::from(offset) * pose));
            }
            let _ = initial;
            BodyMotion::Waypoints { points: out }
        }
        MotionKindSpec::Pivot => {
            for (key, present) in [
                ("axis", m.axis.is_some()),
                ("amplitude_m", m.amplitude_m.is_some()),
                ("points", m.points.is_some()),
                ("jitter_m", m.jitter_m != 0.0),
                ("phase_deg", m.phase_deg != 0.0),
            ] {
                if present {
                    c.problems.push(Problem::missing(
                        p.key(key),
                        "is not used by a pivot motion",
                    ));
                }
            }
            let about = match m.about_m {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("about_m"),
                        "a pivot motion needs about_m = [x, y, z], the point it turns about",
                    ));
                    None
                }
                Some(a) => c
                    .within(p.key("about_m"), &a, bounds::MAX_LENGTH_M, "m")
                    .then(|| nalgebra::Point3::from(Vector3::from(a))),
            };
            let tilt = match m.tilt_deg {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("tilt_deg"),
                        "a pivot motion needs tilt_deg, its largest tilt",
                    ));
                    None
                }
                Some(t) => c
                    .positive_max(p.key("tilt_deg"), t, 80.0, "deg")
                    .then(|| t.to_radians()),
            };
            let twist_ok = c.within(p.key("twist_deg"), &[m.twist_deg], 180.0, "deg");
            let period_s = match m.period_s {
                None => {
                    c.problems.push(Problem::missing(
                        p.key("period_s"),
                        "a pivot motion needs period_s, the time of one swing round",
                    ));
                    None
                }
                Some(t) => c
                    .positive_max(p.key("period_s"), t, bounds::MAX_TIME_S, "s")
                    .then_some(t),
            };
            if !twist_ok {
                return None;
            }
            BodyMotion::Pivot {
                about: about?,
                tilt_rad: tilt?,
                twist_rad: m.twist_deg.to_radians(),
                period_s: period_s?,
                start_s: delay_s,
            }
        }
    };
    (c.problems.len() == before).then_some(motion)
}

fn hold_plan(q: &[f64], duration_s: f64) -> JointPlan {
    JointPlan {
        trajectory: CubicTrajectory::hold(q.to_vec()),
        settle_checks: vec![SettleCheck {
            label: "hold".into(),
            t_s: duration_s,
            q: q.to_vec(),
        }],
    }
}

fn compile_plan(
    c: &mut Checker,
    tp: &KeyPath,
    t: &JointTaskSection,
    robot: &RobotModel,
    duration_s: f64,
) -> Option<JointPlan> {
    let before = c.problems.len();
    if t.waypoints.is_empty() {
        c.problems.push(Problem::at(
            tp.key("waypoints"),
            "[]",
            "needs at least one waypoint",
        ));
        return None;
    }
    let desc = &robot.description;
    let mut knots = vec![Knot {
        t_s: 0.0,
        q: robot.initial_q.clone(),
        stop: true,
    }];
    let mut checks = Vec::new();
    let mut prev_end = 0.0;
    let n = t.waypoints.len();
    for (i, w) in t.waypoints.iter().enumerate() {
        let wp = tp.key("waypoints").index(i);
        let q = check_joint_values(c, &wp.key("q_deg"), desc, &w.q_deg, &robot.id);
        c.time(wp.key("hold_s"), w.hold_s);
        if !c.time(wp.key("t_s"), w.t_s) {
            continue;
        }
        if i > 0 && !(w.t_s > prev_end) {
            c.problems.push(Problem::num(
                wp.key("t_s"),
                w.t_s,
                format!(
                    "must be after the previous waypoint ends (t_s + hold_s = {})",
                    fmt_num(prev_end)
                ),
            ));
        }
        let Some(q) = q else { continue };
        if w.t_s == 0.0 {
            if q.iter()
                .zip(&robot.initial_q)
                .any(|(a, b)| (a - b).abs() > 1e-9)
            {
                c.problems.push(Problem::at(
                    wp.key("t_s"),
                    0,
                    format!("a waypoint at t_s = 0 must equal robot `{}`'s initial_q_deg (or start later)", robot.id),
                ));
            }
            knots.clear();
        }
        let last = i + 1 == n;
        knots.push(Knot {
            t_s: w.t_s,
            q: q.clone(),
            stop: w.hold_s > 0.0 || last,
        });
        let end = w.t_s + w.hold_s;
        if w.hold_s > 0.0 {
            knots.push(Knot {
                t_s: end,
                q: q.clone(),
                stop: true,
            });
        }
        if w.hold_s > 0.0 || last {
            // A waypoint the run ends before (a shortened run) gets a check past the end,
            // which the metrics leave unmeasured rather than judge a moving arm.
            let check_t = if last && w.hold_s == 0.0 {
                duration_s.max(w.t_s)
            } else {
                end
            };
            checks.push(SettleCheck {
                label: format!("wp{i}"),
                t_s: check_t,
                q,
            });
        }
        prev_end = end;
    }
    if c.problems.len() != before {
        return None;
    }
    match CubicTrajectory::new(knots) {
        Ok(trajectory) => Some(JointPlan {
            trajectory,
            settle_checks: checks,
        }),
        Err(e) => {
            c.problems
                .push(Problem::missing(tp.key("waypoints"), e.to_string()));
            None
        }
    }
}

fn needs_model(c: &mut Checker, tp: &KeyPath, robot: &RobotModel, want_carm: bool) -> bool {
    use crate::sim::urdf::AnalyticKind;
    let kind = robot.description.analytic.map(|a| a.kind);
    let ok = match kind {
        Some(AnalyticKind::CArm(_)) => want_carm,
        Some(_) => !want_carm,
        None => false,
    };
    if !ok {
        let what = if want_carm {
            "a C-arm (<medrob_kinematics model=\"carm\"> in its URDF)"
        } else {
            "an arm with a closed-form model (<medrob_kinematics model=\"elbow6\" or \"lbr7\"> in its URDF)"
        };
        c.problems.push(Problem::at(
            tp.key("device"),
            format!("\"{}\"", robot.id),
            format!(
                "this task needs {what}; {} has none",
                robot.description.file.display()
            ),
        ));
    }
    ok
}

fn compile_path(
    c: &mut Checker,
    tp: &KeyPath,
    p: &PathTaskSection,
    robot: &RobotModel,
    bodies: &[BodyModel],
    scanners: &[&str],
    rejected: &[String],
) -> Option<CartesianPlan> {
    if !needs_model(c, tp, robot, false) {
        return None;
    }
    let before = c.problems.len();
    if p.waypoints.is_empty() {
        c.problems.push(Problem::at(
            tp.key("waypoints"),
            "[]",
            "needs at least one waypoint",
        ));
        return None;
    }
    let start = robot.world_from_tool(&robot.initial_q)?;
    let mut poses = vec![(0.0, start)];
    let mut prev_end = 0.0;
    for (i, w) in p.waypoints.iter().enumerate() {
        let wp = tp.key("waypoints").index(i);
        c.time(wp.key("hold_s"), w.hold_s);
        if !c.time(wp.key("t_s"), w.t_s) {
            continue;
        }
        if !(w.t_s > prev_end) {
            c.problems.push(Problem::num(wp.key("t_s"), w.t_s, format!("must be after the previous waypoint ends (t = {} s; the path starts at the initial tool pose at t = 0)", fmt_num(prev_end))));
            continue;
        }
        let pose = c.pose(
            wp.clone(),
            &PoseSpec {
                xyz_m: w.xyz_m,
                rpy_deg: w.rpy_deg,
            },
        );
        // A pose on a body is planned where the scene places that body (its CT, for a
        // navigated plan): a registering corrector maps it to where the body is found.
        let pose = match &w.frame {
            None => pose,
            // On a CT scanner's slices: in its image coordinates, which only a registration
            // (`frame_registration`) places in the room.
            Some(id) if scanners.contains(&id.as_str()) => pose,
            Some(id) => match body_frame(c, wp.key("frame"), id, bodies, rejected) {
                Some(plan_from_body) => plan_from_body * pose,
                None => continue,
            },
        };
        poses.push((w.t_s, pose));
        if w.hold_s > 0.0 {
            poses.push((w.t_s + w.hold_s, pose));
        }
        prev_end = w.t_s + w.hold_s;
    }
    let target = p.target.as_ref().and_then(|t| {
        let kp = tp.key("target");
        let mut ok = c.positive_max(kp.key("speed_mm_s"), t.speed_mm_s, 1e4, "mm/s");
        ok &= c.positive_max(kp.key("turn_deg_s"), t.turn_deg_s, 1e5, "deg/s");
        let plan_from_frame = match &t.frame {
            None => Some(Isometry3::identity()),
            Some(id) => body_frame(c, kp.key("frame"), id, bodies, rejected),
        }?;
        ok.then_some(PathTarget {
            // Set once the input channels exist (`resolve_targets`).
            channel: usize::MAX,
            plan_from_frame,
            speed_m_s: t.speed_mm_s * 1e-3,
            turn_rad_s: t.turn_deg_s.to_radians(),
        })
    });
    (c.problems.len() == before).then_some(CartesianPlan {
        poses,
        start_fixed: false,
        target,
    })
}

/// `plan_from_body` of the body `id` named at `at`, where the scene places it; a body
/// that is not there is a problem (unless it was rejected for its own problems).
fn body_frame(
    c: &mut Checker,
    at: KeyPath,
    id: &str,
    bodies: &[BodyModel],
    rejected: &[String],
) -> Option<Isometry3<f64>> {
    if let Some(b) = bodies.iter().find(|b| b.id == id) {
        return Some(b.planned_pose(bodies));
    }
    if !rejected.iter().any(|r| r == id) {
        c.unknown_body(at, id, bodies.iter().map(|b| b.id.as_str()));
    }
    None
}

/// Gives each path task that takes commanded targets its input channel (a command
/// channel written from outside, after the hands' channels), its id checked against the
/// scene's ids.
fn resolve_targets(
    c: &mut Checker,
    file: &Parsed,
    tasks: &mut [TaskModel],
    robots: &[RobotModel],
    channels: &mut Vec<crate::inputs::InputModel>,
    ids: &mut Vec<String>,
) {
    for (i, entry, _) in &file.task {
        let TaskSection::Path(p) = entry else {
            continue;
        };
        let Some(spec) = &p.target else {
            continue;
        };
        let at = KeyPath::root()
            .key("task")
            .index(*i)
            .key("target")
            .key("input");
        if spec.input.len() > crate::serve::igtl::NAME_BYTES {
            c.problems.push(Problem::at(
                at.clone(),
                format!("\"{}\"", crate::text::escape_capped(&spec.input)),
                format!(
                    "is longer than {} bytes, the most an OpenIGTLink device name holds",
                    crate::serve::igtl::NAME_BYTES
                ),
            ));
        }
        c.id(at, &spec.input, ids);
        let Some(TaskKind::Cartesian(plan)) = tasks
            .iter_mut()
            .find(|t| robots[t.device.index()].id == p.device)
            .map(|t| &mut t.kind)
        else {
            continue;
        };
        let Some(target) = plan.target.as_mut() else {
            continue;
        };
        target.channel = channels.len();
        channels.push(crate::inputs::InputModel {
            id: spec.input.clone(),
            kind: crate::inputs::InputKind::Pose,
            writer: crate::inputs::InputWriter::External,
            command: true,
        });
    }
}

fn compile_aim(
    c: &mut Checker,
    tp: &KeyPath,
    a: &AimTaskSection,
    robot: &RobotModel,
) -> Option<AimPlan> {
    if !needs_model(c, tp, robot, true) {
        return None;
    }
    let before = c.problems.len();
    if a.targets.is_empty() {
        c.problems.push(Problem::at(
            tp.key("targets"),
            "[]",
            "needs at least one target",
        ));
        return None;
    }
    let mut out = Vec::new();
    let mut prev_end = 0.0;
    for (i, t) in a.targets.iter().enumerate() {
        let ap = tp.key("targets").index(i);
        c.time(ap.key("hold_s"), t.hold_s);
        c.within(ap.key("point_m"), &t.point_m, bounds::MAX_LENGTH_M, "m");
        if c.time(ap.key("t_s"), t.t_s) && !(t.t_s > prev_end) {
            c.problems.push(Problem::num(
                ap.key("t_s"),
                t.t_s,
                format!(
                    "must be after the previous target's hold ends (t = {} s)",
                    fmt_num(prev_end)
                ),
            ));
        }
        let Some(direction) =
            crate::math::unit_direction(&Vector3::from(t.direction)).map(Unit::new_unchecked)
        else {
            c.problems.push(Problem::at(
                ap.key("direction"),
                fmt_nums(&t.direction),
                "must be a non-zero direction of finite numbers",
            ));
            continue;
        };
        out.push(Aim {
            t_s: t.t_s,
            point: nalgebra::Point3::from(t.point_m),
            direction,
            hold_s: t.hold_s,
        });
        prev_end = t.t_s + t.hold_s;
    }
    (c.problems.len() == before).then_some(AimPlan {
        targets: out,
        imager: None,
    })
}
