//! The book's Denavit–Hartenberg convention and serial chains built from DH tables
//! (§2.5, Table 2.1, eq. 2.28–2.31; spec kinematics.md §2, §5).

use nalgebra::{DMatrix, Isometry3, Matrix3, Matrix4, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::{IkError, KinError};
use crate::math::rotation::skew;

/// What a DH row moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DhJoint {
    /// θ_i = q_i + θ_offset.
    Revolute,
    /// d_i = q_i + d_offset.
    Prismatic,
    /// A constant row (the book's row "G", C-arm row 3).
    Fixed,
}

/// One row `(α_i, a_i, d_i, θ_i)` of a DH table (Table 2.1). For a revolute row `theta` is the
/// offset added to q_i; for a prismatic row `d` is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhRow {
    /// Twist α_i (rad).
    pub alpha: f64,
    /// Link length a_i.
    pub a: f64,
    /// Offset d_i (or its constant part).
    pub d: f64,
    /// Angle θ_i (or its constant part).
    pub theta: f64,
    /// Which parameter is the joint variable.
    pub joint: DhJoint,
}

impl DhRow {
    /// A revolute row with angles in degrees, as the book's tables print them.
    pub fn revolute_deg(alpha_deg: f64, a: f64, d: f64, theta_offset_deg: f64) -> Self {
        Self {
            alpha: alpha_deg.to_radians(),
            a,
            d,
            theta: theta_offset_deg.to_radians(),
            joint: DhJoint::Revolute,
        }
    }

    /// A prismatic row with angles in degrees.
    pub fn prismatic_deg(alpha_deg: f64, a: f64, d_offset: f64, theta_deg: f64) -> Self {
        Self {
            alpha: alpha_deg.to_radians(),
            a,
            d: d_offset,
            theta: theta_deg.to_radians(),
            joint: DhJoint::Prismatic,
        }
    }

    /// A constant row with angles in degrees.
    pub fn fixed_deg(alpha_deg: f64, a: f64, d: f64, theta_deg: f64) -> Self {
        Self {
            alpha: alpha_deg.to_radians(),
            a,
            d,
            theta: theta_deg.to_radians(),
            joint: DhJoint::Fixed,
        }
    }

    /// `^{i−1}M_i` at joint value q (ignored for fixed rows).
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        let (theta, d) = match self.joint {
            DhJoint::Revolute => (self.theta + q, self.d),
            DhJoint::Prismatic => (self.theta, self.d + q),
            DhJoint::Fixed => (self.theta, self.d),
        };
        dh_transform(self.alpha, self.a, d, theta)
    }
}

