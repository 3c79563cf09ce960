//! The five-joint C-arm (§3.5, Fig. 1.10, Table 3.2, eq. 3.126–3.142, §4.1): forward
//! kinematics of the beam, geometric inverse kinematics, four-axis line targeting and the
//! compensating motion for CT acquisition (spec kinematics.md §3.7, §4.7–4.8, §5.1).

use nalgebra::{Matrix3, Vector3};

use crate::kinematics::dh::{DhChain, DhRow};
use crate::kinematics::ik::IkError;

/// A C-arm with offsets a4 = |O3O4| and a5 = |O4O5| (isocentric: both 0). Joints
/// (d1, θ2, d3, θ4, θ5): lift, wig-wag, horizontal arm, angulation, orbital rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CArm {
    /// Offset a4.
    pub a4: f64,
    /// Offset a5.
    pub a5: f64,
}

/// Beam geometry of a C-arm pose (frame 5 of Table 3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// O5, the midpoint between source and detector (the beam target point).
    pub center: Vector3<f64>,
    /// u = z5, the beam axis (unit; the detector lies at +u [A], spec K-A27).
    pub axis: Vector3<f64>,
    /// x5.
    pub x5: Vector3<f64>,
    /// y5 = z4, the orbital axis.
    pub orbital_axis: Vector3<f64>,
}

impl Beam {
    /// The x-ray source, `distance` before the beam centre along −u (the book does not say
    /// which end is which; medrob puts the detector at +u [A], spec K-A27).
    pub fn source(&self, distance: f64) -> Vector3<f64> {
        self.center - distance * self.axis
    }

    /// The detector centre, `distance` beyond the beam centre along +u.
    pub fn detector(&self, distance: f64) -> Vector3<f64> {
        self.center + distance * self.axis
    }

    /// Distance of a point from the beam axis (the line through O5 along u).
    pub fn axis_distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.center).cross(&self.axis).norm()
    }
}

/// One inverse solution `[d1, θ2, d3, θ4, θ5]`.
pub type CArmJoints = [f64; 5];

/// The joints of the C-arm that are prismatic (d1, d3).
pub const PRISMATIC: [bool; 5] = [true, false, true, false, false];

/// The largest joint difference of two C-arm solutions (lengths as they are, angles modulo 2π).
pub fn joint_distance(a: &CArmJoints, b: &CArmJoints) -> f64 {
    crate::kinematics::ik::joint_distance(a, b, &PRISMATIC)
}

