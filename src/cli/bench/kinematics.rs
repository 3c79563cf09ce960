//! `medrob bench kinematics`: per-pose cost of the closed-form IK of the six- and seven-joint
//! arms as ratios to one forward-kinematics call of the same robot, and against rapier's
//! numerical multibody IK (`Multibody::inverse_kinematics`, damped least squares) reaching
//! the same poses to the same tolerance; the C-arm's root-search IK against its FK. Ratios
//! within one run only (shared/design.md §7).

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use rand::RngExt;
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use serde::Serialize;

use crate::kinematics::arm6::{Elbow6, Prefs6};
use crate::kinematics::arm7::{Lbr7, Prefs7};
use crate::rng::rng_for;
use crate::sim::convert::to_rapier;
use crate::sim::urdf::RobotDescription;

/// The JSON of `medrob bench kinematics`.
#[derive(Clone, Debug, Serialize)]
pub struct KinematicsBench {
    /// Poses per measurement.
    pub poses: usize,
    /// FK of the six-joint arm as the product of its DH rows (ns per call), the same
    /// construction as `lbr7_fk_ns`.
    pub elbow6_fk_ns: f64,
    /// FK of the six-joint arm in the expanded closed form of App. C (ns per call).
    pub elbow6_fk_closed_form_ns: f64,
    /// `elbow6_ik_ns / elbow6_fk_closed_form_ns`.
    pub elbow6_ik_over_closed_form_fk_ratio: f64,
    /// Closed-form IK of the six-joint arm, all 8 branches (`ik_all_array`, ns per pose).
    pub elbow6_ik_ns: f64,
    /// Closed-form IK of the six-joint arm, one branch (ns per pose).
    pub elbow6_ik_one_branch_ns: f64,
    /// `elbow6_ik_ns / elbow6_fk_ns` (target ≤ 4).
    pub elbow6_ik_over_fk_ratio: f64,
    /// FK of the seven-joint arm as the product of its DH rows (ns per call).
    pub lbr7_fk_ns: f64,
    /// Closed-form IK of the seven-joint arm for one Δ, all 16 branches (`ik_all_array`, ns per pose).
    pub lbr7_ik_ns: f64,
    /// Closed-form IK of the seven-joint arm for one Δ, one branch (ns per pose).
    pub lbr7_ik_one_branch_ns: f64,
    /// `lbr7_ik_ns / lbr7_fk_ns` (target ≤ 6).
    pub lbr7_ik_over_fk_ratio: f64,
    /// rapier's numerical IK on the six-joint arm's URDF multibody (ns per pose, converged poses).
    pub elbow6_numeric_ns: f64,
    /// Share of poses the numerical IK reached within tolerance.
    pub elbow6_numeric_converged: f64,
    /// `elbow6_numeric_ns / elbow6_ik_one_branch_ns`: both give one joint vector reaching the
    /// pose (target ≥ 100).
    pub elbow6_numeric_over_closed_form_ratio: f64,
    /// `elbow6_numeric_ns / elbow6_ik_ns`: against all eight closed-form branches.
    pub elbow6_numeric_over_all_branches_ratio: f64,
    /// rapier's numerical IK on the seven-joint arm (ns per pose, converged poses).
    pub lbr7_numeric_ns: f64,
    /// Share of poses the numerical IK reached within tolerance.
    pub lbr7_numeric_converged: f64,
    /// `lbr7_numeric_ns / lbr7_ik_one_branch_ns`: both give one joint vector (target ≥ 100).
    pub lbr7_numeric_over_closed_form_ratio: f64,
    /// `lbr7_numeric_ns / lbr7_ik_ns`: against all sixteen closed-form branches for one Δ.
    pub lbr7_numeric_over_all_branches_ratio: f64,
    /// C-arm FK of the beam in closed form (eq. 3.126, ns per call).
    pub carm_fk_ns: f64,
    /// C-arm IK within the wig-wag limits, every θ2 root of both branches (ns per target).
    pub carm_ik_ns: f64,
    /// C-arm IK over the full circle of θ2, as `medrob kin ik` solves it (ns per target).
    pub carm_ik_full_circle_ns: f64,
    /// `carm_ik_ns / carm_fk_ns`.
    pub carm_ik_over_fk_ratio: f64,
    /// The tolerance both solvers must reach: position (m) and angle (rad).
    pub tolerance: [f64; 2],
}

/// Measuring rounds of the closed-form timings (the fastest round counts).
const ROUNDS: usize = 7;

/// A bench that cannot run (assets missing).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct KinBenchError(String);

fn time_per<F: FnMut(usize)>(n: usize, min_total_s: f64, mut f: F) -> f64 {
    let mut reps = 1;
    loop {
        let t0 = Instant::now();
        for _ in 0..reps {
            for i in 0..n {
                f(i);
            }
        }
        let dt = t0.elapsed().as_secs_f64();
        if dt >= min_total_s || reps > 1 << 20 {
            return dt * 1e9 / (reps * n) as f64;
        }
        reps *= 2;
    }
}

