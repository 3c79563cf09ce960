//! Statics (book §9.2–9.3; spec planning-replication-control.md §3.3–3.4): the joint torques
//! that hold a wrench at the effector, `τ = Jᵀ (f; m)` (Theorem 9.1, eq. 9.37), the wrench
//! that given torques produce (`J^{−T} τ`, or least squares where that is not unique), a
//! force acting away from the Jacobian's point, the worst-case torque over force directions,
//! gear sizing (Example 9.1), and gravity: the payload's wrench at a sensor (§3.3) and the
//! torques that hold a URDF arm's links against gravity.
//!
//! Units are the caller's (the book's examples in N, m, N·m). Jacobians are 6×n with rows
//! `[v; ω]`, as [`crate::kinematics::dh::DhChain::jacobian`] and
//! [`crate::kinematics::JointTree::point_jacobian`] build them.

use nalgebra::{DMatrix, DVector, Point3, Vector3};

use super::chain::{JointTree, KinError};

/// A force and a moment acting at one point (N, N·m), in the Jacobian's (base) frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wrench {
    /// Force f.
    pub force: Vector3<f64>,
    /// Moment m.
    pub moment: Vector3<f64>,
}

impl Wrench {
    /// A pure force.
    pub fn force(f: Vector3<f64>) -> Self {
        Self {
            force: f,
            moment: Vector3::zeros(),
        }
    }

    /// The same load taken to act at the Jacobian's point `p` when its force acts at `q`
    /// (spec §3.4.3 [X]): `m' = m + (q − p) × f`.
    pub fn moved_to(&self, q: &Point3<f64>, p: &Point3<f64>) -> Self {
        Self {
            force: self.force,
            moment: self.moment + (q - p).cross(&self.force),
        }
    }

    /// `(f; m)` as one 6-vector.
    pub fn stacked(&self) -> DVector<f64> {
        DVector::from_iterator(6, self.force.iter().chain(self.moment.iter()).copied())
    }
}

/// Errors of the statics queries.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StaticsError {
    /// The Jacobian is not 6×n or the torque vector does not have n entries.
    #[error("a Jacobian of 6×{cols} does not fit {what} of length {len}")]
    Shape {
        /// Columns of the Jacobian.
        cols: usize,
        /// What did not fit.
        what: &'static str,
        /// Its length.
        len: usize,
    },
    /// A value is NaN or infinite.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
}

/// Theorem 9.1 / eq. 9.37: the joint torques (forces, for prismatic joints) that balance the
/// wrench `w` at the effector point of `jacobian`: `τ = Jᵀ (f; m)`.
pub fn joint_torques(jacobian: &DMatrix<f64>, w: &Wrench) -> Result<DVector<f64>, StaticsError> {
    if jacobian.nrows() != 6 {
        return Err(StaticsError::Shape {
            cols: jacobian.ncols(),
            what: "a Jacobian's rows",
            len: jacobian.nrows(),
        });
    }
    Ok(jacobian.transpose() * w.stacked())
}

/// The effector wrench that joint torques `tau` produce (spec §3.4.3 use 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchFromTorques {
    /// The wrench: `J^{−T} τ` where J is square and regular, else the least-squares one of
    /// smallest norm.
    pub wrench: Wrench,
    /// J is square and regular, so the wrench is the only one.
    pub unique: bool,
    /// `‖Jᵀ w − τ‖`: 0 when the torques are reachable by some wrench (a redundant arm's
    /// torques need not be).
    pub residual: f64,
}

