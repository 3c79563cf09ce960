//! A room you can touch (issue 20): the surgeon's hand as inputs, the devices acting on
//! them, forces and removable bone, and the virtual wall (mode 4) on the shipped knee scene.

use medrob::engine::Simulation;

use crate::common::{load, metric, run_model};

const KNEE: &str = "knee_virtual_wall.toml";

/// The knee scene written to `dir/name` with its planned region replaced by `region` (the
/// TOML list), loaded: its wall's region, or the load's error.
fn knee_region(
    dir: &std::path::Path,
    name: &str,
    region: &str,
) -> Result<medrob::planning::region::Region, String> {
    let text = std::fs::read_to_string(crate::common::scene_path(KNEE)).unwrap();
    let piece = "region = [{ box = { centre_mm = [-26.75, 0, 0], half_mm = [8.25, 7, 14] } }]";
    assert!(text.contains(piece), "the knee scene's region moved");
    let text = text
        .replace(
            "../assets/",
            &format!("{}/assets/", crate::common::root().display()),
        )
        .replace(piece, &format!("region = {region}"));
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    let model = medrob::scene::load(&path, &[]).map_err(|e| e.to_string())?;
    Ok(model
        .tasks
        .iter()
        .find_map(|t| match &t.kind {
            medrob::control::TaskKind::VirtualWall(p) => Some(p.region.clone()),
            _ => None,
        })
        .expect("a wall"))
}

/// Spec §4.6 (a), (d) on the shipped scene: the bur's centre stays within ε_pen of Ω, the
/// bur is never on beyond it, the pocket is cut as planned and nothing outside it; the bur
/// slides along the walls (b). With the wall off the bur cuts outside the plan.
#[test]
fn knee_virtual_wall_cuts_the_planned_pocket_and_nothing_else() {
    let r = run_model(&load(KNEE, &[]));
    assert!(r.passed, "{:?}", r.expectations);
    let m = |k: &str| metric(&r, &format!("arm.virtual_wall.{k}"));
    assert!(m("max_penetration_mm") <= 0.5);
    assert_eq!(m("bur_on_outside_ticks"), 0.0);
    assert!(m("dice") >= 0.95, "{}", m("dice"));
    assert_eq!(m("voxels_outside"), 0.0);
    assert!(
        m("tangential_speed_ratio") >= 0.9,
        "{}",
        m("tangential_speed_ratio")
    );
    // Edges and corners were resolved by the QP.
    assert!(m("qp_updates") > 1000.0);
    let off = run_model(&load(KNEE, &["task.0.virtual_wall.enabled=false"]));
    assert!(!off.passed);
    let o = |k: &str| metric(&off, &format!("arm.virtual_wall.{k}"));
    assert!(o("voxels_outside") > 100.0, "{}", o("voxels_outside"));
    assert!(o("max_penetration_mm") > 1.0);
}

/// Spec §4.6 (a) over 20 seeds (the hand's tremor, drift and the tracker's noise drawn
/// anew): containment, the bur never on outside tolerance (checked at every tick by the
/// probe), no voxel removed outside the plan.
#[test]
fn containment_holds_over_twenty_seeds() {
    for seed in 0..20 {
        let seed_set = format!("scene.seed={seed}");
        let r = run_model(&load(KNEE, &[seed_set.as_str(), "scene.duration_s=14"]));
        let m = |k: &str| metric(&r, &format!("arm.virtual_wall.{k}"));
        assert!(
            m("max_penetration_mm") <= 0.5,
            "seed {seed}: {}",
            m("max_penetration_mm")
        );
        assert_eq!(m("bur_on_outside_ticks"), 0.0, "seed {seed}");
        assert_eq!(m("voxels_outside"), 0.0, "seed {seed}");
        assert!(m("removed_voxels") > 1000.0, "seed {seed}: it cut");
    }
}