impl CArm {
    /// Table 3.2 as a DH chain: P R P R R, with θ3 = −90° constant and θ5 offset by +90°.
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::prismatic_deg(0.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::prismatic_deg(0.0, 0.0, 0.0, -90.0),
            DhRow::revolute_deg(90.0, self.a4, 0.0, 0.0),
            DhRow::revolute_deg(90.0, self.a5, 0.0, 90.0),
        ])
    }

    /// Beam frame in closed form (eq. 3.126).
    pub fn beam(&self, q: &CArmJoints) -> Beam {
        let [d1, t2, d3, t4, t5] = *q;
        let (s2, c2) = t2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        let (a4, a5) = (self.a4, self.a5);
        Beam {
            center: Vector3::new(
                -a5 * c2 * s4 * s5 - a5 * s2 * c5 + a4 * c2 * s4 - s2 * d3,
                -a5 * s2 * s4 * s5 + a5 * c2 * c5 + a4 * s2 * s4 + c2 * d3,
                -a5 * c4 * s5 + a4 * c4 + d1,
            ),
            axis: Vector3::new(c2 * s4 * c5 - s2 * s5, s2 * s4 * c5 + c2 * s5, c4 * c5),
            x5: Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5),
            orbital_axis: Vector3::new(-c2 * c4, -s2 * c4, s4),
        }
    }

    /// θ4, θ5 pointing the beam along `u` for a given θ2 (eq. 3.131–3.133 in the robust atan2
    /// form [X]). `branch = +1` is the book's c5 > 0 branch, −1 gives (θ4 + π, π − θ5), the
    /// same axis (spec K-A26/K-A37). u ∥ v (θ5 = ±90°) leaves θ4 free: `theta4_pref`.
    pub fn orientation(
        &self,
        theta2: f64,
        u: &Vector3<f64>,
        branch: i8,
        theta4_pref: f64,
    ) -> (f64, f64, bool) {
        let (s2, c2) = theta2.sin_cos();
        let v = Vector3::new(-s2, c2, 0.0);
        let w = Vector3::new(c2, s2, 0.0);
        let uv = u.dot(&v);
        let perp = (u - uv * v).norm();
        let degenerate = perp < 1e-12;
        let t4 = if degenerate {
            theta4_pref
        } else {
            u.dot(&w).atan2(u.z)
        };
        let t5 = uv.atan2(perp);
        if branch >= 0 {
            (t4, t5, degenerate)
        } else {
            (
                crate::math::wrap_angle(t4 + std::f64::consts::PI),
                crate::math::wrap_angle(std::f64::consts::PI - t5),
                degenerate,
            )
        }
    }

    /// The remaining joints for a given θ2 and orientation, and the residual
    /// `f(θ2) = O3·w` (zero for the right θ2): §4.7 with the signed d3 of K-A26.
    pub fn given_theta2(
        &self,
        p: &Vector3<f64>,
        u: &Vector3<f64>,
        theta2: f64,
        branch: i8,
        theta4_pref: f64,
    ) -> (CArmJoints, f64) {
        let (t4, t5, _) = self.orientation(theta2, u, branch, theta4_pref);
        self.complete(p, theta2, t4, t5)
    }

    /// d1 and d3 for given θ2, θ4, θ5 (eq. 3.134–3.141, signed d3), and the residual O3·w.
    fn complete(&self, p: &Vector3<f64>, theta2: f64, t4: f64, t5: f64) -> (CArmJoints, f64) {
        let (s2, c2) = theta2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        let v = Vector3::new(-s2, c2, 0.0);
        let w = Vector3::new(c2, s2, 0.0);
        let x4 = Vector3::new(c2 * s4, s2 * s4, c4);
        let x5 = Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5);
        let o3 = p - self.a5 * x5 - self.a4 * x4;
        let d1 = o3.z;
        let d3 = (o3 - Vector3::new(0.0, 0.0, d1)).dot(&v);
        ([d1, theta2, d3, t4, t5], o3.dot(&w))
    }

    /// Inverse kinematics: every joint solution placing the beam centre O5 at `p` with axis
    /// along `u`, θ2 in `theta2_range` (rad; the wig-wag limits, or up to the full circle),
    /// both orientation branches, nearest to `theta2_near` first (spec §4.7, K-A26, K-A37).
    ///
    /// θ2 is a root of `f(θ2) = O3·w`. With s4 = (u·w)/c5 this is
    /// `f = p·w + (u·w)(a5 (u·v) − a4)/c5`, and where the beam is almost parallel to the
    /// horizontal arm (|θ5| near 90°) c5 is small and f swings from one sign to the other
    /// within 1e-4 rad or less: a grid steps over such pairs of roots. So the search runs on
    /// `F = (c5 f)² = (p·w)²(u_z² + (u·w)²) − (u·w)²(a5 (u·v) − a4)²`, whose zeros are those
    /// of both branches: a trigonometric polynomial of degree 4 with exact derivative bounds.
    /// Intervals are discarded only where a second-order bound proves F ≠ 0 (so no root is
    /// lost), the rest are refined to 1e-10 rad and each root polished by bisection on F or F′.
    /// Every candidate is kept only if the forward kinematics reproduce the beam (1e-8
    /// relative). The problem is solved in units of the target's scale, so huge or tiny
    /// lengths neither overflow nor lose precision.
    pub fn ik(
        &self,
        p: &Vector3<f64>,
        u: &Vector3<f64>,
        theta2_range: (f64, f64),
        theta2_near: f64,
    ) -> Result<Vec<CArmJoints>, IkError> {
        let finite = p.iter().chain(u.iter()).all(|x| x.is_finite())
            && self.a4.is_finite()
            && self.a5.is_finite()
            && theta2_range.0.is_finite()
            && theta2_range.1.is_finite();
        if !finite {
            return Err(IkError::Degenerate("non-finite target, direction or range"));
        }
        let Some(u) = crate::math::unit_direction(u) else {
            return Err(IkError::Degenerate("zero beam direction"));
        };
        let (lo, hi) = theta2_range;
        if !(lo <= hi) {
            return Err(IkError::NoRoot("empty θ2 range"));
        }
        // Lengths in units of L: the equations are homogeneous in (p, a4, a5).
        let len = p.amax().max(self.a4.abs()).max(self.a5.abs());
        if len == 0.0 {
            return Err(IkError::Degenerate(
                "beam centre on the column axis of an isocentric C-arm",
            ));
        }
        let scaled = CArm {
            a4: self.a4 / len,
            a5: self.a5 / len,
        };
        let ps = p / len;
        let poly = scaled.theta2_polynomial(&ps, &u);
        let roots = if poly.scale() <= 1e-13 {
            // F ≡ 0: every θ2 works (target on the column axis, beam along it).
            vec![theta2_near.clamp(lo, hi)]
        } else {
            let mut r = poly
                .roots_in(lo, hi)
                .ok_or(IkError::NoRoot("θ2 search did not converge"))?;
            // The exact lateral view (u ∥ v at θ2 = atan2(−u_x, u_y)) is a double root of F.
            for t in [(-u.x).atan2(u.y), u.x.atan2(-u.y)] {
                if u.z.abs() < 1e-12 && (lo..=hi).contains(&t) {
                    r.push(t);
                }
            }
            r
        };
        let mut sols: Vec<(CArmJoints, f64)> = Vec::new();
        for t2 in roots {
            for j in scaled.candidates(&ps, &u, t2) {
                let beam = scaled.beam(&j);
                let err = (beam.center - ps)
                    .norm()
                    .max(crate::math::angle_between(&beam.axis, &u));
                if err > 1e-8 {
                    continue;
                }
                match sols.iter_mut().find(|(a, _)| joint_distance(a, &j) < 1e-7) {
                    Some(s) if s.1 > err => *s = (j, err),
                    Some(_) => {}
                    None => sols.push((j, err)),
                }
            }
        }
        if sols.is_empty() {
            return Err(IkError::NoRoot("no θ2 in range places the beam centre"));
        }
        sols.sort_by(|(x, _), (y, _)| {
            (x[1] - theta2_near)
                .abs()
                .total_cmp(&(y[1] - theta2_near).abs())
                .then(y[4].cos().total_cmp(&x[4].cos()))
        });
        Ok(sols
            .into_iter()
            .map(|(mut j, _)| {
                j[0] *= len;
                j[2] *= len;
                j
            })
            .collect())
    }

    /// `F(θ2) = (p·w)²(u_z² + (u·w)²) − (u·w)²(a5 (u·v) − a4)²` as a trigonometric polynomial
    /// (coefficients from 16 samples, exact for degree 4 up to round-off). `u` is unit.
    fn theta2_polynomial(&self, p: &Vector3<f64>, u: &Vector3<f64>) -> TrigPoly4 {
        const N: usize = 16;
        let f = |t: f64| {
            let (s2, c2) = t.sin_cos();
            let pw = p.x * c2 + p.y * s2;
            let uw = u.x * c2 + u.y * s2;
            let uv = -u.x * s2 + u.y * c2;
            let k = self.a5 * uv - self.a4;
            pw * pw * (u.z * u.z + uw * uw) - uw * uw * k * k
        };
        let samples: Vec<(f64, f64)> = (0..N)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / N as f64;
                (t, f(t))
            })
            .collect();
        let mut a = [0.0; 5];
        let mut b = [0.0; 5];
        for (k, (ak, bk)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
            for &(t, v) in &samples {
                let (s, c) = (k as f64 * t).sin_cos();
                *ak += v * c;
                *bk += v * s;
            }
            let norm = if k == 0 { N as f64 } else { N as f64 / 2.0 };
            *ak /= norm;
            *bk /= norm;
        }
        TrigPoly4 {
            a,
            b,
            p: *p,
            u: *u,
            a4: self.a4,
            a5: self.a5,
        }
    }

    /// The joint solutions at a root θ2 of F: both orientation branches where θ4 follows from
    /// u, and where u ∥ v (θ5 = ±90°, θ4 free in the orientation) the θ4 values that satisfy
    /// the position constraint `p·w + s4 (a5 s5 − a4) = 0`. Candidates are checked by the caller.
    fn candidates(&self, p: &Vector3<f64>, u: &Vector3<f64>, theta2: f64) -> Vec<CArmJoints> {
        let (s2, c2) = theta2.sin_cos();
        let w = Vector3::new(c2, s2, 0.0);
        let v = Vector3::new(-s2, c2, 0.0);
        let (uw, uv) = (u.dot(&w), u.dot(&v));
        let perp = u.z.hypot(uw);
        let mut out = Vec::with_capacity(4);
        if perp > 1e-9 {
            for branch in [1i8, -1] {
                out.push(self.given_theta2(p, u, theta2, branch, 0.0).0);
            }
        }
        if perp < 1e-6 {
            let t5 = uv.atan2(perp);
            let k = self.a4 - self.a5 * t5.sin();
            let s4 = p.dot(&w) / k;
            if k != 0.0 && s4.abs() <= 1.0 + 1e-12 {
                let t4 = s4.clamp(-1.0, 1.0).asin();
                for t4 in [t4, crate::math::wrap_angle(std::f64::consts::PI - t4)] {
                    for (t4, t5) in [
                        (t4, t5),
                        (
                            crate::math::wrap_angle(t4 + std::f64::consts::PI),
                            crate::math::wrap_angle(std::f64::consts::PI - t5),
                        ),
                    ] {
                        out.push(self.complete(p, theta2, t4, t5).0);
                    }
                }
            } else if k == 0.0 {
                out.push(self.complete(p, theta2, 0.0, t5).0);
            }
        }
        out
    }

    /// Four-axis line targeting (Example 3.1, eq. 3.142): with θ2 fixed, (d1, d3, θ4, θ5) and
    /// λ such that the beam axis lies on the line through `q` (a point with z = 0) along `u`;
    /// the beam centre is then `q − λu`. Singular when s4·c5 = 0 (det[e_z, v, u] = −s4c5,
    /// spec K-A25), which includes the ordinary vertical C.
    pub fn line_targeting(
        &self,
        u: &Vector3<f64>,
        q: &Vector3<f64>,
        theta2: f64,
    ) -> Result<(CArmJoints, f64), IkError> {
        let u = u.normalize();
        let (t4, t5, deg) = self.orientation(theta2, &u, 1, 0.0);
        if deg {
            return Err(IkError::Degenerate("beam parallel to the angulation axis"));
        }
        let (s2, c2) = theta2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        if (s4 * c5).abs() < 1e-9 {
            return Err(IkError::Degenerate(
                "line parallel to the reachable plane (s4·c5 = 0)",
            ));
        }
        let v = Vector3::new(-s2, c2, 0.0);
        let x4 = Vector3::new(c2 * s4, s2 * s4, c4);
        let x5 = Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5);
        let m = Matrix3::from_columns(&[Vector3::z(), v, u]);
        let rhs = q - self.a4 * x4 - self.a5 * x5;
        let sol = m
            .lu()
            .solve(&rhs)
            .ok_or(IkError::Degenerate("singular line system"))?;
        Ok(([sol.x, theta2, sol.y, t4, t5], sol.z))
    }

    /// Compensating lift and arm motion that keeps O5 at (0, y_p, z_p) while the orbital
    /// joint turns to θ5 = t with angulation α (eq. 4.2, 4.4): returns (d1, d3). For α ≠ 0
    /// the beam centre still drifts along x: see [`Self::isocenter_drift`] (spec K-A24).
    pub fn ct_compensation(&self, t: f64, alpha: f64, y_p: f64, z_p: f64) -> (f64, f64) {
        (
            alpha.cos() * (self.a5 * t.sin() - self.a4) + z_p,
            -self.a5 * t.cos() + y_p,
        )
    }

    /// x-coordinate of O5 during the compensated tilted rotation of [`Self::ct_compensation`]:
    /// `sin α (a4 − a5 sin t)`, which d1 and d3 cannot remove when θ2 = 0 (spec K-A24).
    pub fn isocenter_drift(&self, t: f64, alpha: f64) -> f64 {
        alpha.sin() * (self.a4 - self.a5 * t.sin())
    }
}