/// Numerical IK with rapier on the URDF's multibody: returns (ns per converged pose, share converged).
fn numeric(
    urdf: &crate::assets::Shipped,
    desc: &RobotDescription,
    targets: &[Vec<f64>],
    tol: [f64; 2],
) -> Result<(f64, f64), KinBenchError> {
    let options = UrdfLoaderOptions {
        make_roots_fixed: true,
        ..UrdfLoaderOptions::default()
    };
    let (robot, _) = UrdfRobot::from_str(urdf.text, options, Path::new("."))
        .map_err(|e| KinBenchError(format!("{}: {e}", urdf.path)))?;
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let mut joints = MultibodyJointSet::new();
    let handles = robot.insert_using_multibody_joints(
        &mut bodies,
        &mut colliders,
        &mut joints,
        UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
    );
    let flange_body = handles
        .links
        .get(desc.flange)
        .map(|l| l.body)
        .ok_or_else(|| KinBenchError("flange link missing".into()))?;
    let link = *joints
        .rigid_body_link(flange_body)
        .ok_or_else(|| KinBenchError("flange not in a multibody".into()))?;
    let mb = joints
        .get_multibody(link.multibody)
        .ok_or_else(|| KinBenchError("no multibody".into()))?;
    let ik = InverseKinematicsOption {
        damping: 1e-2,
        max_iters: 500,
        constrained_axes: JointAxesMask::all(),
        epsilon_linear: tol[0] as f32,
        epsilon_angular: tol[1] as f32,
    };
    let mut disp = DVector::zeros(mb.ndofs());
    let (mut converged, mut total_s) = (0usize, 0.0);
    for q in targets {
        let goal = to_rapier(
            &desc
                .flange_pose(q)
                .map_err(|e| KinBenchError(e.to_string()))?,
        );
        disp.fill(0.0);
        let t0 = Instant::now();
        // The multibody's root carries a free 6-dof joint even when its body is fixed: keep
        // it still, so only the arm's joints move.
        mb.inverse_kinematics(
            &bodies,
            link.id,
            &ik,
            &goal,
            |l| l.joint.ndofs() == 1,
            &mut disp,
        );
        total_s += t0.elapsed().as_secs_f64();
        // The multibody starts at zero joint values, so the displacement is the solution;
        // check it with the f64 joint tree.
        let root = mb.ndofs() - desc.dof();
        let sol: Vec<f64> = disp.iter().skip(root).map(|v| f64::from(*v)).collect();
        if let (Ok(reached), Ok(want)) = (desc.flange_pose(&sol), desc.flange_pose(q))
            && (reached.translation.vector - want.translation.vector).norm() <= 2.0 * tol[0]
            && reached.rotation.angle_to(&want.rotation) <= 2.0 * tol[1]
        {
            converged += 1;
        }
    }
    Ok((
        total_s * 1e9 / targets.len() as f64,
        converged as f64 / targets.len() as f64,
    ))
}

fn random_q(desc: &RobotDescription, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    desc.limits
        .iter()
        .map(|l| rng.random_range(l.lower.max(-3.0)..l.upper.min(3.0)))
        .collect()
}