/// A run with a hand replays bit for bit from its logged inputs: the same room with the hand
/// taken out and its channel fed from the log reaches the same state at every tick.
#[test]
fn a_run_with_hand_inputs_replays_bit_for_bit_from_its_log() {
    let model = load(KNEE, &["scene.duration_s=3"]);
    let mut live = Simulation::new(model.clone());
    live.log_inputs();
    let mut digests = Vec::new();
    while live.state().tick < model.n_ticks {
        live.step();
        digests.push(live.digest());
    }
    let log = live.input_log().expect("logged").clone();
    assert!(log.records.len() > 1000, "the push changes every tick");
    // Through the log's text form, as a file would carry it.
    let text = log.to_json_lines(&model.input_channels);
    let log = medrob::inputs::InputLog::from_json_lines(&text, &model.input_channels).unwrap();
    let replay_model = model.with_external_inputs();
    let mut replay = Simulation::new(replay_model.clone());
    let mut next = 0;
    let mut k = 0;
    while replay.state().tick < replay_model.n_ticks {
        let n = replay.state().tick;
        while next < log.records.len() && log.records[next].tick == n {
            let r = &log.records[next];
            replay.set_input(r.channel, r.value).unwrap();
            next += 1;
        }
        replay.step();
        assert_eq!(replay.digest(), digests[k], "tick {n}");
        k += 1;
    }
    // Without the inputs the arm stays where it is: the log is what moved it.
    let mut idle = Simulation::new(replay_model.clone());
    while idle.state().tick < replay_model.n_ticks {
        idle.step();
    }
    assert_ne!(idle.digest(), *digests.last().unwrap());
    // The live run's hand owns its channel: the outside cannot write it.
    let mut sim = Simulation::new(model.clone());
    assert!(sim.set_input(0, log.records[0].value).is_err());
}

/// TV-43 on the shipped scene: the replicator draws the master's 20-mm circle scaled by 0.1
/// and filtered (radius 1.99182 mm), with no tremor left; without the filter a tenth of the
/// tremor reaches the tool.
#[test]
fn replication_tremor_draws_the_scaled_filtered_circle_of_tv_43() {
    let r = run_model(&load("replication_tremor.toml", &[]));
    assert!(r.passed, "{:?}", r.expectations);
    let m = |k: &str| metric(&r, &format!("replicator.replication.{k}"));
    assert!(
        (m("tool_radius_mm") - 1.99182).abs() <= 0.01,
        "{}",
        m("tool_radius_mm")
    );
    assert!(m("tremor_ratio") <= 0.25);
    assert!(
        m("master_tremor_mm") > 0.05,
        "the hand's tremor reached the master"
    );
    assert!(m("tracking_rms_mm") <= 0.05);
    assert_eq!(metric(&r, "master.master_console.clamps"), 0.0);
    let off = run_model(&load(
        "replication_tremor.toml",
        &["task.0.master_console.filter=off"],
    ));
    assert!(!off.passed);
    let ratio = metric(&off, "replicator.replication.tremor_ratio");
    assert!(
        (ratio - 1.0).abs() < 0.1,
        "unfiltered: the tool carries s × the tremor ({ratio})"
    );
}

/// Modes 5 + 3 (spec §4.7 (f)): the replicator rides the beating heart's work site through
/// the mode-3 corrector, its motion relative to the site a small part of the site's own;
/// the prediction matters (without it the tool is ~20 ms late), and without compensation
/// the tool stays still while the heart moves (the ratio is 1).
#[test]
fn cardiac_replication_rides_the_beating_heart_site() {
    const CARDIAC: &str = "cardiac_replication.toml";
    let r = run_model(&load(CARDIAC, &[]));
    assert!(r.passed, "{:?}", r.expectations);
    let m = |r: &medrob::output::report::Report, k: &str| {
        metric(r, &format!("replicator.replication.{k}"))
    };
    assert!(m(&r, "compensation_ratio") <= 0.25);
    // The heart moves: breathing and heartbeat together, several millimetres RMS.
    assert!(
        m(&r, "target_motion_rms_mm") > 3.0,
        "{}",
        m(&r, "target_motion_rms_mm")
    );
    let late = run_model(&load(CARDIAC, &["controller.prediction.method=none"]));
    assert!(!late.passed);
    assert!(
        m(&late, "relative_rms_mm") > 2.0 * m(&r, "relative_rms_mm"),
        "prediction: {} against {}",
        m(&late, "relative_rms_mm"),
        m(&r, "relative_rms_mm")
    );
    let still = run_model(&load(CARDIAC, &["task.1.replication.compensate=false"]));
    assert!(!still.passed);
    let ratio = m(&still, "compensation_ratio");
    assert!((ratio - 1.0).abs() < 0.05, "uncompensated ratio {ratio}");
}