/// The C-arm's θ2 equation `F(θ) = a0 + Σ_{k=1..4} (a_k cos kθ + b_k sin kθ)`: its Fourier
/// coefficients bound F″ for the search, while F and F′ are evaluated from the geometry,
/// whose terms are small where F is (the coefficients cancel there and lose the digits that
/// place a root within 1e-12 rad).
#[derive(Clone, Copy, Debug)]
struct TrigPoly4 {
    a: [f64; 5],
    b: [f64; 5],
    p: Vector3<f64>,
    u: Vector3<f64>,
    a4: f64,
    a5: f64,
}

impl TrigPoly4 {
    /// F, F′ at θ, from `p·w`, `u·w`, `u·v` and their derivatives (w′ = v, v′ = −w).
    fn eval(&self, t: f64) -> (f64, f64) {
        let (f, d, _) = self.eval_with_error(t);
        (f, d)
    }

    /// F, F′ and a bound on the round-off of F at θ. The bound follows the terms: where F is
    /// small its terms are too, and two roots 1e-6 rad apart must not drown in a global
    /// round-off level set by the largest coefficient.
    fn eval_with_error(&self, t: f64) -> (f64, f64, f64) {
        let (s2, c2) = t.sin_cos();
        let (p, u) = (&self.p, &self.u);
        let pw = p.x * c2 + p.y * s2;
        let pv = -p.x * s2 + p.y * c2;
        let uw = u.x * c2 + u.y * s2;
        let uv = -u.x * s2 + u.y * c2;
        let k = self.a5 * uv - self.a4;
        let c5sq = u.z * u.z + uw * uw;
        let f = pw * pw * c5sq - uw * uw * k * k;
        let d = 2.0 * pw * pv * c5sq + 2.0 * pw * pw * uw * uv - 2.0 * uw * uv * k * k
            + 2.0 * self.a5 * uw * uw * uw * k;
        let eps = f64::EPSILON;
        let e_pw = eps * (p.x.abs() + p.y.abs());
        let e_uw = eps * (u.x.abs() + u.y.abs());
        let e_k = eps * (self.a5.abs() * (uv.abs() + e_uw) + self.a4.abs());
        let (a, b) = (pw * pw * c5sq, uw * uw * k * k);
        let err = 4.0 * eps * (a + b)
            + 2.0 * pw.abs() * e_pw * c5sq
            + 2.0 * pw * pw * uw.abs() * e_uw
            + 2.0 * uw.abs() * e_uw * k * k
            + 2.0 * uw * uw * k.abs() * e_k;
        (f, d, 4.0 * err + f64::MIN_POSITIVE)
    }

