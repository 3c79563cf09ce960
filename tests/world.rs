//! The rapier world poses the URDF links where forward kinematics puts them.

use medrob::math::pose_from_xyz_rpy;
use medrob::sim::urdf::RobotDescription;
use medrob::sim::{SimParams, World};
use rand::{RngExt, SeedableRng};

use crate::common::root;

#[test]
fn simulated_link_poses_match_forward_kinematics_for_both_arms() {
    for file in ["lbr7.urdf", "elbow6.urdf"] {
        let desc = RobotDescription::from_file(&root().join("assets/robots").join(file)).unwrap();
        let base = pose_from_xyz_rpy([0.4, -0.2, 0.1], [0.0, 0.0, 0.7]);
        let mut world = World::new(SimParams {
            physics_hz: 1000.0,
            gravity_z_mps2: -9.81,
            length_unit_m: 1.0,
        });
        let zero = vec![0.0; desc.dof()];
        let place = |q: &[f64]| -> Vec<nalgebra::Isometry3<f64>> {
            desc.tree
                .link_poses(q)
                .unwrap()
                .into_iter()
                .map(|p| base * p)
                .collect()
        };
        let r = world.add_robot(&desc, &place(&zero));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut worst_m, mut worst_rad): (f64, f64) = (0.0, 0.0);
        for _ in 0..100 {
            let q: Vec<f64> = desc
                .limits
                .iter()
                .map(|l| rng.random_range(l.lower..l.upper))
                .collect();
            let poses = place(&q);
            world.set_robot_next_poses(r, &poses);
            world.step();
            for (li, p) in poses.iter().enumerate() {
                let Some(sim) = world.link_pose(r, li) else {
                    continue;
                };
                worst_m = worst_m.max((sim.translation.vector - p.translation.vector).norm());
                worst_rad = worst_rad.max(sim.rotation.angle_to(&p.rotation));
            }
        }
        assert!(
            worst_m <= 1e-5 && worst_rad <= 1e-4,
            "{file}: {worst_m} m, {worst_rad} rad"
        );
    }
}

#[test]
fn a_sinusoid_pusher_moves_as_scripted_and_pushes_a_dynamic_box() {
    use medrob::run::{RunOptions, run};
    // A kinematic slab oscillating along x at 0.25 Hz, amplitude 0.3 m, next to a 1 kg box
    // resting on the floor 0.25 m away: the slab's first swing pushes the box.
    let scene = r#"
[scene]
name = "sinusoid pusher"
duration_s = 2.0
seed = 3

[[body]]
id = "pusher"
kind = "kinematic"
shape = { kind = "box", size_m = [0.1, 0.4, 0.2] }
pose = { xyz_m = [0.0, 0.0, 0.1] }
motion = { kind = "sinusoid", axis = [1, 0, 0], amplitude_m = 0.3, period_s = 4.0 }

[[body]]
id = "crate"
kind = "dynamic"
mass_kg = 1.0
shape = { kind = "box", size_m = [0.1, 0.1, 0.1] }
pose = { xyz_m = [0.3, 0.0, 0.05] }
"#;
    let model = medrob::scene::load_str(scene, &root().join("tests/inline.toml"), &[]).unwrap();
    let report = run(model.clone(), &RunOptions::default()).unwrap();
    let m = |k: &str| report.metrics[k].unwrap();
    // After half a period the slab is back where it started: 0.3 · sin(π) ≈ 0.
    assert!(
        m("pusher.displacement_m") < 1e-3,
        "{}",
        m("pusher.displacement_m")
    );
    // The crate (near face at x = 0.25 m) was in the way of the slab's swing to x = 0.3 m
    // (front face at 0.35 m): the slab slows to rest at its peak, so the crate ends about
    // 0.1 m further on.
    let moved = m("crate.displacement_m");
    assert!((moved - 0.1).abs() < 0.02, "crate moved {moved} m");
}

#[test]
fn a_dynamic_body_falls_under_gravity_and_rests_on_the_floor() {
    use medrob::run::{RunOptions, run};
    let scene = r#"
[scene]
name = "drop"
duration_s = 1.0

[[body]]
id = "ball"
kind = "dynamic"
mass_kg = 0.5
shape = { kind = "sphere", radius_m = 0.05 }
pose = { xyz_m = [0.0, 0.0, 0.5] }
"#;
    let model = medrob::scene::load_str(scene, &root().join("tests/inline.toml"), &[]).unwrap();
    let report = run(model.clone(), &RunOptions::default()).unwrap();
    // From z = 0.5 to resting on the floor at z = 0.05: 0.45 m down (within rapier's
    // allowed penetration of a few mm).
    let fell = report.metrics["ball.displacement_m"].unwrap();
    assert!((fell - 0.45).abs() < 0.01, "fell {fell} m");
    // Without the floor it keeps falling: ½ g t² = 4.9 m in 1 s.
    let model = medrob::scene::load_str(
        scene,
        &root().join("tests/inline.toml"),
        &["scene.floor=false".into()],
    )
    .unwrap();
    let report = run(model.clone(), &RunOptions::default()).unwrap();
    let fell = report.metrics["ball.displacement_m"].unwrap();
    assert!((fell - 4.905).abs() < 0.05, "fell {fell} m");
}

#[test]
fn urdf_arms_in_the_rapier_world_agree_with_their_dh_models() {
    // Issue 3 item 4: drive the arms in the rapier world to random joint values and compare
    // the simulated flange (last link body × its fixed flange joint) with DH forward
    // kinematics (≤ 1e-5 m, ≤ 1e-4 rad).
    use medrob::kinematics::JointKind;
    for file in ["lbr7.urdf", "elbow6.urdf", "carm.urdf"] {
        let desc = RobotDescription::from_file(&root().join("assets/robots").join(file)).unwrap();
        let model = desc.analytic.expect("declared model");
        let base = pose_from_xyz_rpy([0.3, 0.2, 0.0], [0.0, 0.0, -0.4]);
        let mut world = World::new(SimParams {
            physics_hz: 1000.0,
            gravity_z_mps2: -9.81,
            length_unit_m: 1.0,
        });
        let place = |q: &[f64]| -> Vec<nalgebra::Isometry3<f64>> {
            desc.tree
                .link_poses(q)
                .unwrap()
                .into_iter()
                .map(|p| base * p)
                .collect()
        };
        let r = world.add_robot(&desc, &place(&vec![0.0; desc.dof()]));
        // The flange hangs on the last link with geometry by fixed joints.
        let mut link = desc.flange;
        let mut link_from_flange = nalgebra::Isometry3::identity();
        while desc.link_shapes[link].is_empty() {
            let j = desc.tree.joints.iter().find(|j| j.child == link).unwrap();
            assert_eq!(j.kind, JointKind::Fixed);
            link_from_flange = j.parent_from_joint * link_from_flange;
            link = j.parent;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..100 {
            let q: Vec<f64> = desc
                .limits
                .iter()
                .map(|l| rng.random_range(l.lower.max(-3.0)..l.upper.min(3.0)))
                .collect();
            world.set_robot_next_poses(r, &place(&q));
            world.step();
            let sim = world.link_pose(r, link).unwrap() * link_from_flange;
            let dh = base * model.flange_pose(&q).unwrap();
            assert!(
                (sim.translation.vector - dh.translation.vector).norm() <= 1e-5,
                "{file}"
            );
            assert!(sim.rotation.angle_to(&dh.rotation) <= 1e-4, "{file}");
        }
    }
}