/// The force the master renders follows the tissue's, and the torques are exactly Jᵀ of it
/// (Theorem 9.1, recovered by the statics inverse); without feedback the hand feels nothing.
#[test]
fn replication_contact_renders_the_tissue_force_through_j_transpose() {
    let r = run_model(&load("replication_contact.toml", &[]));
    assert!(r.passed, "{:?}", r.expectations);
    let m = |k: &str| metric(&r, &format!("master.master_console.{k}"));
    assert!(m("torque_force_consistency_n") <= 1e-9);
    assert!((m("felt_force_ratio") - 1.0).abs() < 0.05);
    assert!(m("force_error_rms_n") < 0.1);
    let off = run_model(&load(
        "replication_contact.toml",
        &["task.0.master_console.feedback.gain=0"],
    ));
    assert!(!off.passed);
    assert_eq!(metric(&off, "master.master_console.felt_force_ratio"), 0.0);
    // A thousandfold gain asks more torque than the master's joints have: the drive cuts
    // it (events, seconds saturated), and the hand feels the cut force, not the asked one.
    let hard = run_model(&load(
        "replication_contact.toml",
        &["task.0.master_console.feedback.gain=1000"],
    ));
    assert!(!hard.passed);
    let h = |k: &str| metric(&hard, &format!("master.master_console.{k}"));
    assert!(h("torque_saturated_s") > 1.0, "{}", h("torque_saturated_s"));
    assert!(
        h("felt_force_ratio") < 0.6 * 1000.0,
        "{}",
        h("felt_force_ratio")
    );
    assert!(h("torque_force_consistency_n") > 1.0);
    assert!(
        hard.events
            .iter()
            .any(|e| e.kind == "torque_saturated" && e.message.contains("cut to its limit")),
        "a torque_saturated event"
    );
}

/// The documented force model for kinematic arms, against the geometry: while the probe is
/// in the tissue block, the contact force is vertical and equals `k d + b ḋ` with `d` the
/// probe sphere's depth below the block's top face, from the tip's true height.
#[test]
fn contact_force_is_k_times_depth_against_the_geometry() {
    let model = load("replication_contact.toml", &[]);
    let replicator = medrob::ids::RobotId(1);
    let tissue = model.bodies.iter().position(|b| b.id == "tissue").unwrap();
    let top = model.bodies[tissue].world_from_body.translation.z + 0.02;
    let (k, b) = (500.0, 2.0);
    let mut sim = Simulation::new(model.clone());
    let mut last_d = 0.0;
    let mut checked = 0;
    let dt = model.sim.dt_s();
    while sim.state().tick < model.n_ticks {
        sim.step();
        let view = sim.view();
        let tip = view.world_from_tool(replicator).translation.vector;
        let d = top - (tip.z - 1.5e-3);
        let f = view.load(replicator).contact_force();
        if d > 1e-4 && last_d > 1e-4 {
            let want = k * d + b * (d - last_d) / dt;
            // rapier's shapes are f32: a micrometre of the depth.
            assert!(
                (f.z - want).abs() < 2e-3 + 1e-3 * want.abs(),
                "{} vs {want}",
                f.z
            );
            // The normal from f32 surface points: vertical to 1e-4.
            assert!(f.x.abs() + f.y.abs() < 1e-4 * f.norm() + 1e-9, "{f:?}");
            checked += 1;
        }
        if d <= 0.0 {
            assert_eq!(f, nalgebra::Vector3::zeros());
        }
        last_d = d;
    }
    assert!(checked > 3000, "{checked} ticks in contact");
}