    /// Σ |a_k| + |b_k|: the size of F, for round-off thresholds.
    fn scale(&self) -> f64 {
        self.a.iter().chain(&self.b).map(|x| x.abs()).sum()
    }

    /// Every root in [lo, hi] (None if the search exceeds its budget, which a non-zero
    /// polynomial of degree 4 does not).
    fn roots_in(&self, lo: f64, hi: f64) -> Option<Vec<f64>> {
        let m2: f64 = (1..5)
            .map(|k| (k * k) as f64 * self.a[k].hypot(self.b[k]))
            .sum();
        let mut stack = vec![(lo, hi)];
        let mut leaves: Vec<(f64, f64)> = Vec::new();
        let mut budget = 1_000_000usize;
        while let Some((a, b)) = stack.pop() {
            budget = budget.checked_sub(1)?;
            let w = b - a;
            let m = 0.5 * (a + b);
            let (f, d, tol) = self.eval_with_error(m);
            // Taylor at m: |F(x)| ≥ |F(m)| − |F′(m)| w/2 − max|F″| w²/8 on the interval
            // (the F′ term allows for its own round-off).
            if f.abs() > d.abs() * (0.5 + 1e-12) * w + m2 * w * w / 8.0 + tol {
                continue;
            }
            if w <= 1e-10 {
                leaves.push((a, b));
            } else {
                stack.push((m, b));
                stack.push((a, m));
            }
        }
        leaves.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut clusters: Vec<(f64, f64)> = Vec::new();
        for (a, b) in leaves {
            match clusters.last_mut() {
                Some(last) if a <= last.1 + 1e-12 => last.1 = last.1.max(b),
                _ => clusters.push((a, b)),
            }
        }
        Some(
            clusters
                .into_iter()
                .map(|(a, b)| self.polish(a, b))
                .collect(),
        )
    }