/// `T(0,0,d) · R(z,θ) · T(a,0,0) · R(x,α)` (eq. 2.29), as an isometry.
pub fn dh_transform(alpha: f64, a: f64, d: f64, theta: f64) -> Isometry3<f64> {
    let (st, ct) = theta.sin_cos();
    Isometry3::from_parts(
        Translation3::new(a * ct, a * st, d),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

/// The expanded DH matrix of eq. 2.31.
pub fn dh_matrix(alpha: f64, a: f64, d: f64, theta: f64) -> Matrix4<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix4::new(
        ct,
        -ca * st,
        sa * st,
        a * ct,
        st,
        ca * ct,
        -sa * ct,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// A serial robot: `T_base · ⁰M_1(q_1) ⋯ ^{n−1}M_n(q_n) · T_tool` (spec §0 "model layering").
#[derive(Clone, Debug, PartialEq)]
pub struct DhChain {
    /// The rows; fixed rows take no joint value.
    pub rows: Vec<DhRow>,
    /// `world_from_base` (identity by default).
    pub base: Isometry3<f64>,
    /// `flange_from_tool` (identity by default).
    pub tool: Isometry3<f64>,
}

impl DhChain {
    /// A chain with identity base and tool.
    pub fn new(rows: Vec<DhRow>) -> Self {
        Self {
            rows,
            base: Isometry3::identity(),
            tool: Isometry3::identity(),
        }
    }

    /// Number of joint variables.
    pub fn dof(&self) -> usize {
        self.rows
            .iter()
            .filter(|r| r.joint != DhJoint::Fixed)
            .count()
    }

    fn check(&self, q: &[f64]) -> Result<(), KinError> {
        if q.len() == self.dof() {
            Ok(())
        } else {
            Err(KinError::Dof {
                got: q.len(),
                expected: self.dof(),
            })
        }
    }

    /// Each row's transform `^{i−1}M_i` at its joint value (fixed rows take none).
    fn row_transforms<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = Isometry3<f64>> + 'a {
        let mut k = 0;
        self.rows.iter().map(move |row| {
            let qi = if row.joint == DhJoint::Fixed {
                0.0
            } else {
                k += 1;
                q[k - 1]
            };
            row.transform(qi)
        })
    }

    /// Frames `base · ⁰M_i` for i = 0..rows (index 0 is the base frame itself), without the tool.
    pub fn frames(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>, KinError> {
        self.check(q)?;
        let mut out = Vec::with_capacity(self.rows.len() + 1);
        out.push(self.base);
        let mut m = self.base;
        for t in self.row_transforms(q) {
            m *= t;
            out.push(m);
        }
        Ok(out)
    }

    /// The tool pose `base · ⁰M_n · tool`.
    pub fn fk(&self, q: &[f64]) -> Result<Isometry3<f64>, KinError> {
        self.check(q)?;
        Ok(self.row_transforms(q).fold(self.base, |m, t| m * t) * self.tool)
    }

    /// Geometric Jacobian (Theorem 4.1, eq. 4.57–4.58), 6×n, rows `[v; ω]` in the base
    /// (world) frame, for the effector point at the tool origin: column j of a revolute joint
    /// is `(z_{j−1} × (p − p_{j−1}); z_{j−1})`, of a prismatic joint `(z_{j−1}; 0)`.
    pub fn jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, KinError> {
        let frames = self.frames(q)?;
        let p = (frames[frames.len() - 1] * self.tool).translation.vector;
        let mut j = DMatrix::zeros(6, self.dof());
        let mut col = 0;
        for (i, row) in self.rows.iter().enumerate() {
            if row.joint == DhJoint::Fixed {
                continue;
            }
            let f = &frames[i];
            let z = f.rotation * Vector3::z();
            let (v, w) = match row.joint {
                DhJoint::Revolute => (z.cross(&(p - f.translation.vector)), z),
                _ => (z, Vector3::zeros()),
            };
            j.fixed_view_mut::<3, 1>(0, col).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, col).copy_from(&w);
            col += 1;
        }
        Ok(j)
    }

    /// Incremental (Jacobian) IK (§4.2, Remark 4.2; spec §4.10 [X]): from `q0`, follow `steps`
    /// interpolated poses (linear in position, slerp in rotation) to `goal`, solving
    /// `J dq = (dp; ω)` by damped least squares at each, then refine by Newton steps until
    /// the position error is below `tol_len` and the angle below 1e-12 rad.
    pub fn ik_incremental(
        &self,
        q0: &[f64],
        goal: &Isometry3<f64>,
        steps: usize,
        tol_len: f64,
    ) -> Result<Vec<f64>, IkError> {
        let start = self
            .fk(q0)
            .map_err(|_| IkError::Degenerate("joint vector has the wrong length"))?;
        let mut q = q0.to_vec();
        let step_to = |q: &mut Vec<f64>, target: &Isometry3<f64>| -> Result<(f64, f64), IkError> {
            let now = self
                .fk(q)
                .map_err(|_| IkError::Degenerate("joint vector has the wrong length"))?;
            let dp = target.translation.vector - now.translation.vector;
            let w = (target.rotation * now.rotation.inverse()).scaled_axis();
            let j = self
                .jacobian(q)
                .map_err(|_| IkError::Degenerate("joint vector has the wrong length"))?;
            let mut e = nalgebra::DVector::zeros(6);
            e.fixed_rows_mut::<3>(0).copy_from(&dp);
            e.fixed_rows_mut::<3>(3).copy_from(&w);
            let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * 1e-12;
            let dq = j.transpose()
                * jjt
                    .lu()
                    .solve(&e)
                    .ok_or(IkError::Degenerate("singular Jacobian"))?;
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d;
            }
            Ok((dp.norm(), w.norm()))
        };
        let steps = steps.max(1);
        for k in 1..=steps {
            let f = k as f64 / steps as f64;
            let target = start.lerp_slerp(goal, f);
            step_to(&mut q, &target)?;
        }
        let mut last = (f64::INFINITY, f64::INFINITY);
        for it in 0..100 {
            let now = self
                .fk(&q)
                .map_err(|_| IkError::Degenerate("joint vector has the wrong length"))?;
            let (pe, ae) = (
                (goal.translation.vector - now.translation.vector).norm(),
                goal.rotation.angle_to(&now.rotation),
            );
            if pe < tol_len && ae < 1e-12 {
                return Ok(q);
            }
            last = (pe, ae);
            if it == 99 {
                break;
            }
            step_to(&mut q, goal)?;
        }
        Err(IkError::NotConverged {
            iterations: 100,
            position_error: last.0,
            angle_error_rad: last.1,
        })
    }

    /// The book's component-wise Jacobian (eq. 4.9–4.10, spec §5.2): 12×n partial derivatives
    /// of `(n, o, a, p)` (column-major over the 3×4 block), built from the geometric one:
    /// `∂R/∂θ_j = [z]× R`, `∂p/∂θ_j = z × (p − p_{j−1})`; prismatic: `∂R = 0`, `∂p = z`.
    pub fn componentwise_jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, KinError> {
        let j = self.jacobian(q)?;
        let r: Matrix3<f64> = self.fk(q)?.rotation.to_rotation_matrix().into_inner();
        let mut out = DMatrix::zeros(12, j.ncols());
        for c in 0..j.ncols() {
            let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
            let dr = skew(&w) * r;
            for col in 0..3 {
                for row in 0..3 {
                    out[(3 * col + row, c)] = dr[(row, col)];
                }
            }
            for row in 0..3 {
                out[(9 + row, c)] = j[(row, c)];
            }
        }
        Ok(out)
    }
}