/// A torque drive cuts a set-point beyond a joint's effort limit to the limit and says so
/// once per episode (`torque_saturated`); within the limits the torques pass as asked.
#[test]
fn torque_set_points_are_cut_to_the_effort_limits() {
    use medrob::control::Command;
    use medrob::devices::{DeviceState, apply};
    use medrob::events::RunEvent;
    let model = load("replication_contact.toml", &[]);
    let robot = &model.robots[1];
    let limits: Vec<f64> = robot.servo.limits.iter().map(|l| l.effort).collect();
    let mut dev = DeviceState::initial(&robot.initial_q);
    let mut servo = robot.servo.initial_state(&robot.initial_q);
    let mut events = Vec::new();
    let mut cmd = Command {
        torque: Some(limits.iter().map(|l| l * 0.5).collect()),
        ..Command::default()
    };
    let id = medrob::ids::RobotId(1);
    apply(id, robot, &mut dev, &mut servo, &cmd, 0, &mut events);
    assert!(events.is_empty() && !dev.torque_saturated);
    assert_eq!(dev.torque[0], limits[0] * 0.5);
    let mut asked: Vec<f64> = limits.iter().map(|l| l * 0.5).collect();
    asked[2] = -3.0 * limits[2];
    cmd.torque = Some(asked);
    apply(id, robot, &mut dev, &mut servo, &cmd, 1, &mut events);
    apply(id, robot, &mut dev, &mut servo, &cmd, 2, &mut events);
    assert_eq!(dev.torque[2], -limits[2]);
    assert!(dev.torque_saturated);
    assert_eq!(
        events
            .iter()
            .filter(|e| matches!(e, RunEvent::TorqueSaturated { joint: 2, .. }))
            .count(),
        1
    );
    // NaN asks nothing rather than anything.
    cmd.torque = Some(vec![f64::NAN; limits.len()]);
    apply(id, robot, &mut dev, &mut servo, &cmd, 3, &mut events);
    assert!(dev.torque.iter().all(|t| *t == 0.0));
}

/// Any URDF arm's Jacobian (the tree's, in the world) is the book's DH Jacobian of the same
/// arm (Theorem 4.1), tool offset and base placement included; its gravity torques are the
/// derivative of the links' potential energy.
#[test]
fn urdf_jacobian_and_gravity_torques_of_the_shipped_arm() {
    let model = load("replication_contact.toml", &[]);
    let robot = &model.robots[0];
    let q = [0.1, 1.0, 0.4, -0.3, 1.2, 0.7];
    let j = robot.world_jacobian(&q).unwrap();
    let h = 1e-6;
    let g = nalgebra::Vector3::new(0.0, 0.0, -9.81);
    let tau = robot.gravity_torques(&q, &g).unwrap();
    let potential = |q: &[f64]| -> f64 {
        let poses = robot.description.tree.link_poses(q).unwrap();
        robot
            .description
            .link_mass_kg
            .iter()
            .zip(&robot.description.link_com_m)
            .zip(&poses)
            .map(|((m, c), p)| -m * g.dot(&(robot.world_from_base * (p * c)).coords))
            .sum()
    };
    for i in 0..6 {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[i] += h;
        qm[i] -= h;
        let dp = (robot.world_from_tool(&qp).unwrap().translation.vector
            - robot.world_from_tool(&qm).unwrap().translation.vector)
            / (2.0 * h);
        assert!((dp - j.fixed_view::<3, 1>(0, i)).norm() < 1e-7, "joint {i}");
        let dv = (potential(&qp) - potential(&qm)) / (2.0 * h);
        assert!((tau[i] - dv).abs() < 1e-5, "joint {i}: {} vs {dv}", tau[i]);
    }
}