/// Runs the kinematics benchmark on `poses` random reachable poses of each arm.
pub fn kinematics(poses: usize) -> Result<KinematicsBench, KinBenchError> {
    let shipped = |name: &str| {
        crate::assets::robot(name).ok_or_else(|| KinBenchError(format!("no shipped robot {name}")))
    };
    let (e6_file, l7_file) = (shipped("elbow6")?, shipped("lbr7")?);
    let load = |s: &'static crate::assets::Shipped| {
        RobotDescription::from_source(&crate::assets::Source::Shipped(s))
            .map_err(|e| KinBenchError(e.to_string()))
    };
    let (e6_desc, l7_desc) = (load(e6_file)?, load(l7_file)?);
    let e6 = Elbow6 {
        a2: 0.4,
        d4: 0.35,
        d6: 0.1,
    };
    let l7 = Lbr7::TABLE_3_3_M;
    let mut rng = rng_for(1, "bench/kinematics");
    let poses = poses.max(10);
    let qs6: Vec<[f64; 6]> = (0..poses)
        .map(|_| <[f64; 6]>::try_from(random_q(&e6_desc, &mut rng)).unwrap_or([0.0; 6]))
        .collect();
    let qs7: Vec<[f64; 7]> = (0..poses)
        .map(|_| <[f64; 7]>::try_from(random_q(&l7_desc, &mut rng)).unwrap_or([0.0; 7]))
        .collect();
    let t6: Vec<_> = qs6.iter().map(|q| e6.fk(q)).collect();
    let t7: Vec<_> = qs7.iter().map(|q| l7.fk(q)).collect();
    let d7: Vec<_> = qs7.iter().map(|q| l7.delta_of(q)).collect();

    // Seven quantities, measured in turn over several rounds; each keeps its fastest round, so
    // a slow spell of the (shared) machine does not land on one side of a ratio.
    let c6: Vec<_> = qs6.iter().map(|q| e6.config(q)).collect();
    let mut best = [f64::INFINITY; 7];
    let min_s = 0.05;
    for _round in 0..ROUNDS {
        let m = [
            time_per(poses, min_s, |i| {
                black_box(e6.fk_dh(black_box(&qs6[i])));
            }),
            time_per(poses, min_s, |i| {
                black_box(e6.fk(black_box(&qs6[i])));
            }),
            time_per(poses, min_s, |i| {
                let _ = black_box(e6.ik(black_box(&t6[i]), c6[i], Prefs6::default()));
            }),
            time_per(poses, min_s, |i| {
                black_box(e6.ik_all_array(black_box(&t6[i]), Prefs6::default()));
            }),
            time_per(poses, min_s, |i| {
                black_box(l7.fk(black_box(&qs7[i])));
            }),
            time_per(poses, min_s, |i| {
                black_box(l7.ik_all_array(black_box(&t7[i]), d7[i].0, Prefs7::default()));
            }),
            time_per(poses, min_s, |i| {
                let _ = black_box(l7.ik(black_box(&t7[i]), d7[i].0, d7[i].1, Prefs7::default()));
            }),
        ];
        for (b, v) in best.iter_mut().zip(m) {
            *b = b.min(v);
        }
    }
    let [
        elbow6_fk_ns,
        elbow6_fk_closed_form_ns,
        elbow6_ik_one_branch_ns,
        elbow6_ik_ns,
        lbr7_fk_ns,
        lbr7_ik_ns,
        lbr7_ik_one_branch_ns,
    ] = best;

    // The C-arm: its IK is a root search (spec §4.7), so it is timed against its closed-form FK.
    let carm_file = shipped("carm")?;
    let carm_desc = load(carm_file)?;
    let Some(crate::kinematics::closed_form::AnalyticKind::CArm(carm)) =
        carm_desc.analytic.map(|a| a.kind)
    else {
        return Err(KinBenchError(
            "the shipped C-arm declares no C-arm model".into(),
        ));
    };
    let wigwag = (carm_desc.limits[1].lower, carm_desc.limits[1].upper);
    let qc: Vec<[f64; 5]> = (0..poses)
        .map(|_| <[f64; 5]>::try_from(random_q(&carm_desc, &mut rng)).unwrap_or([0.0; 5]))
        .collect();
    let beams: Vec<_> = qc.iter().map(|q| carm.beam(q)).collect();
    let mut cbest = [f64::INFINITY; 3];
    for _round in 0..3 {
        let m = [
            time_per(poses, min_s, |i| {
                black_box(carm.beam(black_box(&qc[i])));
            }),
            time_per(poses, min_s, |i| {
                let b = &beams[i];
                let _ = black_box(carm.ik(&b.center, &b.axis, wigwag, 0.0));
            }),
            time_per(poses, min_s, |i| {
                let b = &beams[i];
                let full = (-std::f64::consts::PI, std::f64::consts::PI);
                let _ = black_box(carm.ik(&b.center, &b.axis, full, 0.0));
            }),
        ];
        for (b, v) in cbest.iter_mut().zip(m) {
            *b = b.min(v);
        }
    }
    let [carm_fk_ns, carm_ik_ns, carm_ik_full_circle_ns] = cbest;

    let tol = [1e-5, 1e-5];
    let n_numeric = poses.min(300);
    let v6: Vec<Vec<f64>> = qs6.iter().take(n_numeric).map(|q| q.to_vec()).collect();
    let v7: Vec<Vec<f64>> = qs7.iter().take(n_numeric).map(|q| q.to_vec()).collect();
    let (elbow6_numeric_ns, elbow6_numeric_converged) = numeric(e6_file, &e6_desc, &v6, tol)?;
    let (lbr7_numeric_ns, lbr7_numeric_converged) = numeric(l7_file, &l7_desc, &v7, tol)?;
    Ok(KinematicsBench {
        poses,
        elbow6_fk_ns,
        elbow6_fk_closed_form_ns,
        elbow6_ik_over_closed_form_fk_ratio: elbow6_ik_ns / elbow6_fk_closed_form_ns,
        elbow6_ik_ns,
        elbow6_ik_one_branch_ns,
        elbow6_ik_over_fk_ratio: elbow6_ik_ns / elbow6_fk_ns,
        lbr7_fk_ns,
        lbr7_ik_ns,
        lbr7_ik_one_branch_ns,
        lbr7_ik_over_fk_ratio: lbr7_ik_ns / lbr7_fk_ns,
        elbow6_numeric_ns,
        elbow6_numeric_converged,
        elbow6_numeric_over_closed_form_ratio: elbow6_numeric_ns / elbow6_ik_one_branch_ns,
        elbow6_numeric_over_all_branches_ratio: elbow6_numeric_ns / elbow6_ik_ns,
        lbr7_numeric_ns,
        lbr7_numeric_converged,
        lbr7_numeric_over_closed_form_ratio: lbr7_numeric_ns / lbr7_ik_one_branch_ns,
        lbr7_numeric_over_all_branches_ratio: lbr7_numeric_ns / lbr7_ik_ns,
        carm_fk_ns,
        carm_ik_ns,
        carm_ik_full_circle_ns,
        carm_ik_over_fk_ratio: carm_ik_ns / carm_fk_ns,
        tolerance: tol,
    })
}