/// Spec §3.4.3 use 2: the wrench that the torques `tau` hold at the effector. Singular values
/// below `1e-12 · σ_max` count as zero (a singular pose has directions no torque resists).
pub fn wrench_from_torques(
    jacobian: &DMatrix<f64>,
    tau: &DVector<f64>,
) -> Result<WrenchFromTorques, StaticsError> {
    if jacobian.nrows() != 6 || tau.len() != jacobian.ncols() {
        return Err(StaticsError::Shape {
            cols: jacobian.ncols(),
            what: "the torques",
            len: tau.len(),
        });
    }
    if jacobian.iter().chain(tau.iter()).any(|v| !v.is_finite()) {
        return Err(StaticsError::NotFinite("the Jacobian or the torques"));
    }
    let jt = jacobian.transpose();
    let svd = jt.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let tol = 1e-12 * smax.max(f64::MIN_POSITIVE);
    let rank = svd.singular_values.iter().filter(|s| **s > tol).count();
    let w = svd
        .solve(tau, tol)
        .map_err(|_| StaticsError::NotFinite("the least-squares wrench"))?;
    let residual = (&jt * &w - tau).norm();
    let wrench = Wrench {
        force: Vector3::new(w[0], w[1], w[2]),
        moment: Vector3::new(w[3], w[4], w[5]),
    };
    Ok(WrenchFromTorques {
        wrench,
        unique: jacobian.ncols() == 6 && rank == 6,
        residual,
    })
}

/// Spec §3.4.3 use 3: the largest `|τ_i|` a force of magnitude ≤ `f_max` can ask of each
/// joint over all directions (Cauchy–Schwarz: `f_max · ‖J_v,i‖`; the same over a closed
/// hemisphere of directions).
pub fn worst_case_torques(jacobian: &DMatrix<f64>, f_max: f64) -> Vec<f64> {
    (0..jacobian.ncols())
        .map(|i| f_max * jacobian.fixed_view::<3, 1>(0, i).norm())
        .collect()
}

/// Book Example 9.1 (spec TV-38): the smallest gear ratio at which a motor of torque
/// `motor_torque` gives the joint torque `joint_torque`.
pub fn gear_ratio(joint_torque: f64, motor_torque: f64) -> f64 {
    joint_torque.abs() / motor_torque
}

/// Spec §3.3: the wrench that gravity `g` exerts on a payload of mass `mass` with its centre
/// of mass at `centre`, about the sensor point `sensor` (world frame): `f = m g`,
/// `m = (c − o) × m g`.
pub fn payload_gravity_wrench(
    mass: f64,
    centre: &Point3<f64>,
    sensor: &Point3<f64>,
    g: &Vector3<f64>,
) -> Wrench {
    let f = g * mass;
    Wrench {
        force: f,
        moment: (centre - sensor).cross(&f),
    }
}

/// One link's mass and where its centre of mass is in the link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkMass {
    /// The link's index in the tree.
    pub link: usize,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub centre: Point3<f64>,
}

/// The joint torques that hold the links of `tree` at `q` against gravity `g` (what a drive
/// adds for gravity compensation, book §9.2): `τ = −Σ_links J_v(c_link)ᵀ m_link g`, each
/// Jacobian taken at the link's centre of mass (Theorem 9.1 applied per link). Root-frame
/// vectors; `g` in the root frame.
pub fn gravity_holding_torques(
    tree: &JointTree,
    q: &[f64],
    links: &[LinkMass],
    g: &Vector3<f64>,
) -> Result<DVector<f64>, KinError> {
    let poses = tree.link_poses(q)?;
    let mut tau = DVector::zeros(tree.dof);
    for l in links {
        if l.mass == 0.0 || l.link >= poses.len() {
            continue;
        }
        let c = poses[l.link] * l.centre;
        let j = tree.point_jacobian_at(&poses, l.link, &c);
        tau -= j.fixed_rows::<3>(0).transpose() * (g * l.mass);
    }
    Ok(tau)
}

impl JointTree {
    /// The geometric Jacobian (book Theorem 4.1, eq. 4.55) of a point fixed on link `link`,
    /// given in that link's frame, at joint values `q`: 6×dof, rows `[v; ω]` in the root
    /// frame; column i of a revolute joint on the path from the root is
    /// `(z_i × (p − o_i); z_i)` with `z_i` its axis and `o_i` a point on it, of a prismatic
    /// joint `(z_i; 0)`, and zero for joints that do not move the link. This is the Jacobian of
    /// any URDF arm, not only of a DH chain.
    pub fn point_jacobian(
        &self,
        q: &[f64],
        link: usize,
        point_in_link: &Point3<f64>,
    ) -> Result<DMatrix<f64>, KinError> {
        let poses = self.link_poses(q)?;
        let p = poses
            .get(link)
            .map_or(Point3::origin(), |pose| pose * point_in_link);
        Ok(self.point_jacobian_at(&poses, link, &p))
    }