/// The C-arm's lateral shot after the cut shows the pocket: through the pocket the bone's
/// chord is shorter (the removed voxels are air to x-rays) than beside it along the femur.
#[test]
fn the_carm_shot_after_the_cut_shows_the_pocket() {
    let model = load(KNEE, &[]);
    let fluoro = model.sensors.iter().position(|s| s.id == "fluoro").unwrap();
    let mut sim = Simulation::new(model.clone());
    while sim.state().tick < model.n_ticks {
        sim.step();
    }
    let view = sim.view();
    let Some(medrob::sensors::Reading::Xray(shot)) = view
        .delivered(medrob::ids::SensorId::from_index(fluoro))
        .map(|r| &r.value)
    else {
        panic!("no shot delivered");
    };
    let image = shot.images.last().expect("an image");
    let femur = view.body_pose(medrob::ids::BodyId(0));
    // Mid-depth of the pocket (3 mm under the top), at its centre and 25 mm along the femur.
    let at = |along_mm: f64| -> f32 {
        let p = femur * nalgebra::Point3::new(-0.022, 0.0, along_mm * 1e-3);
        let p_mm = nalgebra::Point3::from(p.coords * 1e3);
        let [c, r] = image.projection.project(&p_mm).expect("in view");
        image.attenuation.at(c.round() as usize, r.round() as usize)
    };
    let (pocket, bone) = (at(0.0), at(25.0));
    assert!(bone > 0.0);
    assert!(pocket < 0.75 * bone, "pocket {pocket} vs bone {bone}");
}