    /// The root in a small interval: bisection on F where it changes sign, else on F′ (a
    /// double root or two roots closer than the interval), else the end with the smaller |F|.
    fn polish(&self, a: f64, b: f64) -> f64 {
        let bisect = |g: &dyn Fn(f64) -> f64| {
            let (mut lo, mut hi) = (a, b);
            let glo = g(lo);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                if (g(mid) < 0.0) == (glo < 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let f = |t: f64| self.eval(t).0;
        let d = |t: f64| self.eval(t).1;
        if f(a) * f(b) < 0.0 {
            bisect(&f)
        } else if d(a) * d(b) < 0.0 {
            bisect(&d)
        } else if f(a).abs() <= f(b).abs() {
            a
        } else {
            b
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};

    fn carm() -> CArm {
        CArm {
            a4: 200.0,
            a5: 150.0,
        }
    }

    fn ten() -> (f64, f64) {
        (-10f64.to_radians(), 10f64.to_radians())
    }

    #[test]
    fn tv_k22_case_a_fk_inverse_and_line() {
        let c = carm();
        let q = [120.0, 0.0, 450.0, 0.35, -0.6];
        let b = c.beam(&q);
        let m = c.chain().fk(&q).unwrap();
        assert_relative_eq!(
            m.translation.vector,
            Vector3::new(97.6217614096, 573.8003422365, 387.4360023728),
            epsilon = 1e-9
        );
        assert_relative_eq!(b.center, m.translation.vector, epsilon = 1e-9);
        assert_relative_eq!(
            b.axis,
            Vector3::new(0.2830057728, -0.5646424734, 0.7752977556),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.x5,
            Vector3::new(0.1936146661, 0.8253356149, 0.530409732),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.orbital_axis,
            Vector3::new(-0.9393727128, 0.0, 0.3428978075),
            epsilon = 1e-9
        );
        let (j, f) = c.given_theta2(&b.center, &b.axis, 0.0, 1, 0.0);
        assert!(f.abs() < 1e-9);
        for (x, y) in j.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
        let lambda0 = -b.center.z / b.axis.z;
        let qline = b.center + lambda0 * b.axis;
        assert_relative_eq!(
            qline,
            Vector3::new(-43.8034193797, 855.9665436546, 0.0),
            epsilon = 1e-8
        );
        let (jl, lambda) = c.line_targeting(&b.axis, &qline, 0.0).unwrap();
        assert_relative_eq!(jl[0], 120.0, epsilon = 1e-9);
        assert_relative_eq!(jl[2], 450.0, epsilon = 1e-9);
        assert_relative_eq!(lambda, -499.7254275285, epsilon = 1e-8);
        assert_relative_eq!(lambda, lambda0, epsilon = 1e-9);
    }

    #[test]
    fn tv_k23_case_b_theta2_root() {
        let c = carm();
        let q = [-80.0, 0.12, 520.0, -0.9, 0.45];
        let b = c.beam(&q);
        assert_relative_eq!(
            b.center,
            Vector3::new(-183.2177737489, 637.7197360882, 3.7651568755),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.axis,
            Vector3::new(-0.7523427414, 0.347399198, 0.5597268947),
            epsilon = 1e-9
        );
        let f = |t: f64| c.given_theta2(&b.center, &b.axis, t, 1, 0.0).1;
        assert_relative_eq!(f(-10f64.to_radians()), -153.222122809, epsilon = 1e-8);
        assert_relative_eq!(f(0.0), -64.563617988, epsilon = 1e-8);
        assert!(f(0.12).abs() < 1e-9);
        assert_relative_eq!(f(10f64.to_radians()), 30.003870351, epsilon = 1e-8);
        let sols = c.ik(&b.center, &b.axis, ten(), 0.0).unwrap();
        let s = sols[0];
        assert_relative_eq!(s[1], 0.12, epsilon = 1e-12);
        for (x, y) in s.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
        let lambda0 = -b.center.z / b.axis.z;
        let qline = b.center + lambda0 * b.axis;
        assert_relative_eq!(
            qline,
            Vector3::new(-178.1569334138, 635.3828598521, 0.0),
            epsilon = 1e-8
        );
        let (jl, lambda) = c.line_targeting(&b.axis, &qline, 0.12).unwrap();
        assert_relative_eq!(jl[0], -80.0, epsilon = 1e-9);
        assert_relative_eq!(jl[2], 520.0, epsilon = 1e-9);
        assert_relative_eq!(lambda, -6.7267749879, epsilon = 1e-8);
    }

    #[test]
    fn source_detector_and_axis_distance() {
        let b = carm().beam(&[120.0, 0.0, 450.0, 0.35, -0.6]);
        assert_relative_eq!(
            (b.detector(500.0) - b.source(500.0)).norm(),
            1000.0,
            epsilon = 1e-9
        );
        assert_relative_eq!(
            (b.detector(500.0) - b.source(500.0)).normalize(),
            b.axis,
            epsilon = 1e-12
        );
        assert!(b.axis_distance(&b.source(300.0)) < 1e-9);
        assert_relative_eq!(
            b.axis_distance(&(b.center + 7.0 * b.x5)),
            7.0,
            epsilon = 1e-9
        );
    }

    #[test]
    fn pt_out_of_reach_targets_are_typed_errors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(33);
        let c = carm();
        for _ in 0..1000 {
            // Beam centres 5–10 m away cannot be reached with d3 ∈ any range inside ±10° wig-wag.
            let ang: f64 = rng.random_range(-3.1..3.1);
            let r: f64 = rng.random_range(5000.0..10000.0);
            let p = Vector3::new(r * ang.cos(), r * ang.sin(), 100.0);
            match c.ik(&p, &Vector3::z(), ten(), 0.0) {
                Ok(sols) => {
                    // Any root found must really place the beam there (the C-arm has no range limit on d3 here).
                    for s in sols {
                        assert!(c.beam(&s).axis_distance(&p) < 1e-6);
                    }
                }
                Err(e) => assert!(matches!(e, IkError::NoRoot(_))),
            }
        }
    }

    #[test]
    fn tv_k23b_orientation_branch() {
        let c = carm();
        let a = c.beam(&[0.0, 0.1, 400.0, 0.5, 0.3]).axis;
        let b = c
            .beam(&[
                0.0,
                0.1,
                400.0,
                0.5 + std::f64::consts::PI,
                std::f64::consts::PI - 0.3,
            ])
            .axis;
        assert_relative_eq!(a, b, epsilon = 1e-12);
        let (t4, t5, _) = c.orientation(0.1, &a, -1, 0.0);
        assert_relative_eq!(c.beam(&[0.0, 0.1, 400.0, t4, t5]).axis, a, epsilon = 1e-12);
    }

    #[test]
    fn tv_k23c_line_system_determinant() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let c = carm();
        for _ in 0..100 {
            let (t2, t4, t5) = (
                rng.random_range(-0.2..0.2),
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.4..1.4),
            );
            let u = c.beam(&[0.0, t2, 400.0, t4, t5]).axis;
            let m =
                Matrix3::from_columns(&[Vector3::z(), Vector3::new(-t2.sin(), t2.cos(), 0.0), u]);
            assert_relative_eq!(m.determinant(), -t4.sin() * t5.cos(), epsilon = 3e-15);
        }
        let u = c.beam(&[0.0, 0.0, 400.0, 0.0, 0.3]).axis;
        assert!(matches!(
            c.line_targeting(&u, &Vector3::new(0.0, 500.0, 0.0), 0.0),
            Err(IkError::Degenerate(_))
        ));
    }

