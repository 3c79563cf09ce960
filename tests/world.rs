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