    /// [`Self::point_jacobian`] from link poses already computed, for the root-frame point `p`.
    pub fn point_jacobian_at(
        &self,
        poses: &[nalgebra::Isometry3<f64>],
        link: usize,
        p: &Point3<f64>,
    ) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(6, self.dof);
        let mut at = link;
        // Walk up from the link to the root: each joint whose child is on the path moves it.
        while let Some(joint) = self.joints.iter().find(|jt| jt.child == at) {
            if let Some(col) = joint.dof {
                let frame = poses[joint.parent] * joint.parent_from_joint;
                let z = frame.rotation * joint.axis.into_inner();
                let (v, w) = match joint.kind {
                    super::chain::JointKind::Revolute => {
                        (z.cross(&(p - Point3::from(frame.translation.vector))), z)
                    }
                    super::chain::JointKind::Prismatic => (z, Vector3::zeros()),
                    super::chain::JointKind::Fixed => (Vector3::zeros(), Vector3::zeros()),
                };
                j.fixed_view_mut::<3, 1>(0, col).copy_from(&v);
                j.fixed_view_mut::<3, 1>(3, col).copy_from(&w);
            }
            if joint.parent == at {
                break;
            }
            at = joint.parent;
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::arm6::Elbow6;
    use crate::kinematics::arm7::Lbr7;
    use crate::kinematics::dh::{DhChain, DhRow};
    use crate::kinematics::{JointKind, TreeJoint};
    use approx::assert_relative_eq;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    /// A planar chain of revolute joints about z with links `l` along x (eq. 4.27 / 4.67).
    fn planar(l: &[f64]) -> DhChain {
        DhChain::new(
            l.iter()
                .map(|&a| DhRow::revolute_deg(0.0, a, 0.0, 0.0))
                .collect(),
        )
    }

    fn planar_tau(l: &[f64], theta_deg: &[f64], f: [f64; 2]) -> Vec<f64> {
        let q: Vec<f64> = theta_deg.iter().map(|t| t.to_radians()).collect();
        let j = planar(l).jacobian(&q).unwrap();
        joint_torques(&j, &Wrench::force(Vector3::new(f[0], f[1], 0.0)))
            .unwrap()
            .iter()
            .copied()
            .collect()
    }

    fn close(a: &[f64], b: &[f64], eps: f64) {
        assert_eq!(a.len(), b.len(), "{a:?} vs {b:?}");
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= eps, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn tv_32_two_link_torques() {
        close(
            &planar_tau(&[1.0, 1.0], &[0.0, 90.0], [1.0, 0.0]),
            &[-1.0, -1.0],
            1e-12,
        );
        close(
            &planar_tau(&[1.0, 1.0], &[0.0, 0.0], [0.0, 1.0]),
            &[2.0, 1.0],
            1e-12,
        );
        close(
            &planar_tau(&[1.0, 1.0], &[90.0, 0.0], [1.0, 0.0]),
            &[-2.0, -1.0],
            1e-12,
        );
        close(
            &planar_tau(&[1.0, 1.0], &[0.0, 90.0], [0.0, 1.0]),
            &[1.0, 0.0],
            1e-12,
        );
        close(
            &planar_tau(&[0.5, 0.3], &[30.0, 60.0], [3.0, -2.0]),
            &[-2.516025, -0.900000],
            1e-6,
        );
        // Eq. 9.9–9.11 by cross products: τ1 = ((r1 + r2) × f)_z, τ2 = (r2 × f)_z.
        let (t1, t2) = (30f64.to_radians(), 60f64.to_radians());
        let r1 = Vector3::new(0.5 * t1.cos(), 0.5 * t1.sin(), 0.0);
        let r2 = Vector3::new(0.3 * (t1 + t2).cos(), 0.3 * (t1 + t2).sin(), 0.0);
        let f = Vector3::new(3.0, -2.0, 0.0);
        close(
            &planar_tau(&[0.5, 0.3], &[30.0, 60.0], [3.0, -2.0]),
            &[(r1 + r2).cross(&f).z, r2.cross(&f).z],
            1e-12,
        );
    }

    /// Remark 9.2: a force in the effector frame, `τ = A R(θ12) ᴱf`, and A R(θ12) equals
    /// `[[l1 s2, l2 + l1 c2], [0, l2]]` (eq. 9.17–9.18, typo A-9 resolved).
    #[test]
    fn tv_33_tv_34_force_in_the_effector_frame() {
        for (th, l, expect) in [
            ([0.3, 0.7], [1.2, 0.8], [[0.773061, 1.717811], [0.0, 0.8]]),
            ([1.0, -0.4], [1.0, 1.0], [[-0.389418, 1.921061], [0.0, 1.0]]),
        ] {
            let chain = planar(&l);
            let j = chain.jacobian(&th).unwrap();
            let r = chain.fk(&th).unwrap().rotation;
            for (col, ef) in [Vector3::x(), Vector3::y()].iter().enumerate() {
                let tau = joint_torques(&j, &Wrench::force(r * ef)).unwrap();
                for row in 0..2 {
                    assert!((tau[row] - expect[row][col]).abs() < 1e-6, "{th:?}");
                }
                let s2 = th[1].sin();
                let c2 = th[1].cos();
                let closed = [[l[0] * s2, l[1] + l[0] * c2], [0.0, l[1]]];
                for row in 0..2 {
                    assert_relative_eq!(tau[row], closed[row][col], epsilon = 1e-12);
                }
            }
        }
        // TV-34: θ = (0, 90°), ᴱf = (1, 0) → ᴮf = (0, 1) → τ = (1, 0).
        let chain = planar(&[1.0, 1.0]);
        let q = [0.0, 90f64.to_radians()];
        let bf = chain.fk(&q).unwrap().rotation * Vector3::x();
        assert_relative_eq!(bf, Vector3::y(), epsilon = 1e-12);
        let tau = joint_torques(&chain.jacobian(&q).unwrap(), &Wrench::force(bf)).unwrap();
        close(tau.as_slice(), &[1.0, 0.0], 1e-12);
    }

    #[test]
    fn tv_35_planar_three_link() {
        close(
            &planar_tau(&[1.0, 1.0, 1.0], &[0.0, 90.0, 90.0], [1.0, 0.0]),
            &[-1.0, -1.0, 0.0],
            1e-12,
        );
        let th = [0.2f64, 0.5, -0.3];
        let deg: Vec<f64> = th.iter().map(|t| t.to_degrees()).collect();
        close(
            &planar_tau(&[1.0, 0.8, 0.5], &deg, [2.0, -1.0]),
            &[-3.869976, -2.492571, -0.849949],
            1e-6,
        );
        // A planar moment m_z adds m_z to every τ_i (the J_ω row is (1, 1, 1)).
        let j = planar(&[1.0, 0.8, 0.5]).jacobian(&th).unwrap();
        let w = Wrench {
            force: Vector3::new(2.0, -1.0, 0.0),
            moment: Vector3::new(0.0, 0.0, 0.7),
        };
        let with_m = joint_torques(&j, &w).unwrap();
        let without = joint_torques(&j, &Wrench::force(w.force)).unwrap();
        for i in 0..3 {
            assert_relative_eq!(with_m[i] - without[i], 0.7, epsilon = 1e-12);
        }
    }

    fn joint(kind: JointKind, parent: usize, axis: Vector3<f64>, origin: [f64; 3]) -> TreeJoint {
        TreeJoint {
            name: format!("j{parent}"),
            kind,
            parent,
            child: parent + 1,
            parent_from_joint: Isometry3::from_parts(
                Translation3::new(origin[0], origin[1], origin[2]),
                UnitQuaternion::identity(),
            ),
            axis: nalgebra::Unit::new_normalize(axis),
            dof: (kind != JointKind::Fixed).then_some(parent),
        }
    }

    /// Ex. 9.2 on a URDF-style tree: a revolute joint about z, then a prismatic joint along
    /// the link's x: p = d (cos θ, sin θ).
    #[test]
    fn tv_36_prismatic_joint_force() {
        let tree = JointTree {
            links: vec!["base".into(), "l1".into(), "l2".into()],
            joints: vec![
                joint(JointKind::Revolute, 0, Vector3::z(), [0.0; 3]),
                joint(JointKind::Prismatic, 1, Vector3::x(), [0.0; 3]),
            ],
            dof: 2,
        };
        let q = [30f64.to_radians(), 0.5];
        let j = tree.point_jacobian(&q, 2, &Point3::origin()).unwrap();
        let tau = joint_torques(&j, &Wrench::force(Vector3::new(2.0, 1.0, 0.0))).unwrap();
        close(tau.as_slice(), &[-0.066987, 2.232051], 1e-6);
        // A Cartesian PPP stage: the joint forces are the force's components.
        let stage = JointTree {
            links: vec!["b".into(), "x".into(), "y".into(), "z".into()],
            joints: vec![
                joint(JointKind::Prismatic, 0, Vector3::x(), [0.0; 3]),
                joint(JointKind::Prismatic, 1, Vector3::y(), [0.0; 3]),
                joint(JointKind::Prismatic, 2, Vector3::z(), [0.0; 3]),
            ],
            dof: 3,
        };
        let j = stage
            .point_jacobian(&[0.1, -0.2, 0.3], 3, &Point3::new(0.05, 0.0, 0.0))
            .unwrap();
        let f = Vector3::new(1.5, -2.5, 4.0);
        close(
            joint_torques(&j, &Wrench::force(f)).unwrap().as_slice(),
            f.as_slice(),
            1e-12,
        );
    }

    fn elbow6() -> Elbow6 {
        Elbow6 {
            a2: 0.4,
            d4: 0.4,
            d6: 0.074,
        }
    }

    fn lbr7() -> Lbr7 {
        Lbr7 {
            d1: 0.34,
            d3: 0.4,
            d5: 0.4,
            d7: 0.111,
        }
    }

    fn deg(q: &[f64]) -> Vec<f64> {
        q.iter().map(|v| v.to_radians()).collect()
    }

    #[test]
    fn tv_37_six_joint_elbow() {
        let chain = elbow6().chain();
        let q = deg(&[10.0, -30.0, 45.0, 20.0, 60.0, 0.0]);
        let p = chain.fk(&q).unwrap().translation.vector;
        close(p.as_slice(), &[0.506012, 0.111480, 0.606523], 1e-6);
        let j = chain.jacobian(&q).unwrap();
        let tau = joint_torques(&j, &Wrench::force(Vector3::new(0.0, 50.0, 0.0))).unwrap();
        close(
            tau.as_slice(),
            &[25.300611, 5.266083, 3.529601, 2.781485, 0.770702, 0.0],
            1e-6,
        );
        let w = Wrench {
            force: Vector3::new(10.0, -20.0, 30.0),
            moment: Vector3::new(1.0, 2.0, -0.5),
        };
        close(
            joint_torques(&j, &w).unwrap().as_slice(),
            &[
                -11.735049, -9.867872, -0.750590, -1.393668, -1.086580, 1.615306,
            ],
            1e-6,
        );
        let q0 = [0.0; 6];
        close(
            chain.fk(&q0).unwrap().translation.vector.as_slice(),
            &[0.4, 0.0, 0.474],
            1e-12,
        );
        let j0 = chain.jacobian(&q0).unwrap();
        let t = |f: [f64; 3], m: [f64; 3]| {
            joint_torques(
                &j0,
                &Wrench {
                    force: Vector3::from(f),
                    moment: Vector3::from(m),
                },
            )
            .unwrap()
        };
        close(
            t([50.0, 0.0, 0.0], [0.0; 3]).as_slice(),
            &[0.0, 23.7, 23.7, 0.0, 3.7, 0.0],
            1e-9,
        );
        close(
            t([0.0, 0.0, 50.0], [0.0; 3]).as_slice(),
            &[0.0, -20.0, 0.0, 0.0, 0.0, 0.0],
            1e-9,
        );
        close(
            t([0.0; 3], [0.0, 0.0, 1.0]).as_slice(),
            &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            1e-12,
        );
    }

    #[test]
    fn tv_37_seven_joint_arm() {
        let chain = lbr7().chain();
        let q = deg(&[0.0, 30.0, 0.0, -60.0, 0.0, 45.0, 0.0]);
        close(
            chain.fk(&q).unwrap().translation.vector.as_slice(),
            &[0.028729, 0.0, 1.140038],
            1e-6,
        );
        let j = chain.jacobian(&q).unwrap();
        let t = |w: Wrench| joint_torques(&j, &w).unwrap();
        close(
            t(Wrench::force(Vector3::new(50.0, 0.0, 0.0))).as_slice(),
            &[0.0, 40.001904, 0.0, 22.681396, 0.0, 5.360888, 0.0],
            1e-6,
        );
        close(
            t(Wrench::force(Vector3::new(0.0, 0.0, -50.0))).as_slice(),
            &[0.0, 1.436446, 0.0, -8.563554, 0.0, 1.436446, 0.0],
            1e-6,
        );
        close(
            t(Wrench {
                force: Vector3::new(10.0, -20.0, 30.0),
                moment: Vector3::new(1.0, 2.0, -0.5),
            })
            .as_slice(),
            &[
                -1.074578, 9.138513, 7.569769, 11.674412, -2.502790, 2.210310, -0.224144,
            ],
            1e-6,
        );
    }

    /// TV-37 properties 1–3 on random configurations of both arms (fixed seed): J_v is the
    /// central difference of p_n(q), virtual work `τ·δq = f·δp`, the last joint's force torque
    /// is zero; and property 4: the worst case over directions stays below the closed-form
    /// bounds, which a stretched pose reaches.
    #[test]
    fn tv_37_properties_on_random_poses() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(37);
        let arms: [(DhChain, Vec<f64>); 2] = [
            (elbow6().chain(), vec![43.70, 43.70, 23.70, 3.70, 3.70, 0.0]),
            (
                lbr7().chain(),
                vec![45.55, 45.55, 25.55, 25.55, 5.55, 5.55, 0.0],
            ),
        ];
        for (chain, bound) in &arms {
            let n = chain.dof();
            for _ in 0..50 {
                let q: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
                let j = chain.jacobian(&q).unwrap();
                let h = 1e-6;
                for i in 0..n {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[i] += h;
                    qm[i] -= h;
                    let d = (chain.fk(&qp).unwrap().translation.vector
                        - chain.fk(&qm).unwrap().translation.vector)
                        / (2.0 * h);
                    assert_relative_eq!(d, j.fixed_view::<3, 1>(0, i).into_owned(), epsilon = 1e-7);
                }
                let f = Vector3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                );
                let tau = joint_torques(&j, &Wrench::force(f)).unwrap();
                let dq: Vec<f64> = (0..n).map(|_| rng.random_range(-1e-6..1e-6)).collect();
                let qd: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + b).collect();
                let dp = chain.fk(&qd).unwrap().translation.vector
                    - chain.fk(&q).unwrap().translation.vector;
                let work_joint: f64 = tau.iter().zip(&dq).map(|(t, d)| t * d).sum();
                assert!((work_joint - f.dot(&dp)).abs() < 1e-9, "virtual work");
                assert!(tau[n - 1].abs() < 1e-12, "last joint");
                for (w, b) in worst_case_torques(&j, 50.0).iter().zip(bound) {
                    assert!(*w <= b + 1e-9, "{w} > {b}");
                }
            }
            // Stretched along the shoulder's normal: J1, J2 reach the full-length bound.
            let worst = worst_case_torques(&chain.jacobian(&vec![0.0; n]).unwrap(), 50.0);
            assert!(worst.iter().zip(bound).all(|(w, b)| *w <= b + 1e-9));
            assert!(worst[n - 1].abs() < 1e-12);
        }
        // The six-joint arm reaches J2 = 50 (a2 + d4 + d6) when the arm is straight.
        let six = elbow6().chain();
        let straight = deg(&[0.0, 0.0, 90.0, 0.0, 0.0, 0.0]);
        let w = worst_case_torques(&six.jacobian(&straight).unwrap(), 50.0);
        assert_relative_eq!(w[1], 43.70, epsilon = 1e-9);
        assert_relative_eq!(w[2], 23.70, epsilon = 1e-9);
        // J5's axis is always normal to the tool axis (d6 from p6); J4's reaches d6 when
        // the wrist is bent 90°.
        assert_relative_eq!(w[4], 3.70, epsilon = 1e-9);
        let bent = deg(&[0.0, 0.0, 90.0, 0.0, 90.0, 0.0]);
        let w = worst_case_torques(&six.jacobian(&bent).unwrap(), 50.0);
        assert_relative_eq!(w[3], 3.70, epsilon = 1e-9);
    }

    #[test]
    fn tv_38_gear_sizing() {
        assert_relative_eq!(gear_ratio(39.07, 60.0), 0.651, epsilon = 1e-3);
        assert!((39.07f64 / 60.0 - 0.6512).abs() < 1e-3);
        assert_relative_eq!(32.29 / 60.0, 0.538, epsilon = 1e-3);
        assert!((gear_ratio(39.07, 0.5) - 78.14).abs() < 0.01);
        assert!((gear_ratio(32.29, 0.5) - 64.58).abs() < 0.01);
    }

    #[test]
    fn wrench_from_torques_inverts_the_six_joint_arm_and_flags_the_redundant_one() {
        let six = elbow6().chain();
        let q = deg(&[10.0, -30.0, 45.0, 20.0, 60.0, 0.0]);
        let j = six.jacobian(&q).unwrap();
        let w = Wrench {
            force: Vector3::new(10.0, -20.0, 30.0),
            moment: Vector3::new(1.0, 2.0, -0.5),
        };
        let tau = joint_torques(&j, &w).unwrap();
        let back = wrench_from_torques(&j, &tau).unwrap();
        assert!(back.unique);
        assert_relative_eq!(back.wrench.force, w.force, epsilon = 1e-9);
        assert_relative_eq!(back.wrench.moment, w.moment, epsilon = 1e-9);
        assert!(back.residual < 1e-9);
        // At q = 0 the wrist is singular: least squares, not unique.
        let j0 = six.jacobian(&[0.0; 6]).unwrap();
        let tau0 = joint_torques(&j0, &Wrench::force(Vector3::new(50.0, 0.0, 0.0))).unwrap();
        let back0 = wrench_from_torques(&j0, &tau0).unwrap();
        assert!(!back0.unique);
        assert!(back0.residual < 1e-9);
        // Seven joints: a wrench is found for torques it produced, flagged not unique.
        let seven = lbr7().chain();
        let q7 = deg(&[5.0, 30.0, -10.0, -60.0, 20.0, 45.0, 10.0]);
        let j7 = seven.jacobian(&q7).unwrap();
        let tau7 = joint_torques(&j7, &w).unwrap();
        let back7 = wrench_from_torques(&j7, &tau7).unwrap();
        assert!(!back7.unique);
        assert_relative_eq!(back7.wrench.force, w.force, epsilon = 1e-8);
        // Bad input is an error, not a panic.
        assert!(wrench_from_torques(&j7, &DVector::zeros(6)).is_err());
        let mut bad = tau7.clone();
        bad[0] = f64::NAN;
        assert!(wrench_from_torques(&j7, &bad).is_err());
    }

    #[test]
    fn force_away_from_the_jacobian_point_adds_its_moment() {
        let chain = elbow6().chain();
        let q = deg(&[10.0, -30.0, 45.0, 20.0, 60.0, 0.0]);
        let p = Point3::from(chain.fk(&q).unwrap().translation.vector);
        let tip = chain.fk(&q).unwrap() * Point3::new(0.0, 0.0, 0.1);
        let f = Wrench::force(Vector3::new(3.0, -4.0, 5.0));
        let at_p = f.moved_to(&tip, &p);
        let mut tool = chain.clone();
        tool.tool = Isometry3::translation(0.0, 0.0, 0.1);
        let direct = joint_torques(&tool.jacobian(&q).unwrap(), &f).unwrap();
        let moved = joint_torques(&chain.jacobian(&q).unwrap(), &at_p).unwrap();
        assert_relative_eq!(direct, moved, epsilon = 1e-12);
    }

    #[test]
    fn tree_jacobian_matches_the_dh_jacobian_and_holds_gravity() {
        // The DH chain of the seven-joint arm as a URDF-style tree (each joint at the DH
        // frame of its parent row, rotating about z): its point Jacobian is the DH one.
        let arm = lbr7().chain();
        let q = deg(&[5.0, 30.0, -10.0, -60.0, 20.0, 45.0, 10.0]);
        let mut joints = Vec::new();
        for (i, row) in arm.rows.iter().enumerate() {
            let mut j = joint(JointKind::Revolute, i, Vector3::z(), [0.0; 3]);
            j.parent_from_joint = if i == 0 {
                Isometry3::identity()
            } else {
                let r = &arm.rows[i - 1];
                crate::kinematics::dh::dh_transform(r.alpha, r.a, r.d, 0.0)
            };
            let _ = row;
            joints.push(j);
        }
        let last = &arm.rows[arm.rows.len() - 1];
        joints.push(TreeJoint {
            parent_from_joint: crate::kinematics::dh::dh_transform(last.alpha, last.a, last.d, 0.0),
            ..joint(JointKind::Fixed, 7, Vector3::z(), [0.0; 3])
        });
        let tree = JointTree {
            links: (0..9).map(|i| format!("l{i}")).collect(),
            joints,
            dof: 7,
        };
        let flange = tree.link_poses(&q).unwrap()[8];
        assert_relative_eq!(flange, arm.fk(&q).unwrap(), epsilon = 1e-12);
        let jt = tree.point_jacobian(&q, 8, &Point3::origin()).unwrap();
        assert_relative_eq!(jt, arm.jacobian(&q).unwrap(), epsilon = 1e-12);
        // Gravity: the holding torques equal the negative virtual work of the links' weight,
        // by central differences of the potential energy V = −Σ m g·c.
        let masses: Vec<LinkMass> = (1..9)
            .map(|l| LinkMass {
                link: l,
                mass: 1.0 + l as f64 * 0.5,
                centre: Point3::new(0.01 * l as f64, -0.02, 0.05),
            })
            .collect();
        let g = Vector3::new(0.0, 0.0, -9.81);
        let tau = gravity_holding_torques(&tree, &q, &masses, &g).unwrap();
        let energy = |q: &[f64]| -> f64 {
            let poses = tree.link_poses(q).unwrap();
            masses
                .iter()
                .map(|m| -m.mass * g.dot(&(poses[m.link] * m.centre).coords))
                .sum()
        };
        for i in 0..7 {
            let h = 1e-6;
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += h;
            qm[i] -= h;
            let dv = (energy(&qp) - energy(&qm)) / (2.0 * h);
            assert!((tau[i] - dv).abs() < 1e-6, "joint {i}: {} vs {dv}", tau[i]);
        }
        // TV-31's payload, about its own centre: a pure force m g.
        let w = payload_gravity_wrench(1.0, &Point3::new(0.1, 0.0, 0.0), &Point3::origin(), &g);
        assert_relative_eq!(w.force, g, epsilon = 1e-12);
        assert_relative_eq!(w.moment, Vector3::new(0.0, 0.981, 0.0), epsilon = 1e-12);
    }
}