    #[test]
    fn tv_k24_tv_k25_ct_motion() {
        let c = carm();
        for k in 0..=36 {
            let t = (10.0 * k as f64).to_radians();
            let (d1, d3) = c.ct_compensation(t, 0.0, 500.0, 300.0);
            assert_relative_eq!(
                c.beam(&[d1, 0.0, d3, 0.0, t]).center,
                Vector3::new(0.0, 500.0, 300.0),
                epsilon = 1e-12
            );
            let alpha = 0.4;
            let (d1, d3) = c.ct_compensation(t, alpha, 500.0, 300.0);
            let o = c.beam(&[d1, 0.0, d3, alpha, t]).center;
            assert_relative_eq!(
                o,
                Vector3::new(c.isocenter_drift(t, alpha), 500.0, 300.0),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                o.x,
                alpha.sin() * (200.0 - 150.0 * t.sin()),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn tv_k40_imaging_directions() {
        let c = CArm { a4: 0.0, a5: 0.0 };
        let u = |t4: f64, t5: f64| c.beam(&[0.0, 0.0, 0.0, t4, t5]).axis;
        let r90 = std::f64::consts::FRAC_PI_2;
        assert_relative_eq!(u(0.0, 0.0), Vector3::z(), epsilon = 1e-15);
        assert_relative_eq!(u(0.0, r90), Vector3::y(), epsilon = 1e-15);
        assert_relative_eq!(u(r90, 0.0), Vector3::x(), epsilon = 1e-15);
        // The lateral view is the u ∥ v degenerate case of the inverse.
        assert!(c.orientation(0.0, &Vector3::y(), 1, 0.0).2);
    }

    #[test]
    fn pt_k11_pt_k12_carm_round_trips() {
        let c = carm();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..1000 {
            let q = [
                rng.random_range(-200.0..200.0),
                rng.random_range(-10f64..10.0).to_radians(),
                rng.random_range(300.0..800.0),
                rng.random_range(-3.1..3.1),
                rng.random_range(-80f64..80.0).to_radians(),
            ];
            let b = c.beam(&q);
            let sols = c.ik(&b.center, &b.axis, ten(), q[1]).unwrap();
            let s = sols[0];
            for (x, y) in s.iter().zip(q) {
                assert!(
                    (x - y).abs() < 1e-7 || (crate::math::wrap_angle(x - y)).abs() < 1e-9,
                    "{s:?} vs {q:?}"
                );
            }
            if (q[3].sin() * q[4].cos()).abs() > 0.05 {
                let l0 = -b.center.z / b.axis.z;
                if l0.is_finite() {
                    let (j, l) = c
                        .line_targeting(&b.axis, &(b.center + l0 * b.axis), q[1])
                        .unwrap();
                    assert!(
                        (j[0] - q[0]).abs() < 1e-6
                            && (j[2] - q[2]).abs() < 1e-6
                            && (l - l0).abs() < 1e-6
                    );
                }
            }
        }
        // Isocentric closed form.
        let iso = CArm { a4: 0.0, a5: 0.0 };
        let q = [50.0, 0.05, 600.0, 0.7, -0.4];
        let b = iso.beam(&q);
        let s = iso.ik(&b.center, &b.axis, ten(), 0.0).unwrap()[0];
        for (x, y) in s.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
    }

    /// assets/robots/carm.urdf: a4, a5 and the joint limits.
    const SHIPPED: CArm = CArm { a4: 0.15, a5: 0.1 };
    const SHIPPED_LIMITS: [(f64, f64); 5] = [
        (0.55, 1.25),
        (-0.174532925, 0.174532925),
        (0.4, 1.0),
        (-std::f64::consts::PI, std::f64::consts::PI),
        (-1.745329252, 1.745329252),
    ];

    fn in_limits(q: &CArmJoints) -> bool {
        q.iter()
            .zip(SHIPPED_LIMITS)
            .all(|(x, (lo, hi))| *x >= lo - 1e-9 && *x <= hi + 1e-9)
    }

    fn reproduces(c: &CArm, q: &CArmJoints, p: &Vector3<f64>, u: &Vector3<f64>) -> bool {
        let b = c.beam(q);
        (b.center - p).norm() < 1e-8 && crate::math::angle_between(&b.axis, u) < 1e-8
    }

    /// Issue 6: two roots of O3·w 1e-4 rad apart (θ5 = −90.03°) were stepped over by the
    /// 0.5° scan, and the target was called unreachable.
    #[test]
    fn carm_ik_finds_close_theta2_roots_near_theta5_90() {
        let cases = [
            (
                Vector3::new(0.3560029529343408, 0.5981444624461421, 0.9632999690571632),
                Vector3::new(
                    -0.17335778343029457,
                    -0.9848589097842169,
                    8.211442562605923e-05,
                ),
            ),
            (
                Vector3::new(0.24125796737807306, 0.7246576800077501, 0.576053520205865),
                Vector3::new(
                    -0.0940281907882527,
                    -0.9949584852401125,
                    0.03487566466447152,
                ),
            ),
        ];
        for (p, u) in cases {
            let u = u.normalize();
            let sols = SHIPPED.ik(&p, &u, SHIPPED_LIMITS[1], 0.0).unwrap();
            let inside: Vec<_> = sols.iter().filter(|q| in_limits(q)).collect();
            assert!(inside.len() >= 2, "{sols:?}");
            for q in &sols {
                assert!(reproduces(&SHIPPED, q, &p, &u), "{q:?}");
            }
        }
    }

    /// Completeness: over 1200 random in-limit configurations (a third with |θ5| within 1° of
    /// 90°) the solutions contain the configuration, every solution reproduces the beam, and
    /// every sign change of c5·f on a dense reference scan (1.4e-5 rad, both branches, by
    /// the given-θ2 construction rather than the polynomial) has a solution there.
    #[test]
    fn pt_carm_ik_is_complete_against_a_dense_scan() {
        let c = SHIPPED;
        let range = SHIPPED_LIMITS[1];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(61);
        let n_grid = 25_000;
        let grid: Vec<f64> = (0..=n_grid)
            .map(|k| range.0 + (range.1 - range.0) * k as f64 / n_grid as f64)
            .collect();
        let mut near_90 = 0;
        for i in 0..1200 {
            let mut q: CArmJoints = [0.0; 5];
            for (x, (lo, hi)) in q.iter_mut().zip(SHIPPED_LIMITS) {
                *x = rng.random_range(lo..hi);
            }
            if i % 3 == 0 {
                let off: f64 = rng.random_range(-1.0f64..1.0).to_radians();
                let sign = if rng.random_range(0.0..1.0) < 0.5 {
                    1.0
                } else {
                    -1.0
                };
                q[4] = sign * (std::f64::consts::FRAC_PI_2 + off);
                near_90 += 1;
            }
            let b = c.beam(&q);
            let sols = c.ik(&b.center, &b.axis, range, q[1]).unwrap();
            for s in &sols {
                assert!(reproduces(&c, s, &b.center, &b.axis), "{s:?} for {q:?}");
            }
            assert!(
                sols.iter().any(|s| joint_distance(s, &q) < 1e-6),
                "{q:?} not among {sols:?}"
            );
            for branch in [1i8, -1] {
                let g = |t: f64| {
                    let (j, f) = c.given_theta2(&b.center, &b.axis, t, branch, 0.0);
                    j[4].cos() * f
                };
                let mut prev = g(grid[0]);
                for k in 1..grid.len() {
                    let cur = g(grid[k]);
                    if prev * cur < 0.0 {
                        let (t0, t1) = (grid[k - 1] - 1e-9, grid[k] + 1e-9);
                        assert!(
                            sols.iter().any(|s| s[1] >= t0
                                && s[1] <= t1
                                && (s[4].cos() * branch as f64 >= -1e-9)),
                            "root of branch {branch} in [{t0}, {t1}] missing for {q:?}: {sols:?}"
                        );
                    }
                    prev = cur;
                }
            }
        }
        assert!(near_90 >= 400);
    }

    #[test]
    fn carm_ik_lateral_view_and_bad_inputs() {
        let c = SHIPPED;
        // Exactly lateral (u ∥ v at θ2 = 0): θ4 follows from the position constraint.
        let q = [0.9, 0.0, 0.7, 0.3, std::f64::consts::FRAC_PI_2];
        let b = c.beam(&q);
        let sols = c
            .ik(&b.center, &Vector3::y(), SHIPPED_LIMITS[1], 0.0)
            .unwrap();
        assert!(
            sols.iter()
                .all(|s| reproduces(&c, s, &b.center, &Vector3::y()))
        );
        assert!(
            sols.iter()
                .any(|s| (s[0] - 0.9).abs() < 1e-9 && (s[2] - 0.7).abs() < 1e-9)
        );
        // Scale-free: the same target in micrometres or at 1e150 m solves without overflow.
        for k in [1e-6, 1e150] {
            let big = CArm {
                a4: c.a4 * k,
                a5: c.a5 * k,
            };
            let qk = [q[0] * k, 0.05, q[2] * k, 0.3, 0.4];
            let bk = big.beam(&qk);
            let s = big
                .ik(&bk.center, &bk.axis, SHIPPED_LIMITS[1], 0.0)
                .unwrap();
            assert!(s.iter().any(|s| ((s[0] - qk[0]) / k).abs() < 1e-9));
        }
        let nan = Vector3::new(f64::NAN, 0.0, 1.0);
        assert!(c.ik(&nan, &Vector3::z(), SHIPPED_LIMITS[1], 0.0).is_err());
        assert!(c.ik(&b.center, &nan, SHIPPED_LIMITS[1], 0.0).is_err());
        assert!(
            c.ik(&b.center, &Vector3::zeros(), SHIPPED_LIMITS[1], 0.0)
                .is_err()
        );
        let far = Vector3::new(1e155, 0.1, 0.6);
        assert!(c.ik(&far, &Vector3::z(), SHIPPED_LIMITS[1], 0.0).is_err());
    }
}