#[test]
fn obj_files_read_into_a_grid_that_is_the_box() {
    // Through the scene: a mesh_obj piece of a 20-mm cube plans a cut like a box piece would.
    let dir = std::env::temp_dir().join(format!("medrob-obj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let obj = "v -10 -10 -10\nv 10 -10 -10\nv -10 10 -10\nv 10 10 -10\nv -10 -10 10\nv 10 -10 10\nv -10 10 10\nv 10 10 10\nf 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n";
    std::fs::write(dir.join("cube.obj"), obj).unwrap();
    let mesh = "[{ mesh_obj = { file = \"cube.obj\", spacing_mm = 1.0 } }]";
    let region = knee_region(&dir, "knee_mesh.toml", mesh).unwrap();
    // Ω = the cube eroded by the 2-mm bur: the centre 8 mm inside, a face point on the wall.
    let c = region.distance(&nalgebra::Point3::origin());
    assert!((c + 0.008).abs() < 1e-3, "{c}");
    let face = region.distance(&nalgebra::Point3::new(0.008, 0.0, 0.0));
    assert!(face.abs() < 1e-3, "{face}");
    // A broken file is an error naming it.
    std::fs::write(dir.join("cube.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let err = knee_region(&dir, "knee_mesh.toml", mesh).unwrap_err();
    assert!(
        err.contains("cube.obj") && err.contains("out of range"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ω from a CT phantom's label volume (issue 20, 2): the shipped femur CT's bone voxels
/// (400 and 1200 HU) through the scene. Away from the bone's surface, the region's sign is
/// the CT's: inside bone negative (less the bur's erosion), outside positive; a range with
/// no voxel is an error naming the file and the values it has.
#[test]
fn a_label_volume_of_the_ct_phantom_is_the_planned_region() {
    let dir = std::env::temp_dir().join(format!("medrob-label-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let label = |values: &str| {
        format!(
            "[{{ label_volume = {{ file = \"shipped:femur_ct\", values = {values}, spacing_mm = 1.0 }} }}]"
        )
    };
    let region = knee_region(&dir, "knee_label.toml", &label("[300, 3000]")).unwrap();
    let v = medrob::assets::volume("femur_ct").unwrap();
    let ct = medrob::imaging::nifti_io::read_volume_bytes(v.path, v.bytes).unwrap();
    let bone = |x: f32| x >= 300.0;
    let [nx, ny, nz] = ct.dims();
    let (mut inside, mut outside) = (0, 0);
    // Voxels whose 7×7×7 neighbourhood is all bone or all not: ≥ 3 mm from the surface.
    for k in (3..nz - 3).step_by(4) {
        for j in (3..ny - 3).step_by(4) {
            for i in (3..nx - 3).step_by(4) {
                let here = bone(ct.get(i, j, k).unwrap());
                let uniform = (0..343).all(|n| {
                    let (a, b, c) = (n % 7, (n / 7) % 7, n / 49);
                    bone(ct.get(i + a - 3, j + b - 3, k + c - 3).unwrap()) == here
                });
                if !uniform {
                    continue;
                }
                let p = ct.world_of(&nalgebra::Point3::new(i as f64, j as f64, k as f64));
                let d = region.distance(&nalgebra::Point3::from(p.coords * 1e-3));
                let d_no_erosion = d - region.erosion;
                if here {
                    assert!(
                        d_no_erosion < -2e-3,
                        "bone voxel ({i},{j},{k}): {d_no_erosion}"
                    );
                    inside += 1;
                } else {
                    assert!(
                        d_no_erosion > 2e-3,
                        "other voxel ({i},{j},{k}): {d_no_erosion}"
                    );
                    outside += 1;
                }
            }
        }
    }
    assert!(inside > 50 && outside > 500, "{inside} {outside}");
    let err = knee_region(&dir, "knee_label.toml", &label("[5000, 6000]")).unwrap_err();
    assert!(
        err.contains("label_volume.file")
            && err.contains("no voxel has a value in [5000, 6000]")
            && err.contains("-1000 to 1200"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A total knee's cuts as planned regions (book §10.2) through the scene: each cut's region
/// is the bone it removes, the knee frame placed in the bone's by `origin_mm` and `rpy_deg`;
/// the chamfer cuts at 45°; a cut the knee does not have is an error listing the ones it has.
#[test]
fn total_knee_cuts_are_planned_regions_in_the_bones_frame() {
    let dir = std::env::temp_dir().join(format!("medrob-tka-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let region_of = |cut: &str| {
        knee_region(
            &dir,
            "knee_tka.toml",
            &format!("[{{ total_knee = {cut} }}]"),
        )
    };
    let raw = |r: &medrob::planning::region::Region, p: [f64; 3]| {
        r.distance(&nalgebra::Point3::from(nalgebra::Vector3::from(p) * 1e-3)) - r.erosion
    };
    // Distal, 9 mm above the joint line; the knee's z (proximal) along the bone's −y.
    let distal =
        region_of("{ cut = \"distal\", origin_mm = [0, 0, 0], rpy_deg = [90, 0, 0] }").unwrap();
    assert!((raw(&distal, [0.0, 0.0, 0.0]) + 0.009).abs() < 1e-12);
    assert!((raw(&distal, [5.0, -20.0, 3.0]) - 0.011).abs() < 1e-12);
    // The anterior chamfer: through (y = 25 − 6, z = 9), its removed side anterior-distal.
    let chamfer = region_of("{ cut = \"anterior_chamfer\", origin_mm = [1, 2, 3] }").unwrap();
    assert!(raw(&chamfer, [1.0, 2.0 + 19.0, 3.0 + 9.0]).abs() < 1e-12);
    let d = raw(&chamfer, [1.0, 2.0 + 29.0, 3.0 + 9.0]);
    assert!((d + 0.010 / 2f64.sqrt()).abs() < 1e-12, "{d}");
    // Tibial: 8 mm below the joint line, sloped 5° down posteriorly; it removes the 8 mm of
    // the tibia's top, above the plane, and keeps what lies below.
    let tibial = region_of("{ cut = \"tibial\" }").unwrap();
    let cos5 = 5f64.to_radians().cos();
    assert!((raw(&tibial, [0.0, 0.0, 0.0]) + 0.008 * cos5).abs() < 1e-12);
    assert!(raw(&tibial, [0.0, 0.0, -20.0]) > 0.0);
    let err = region_of("{ cut = \"posterior_chamfer\", femoral_cuts = 3 }").unwrap_err();
    assert!(
        err.contains("total_knee.cut = \"posterior_chamfer\": is not a cut of this knee (with femoral_cuts = 3: distal, anterior, posterior, tibial)"),
        "{err}"
    );
    let err = region_of("{ cut = \"distal\", anterior_mm = -30 }").unwrap_err();
    assert!(
        err.contains("total_knee.anterior_mm = -30: must lie anterior"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
