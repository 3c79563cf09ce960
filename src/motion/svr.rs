//! ε-support vector regression (book §7.3.3–7.3.4; spec motion.md §3.6): the dual QP of
//! eq. 7.16 (with the ½ of A-3) solved by SMO in the LIBSVM form (spec §3.6.6), kernels of
//! eqs. 7.26–7.29 and the Gaussian RBF, and the bias from the free multipliers.

use nalgebra::DMatrix;

use super::smo::Dual;

/// Kernels (spec §3.6.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// `x·y`.
    Linear,
    /// `(c0 + x·y)^degree`: `(x·y)²` is `c0 = 0`, degree 2 (eq. 7.27); eq. 7.29 is `c0 = 1`.
    Polynomial {
        /// The power.
        degree: u32,
        /// The offset.
        c0: f64,
    },
    /// `exp(−γ ‖x − y‖²)`, γ = 1/(2σ²).
    Rbf {
        /// γ.
        gamma: f64,
    },
}

impl Kernel {
    /// K(a, b).
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        match *self {
            Kernel::Linear => dot(a, b),
            Kernel::Polynomial { degree, c0 } => (c0 + dot(a, b)).powi(degree as i32),
            Kernel::Rbf { gamma } => {
                let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                (-gamma * d2).exp()
            }
        }
    }
}

/// Checks the box C (> 0), the tube ε (≥ 0) and the SMO tolerance (> 0), all finite.
pub(crate) fn check_parameters(c: f64, epsilon: f64, tol: f64) -> Result<(), SvrError> {
    for (name, value, ok) in [
        ("C", c, c > 0.0 && c.is_finite()),
        ("epsilon", epsilon, epsilon >= 0.0 && epsilon.is_finite()),
        ("tol", tol, tol > 0.0 && tol.is_finite()),
    ] {
        if !ok {
            return Err(SvrError::Parameter {
                name,
                value,
                why: "must be a finite number (C, tol > 0; ε ≥ 0)",
            });
        }
    }
    Ok(())
}

/// `Σ_i w_i K(s_i, x)` over the support vectors (eq. 7.21 without the bias).
fn kernel_expansion(kernel: &Kernel, support: &[Vec<f64>], weights: &[f64], x: &[f64]) -> f64 {
    support
        .iter()
        .zip(weights)
        .map(|(s, w)| w * kernel.eval(s, x))
        .sum()
}

/// `Σ_i w_i x_i` of the support vectors: the normal of a linear-kernel model (eq. 7.17).
fn weighted_sum(support: &[Vec<f64>], weights: &[f64]) -> Vec<f64> {
    let dim = support.first().map_or(0, Vec::len);
    (0..dim)
        .map(|k| support.iter().zip(weights).map(|(s, w)| w * s[k]).sum())
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Why an SVR could not be trained.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SvrError {
    /// No samples, or inputs and outputs differ in number or row length.
    #[error("{inputs} inputs for {outputs} outputs (rows of equal length, at least one)")]
    Shape {
        /// Input rows.
        inputs: usize,
        /// Outputs.
        outputs: usize,
    },
    /// A parameter out of range.
    #[error("{name} = {value}: {why}")]
    Parameter {
        /// Which.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why not.
        why: &'static str,
    },
    /// A NaN or infinite sample.
    #[error("sample {0} is not finite")]
    NonFinite(usize),
    /// SMO did not reach the tolerance in its iteration budget.
    #[error("SMO did not converge in {0} iterations")]
    NotConverged(usize),
}

/// A trained ε-SVR: `f(x) = Σ_i θ_i K(x_i, x) + d` over its support vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Svr {
    kernel: Kernel,
    support: Vec<Vec<f64>>,
    theta: Vec<f64>,
    /// The bias d.
    pub bias: f64,
}

impl Svr {
    /// A model that answers 0 (before training).
    pub fn empty(kernel: Kernel) -> Self {
        Self {
            kernel,
            support: Vec::new(),
            theta: Vec::new(),
            bias: 0.0,
        }
    }

    /// Trains on `(x_i, y_i)` with box `C`, tube half-width `ε`, and SMO tolerance `tol`
    /// (spec: 1e-3 in production, 1e-10 in tests).
    pub fn fit(
        x: &[Vec<f64>],
        y: &[f64],
        kernel: Kernel,
        c: f64,
        epsilon: f64,
        tol: f64,
    ) -> Result<Self, SvrError> {
        let budget = 10_000 + 2000 * x.len();
        match Self::fit_within(x, y, kernel, c, epsilon, tol, budget)? {
            (model, true) => Ok(model),
            (_, false) => Err(SvrError::NotConverged(budget)),
        }
    }

    /// [`Self::fit`] within `budget` SMO iterations: the model of the (feasible) dual where
    /// SMO stopped, and whether it reached the tolerance. For a caller with a time budget
    /// (a predictor refitting every few samples), an approximate model beats none.
    pub fn fit_within(
        x: &[Vec<f64>],
        y: &[f64],
        kernel: Kernel,
        c: f64,
        epsilon: f64,
        tol: f64,
        budget: usize,
    ) -> Result<(Self, bool), SvrError> {
        let m = x.len();
        if m == 0 || y.len() != m || x.iter().any(|r| r.len() != x[0].len()) {
            return Err(SvrError::Shape {
                inputs: m,
                outputs: y.len(),
            });
        }
        check_parameters(c, epsilon, tol)?;
        if let Some(i) = (0..m).find(|&i| !y[i].is_finite() || x[i].iter().any(|v| !v.is_finite()))
        {
            return Err(SvrError::NonFinite(i));
        }
        let k = DMatrix::from_fn(m, m, |i, j| kernel.eval(&x[i], &x[j]));
        let n = 2 * m;
        let z: Vec<f64> = (0..n).map(|t| if t < m { 1.0 } else { -1.0 }).collect();
        let p: Vec<f64> = (0..n)
            .map(|t| {
                if t < m {
                    epsilon - y[t]
                } else {
                    epsilon + y[t - m]
                }
            })
            .collect();
        let mut dual = Dual::new(z, p, c);
        let q = |s: usize, t: usize| {
            let sign = if (s < m) == (t < m) { 1.0 } else { -1.0 };
            sign * k[(s % m, t % m)]
        };
        let converged = dual.solve(q, tol, budget).is_ok();
        let rho = dual.rho();
        let beta = &dual.beta;
        let mut support = Vec::new();
        let mut theta = Vec::new();
        for i in 0..m {
            let th = beta[i] - beta[i + m];
            if th != 0.0 {
                support.push(x[i].clone());
                theta.push(th);
            }
        }
        Ok((
            Self {
                kernel,
                support,
                theta,
                bias: -rho,
            },
            converged,
        ))
    }

    /// `f(x)` (eq. 7.21).
    pub fn predict(&self, x: &[f64]) -> f64 {
        kernel_expansion(&self.kernel, &self.support, &self.theta, x) + self.bias
    }

    /// `w = Σ θ_i x_i` (eq. 7.17; meaningful for the linear kernel).
    pub fn linear_weights(&self) -> Vec<f64> {
        weighted_sum(&self.support, &self.theta)
    }

    /// Support vectors (samples with θ ≠ 0).
    pub fn support_count(&self) -> usize {
        self.support.len()
    }
}

/// A maximum-margin separator (book §7.3.2, eq. 7.11 with `≥ 1`, spec A-1; spec §3.5): the
/// dual of `min ½‖w‖² + C Σξ` s.t. `y_i (w·F(x_i) + d) ≥ 1 − ξ_i`, solved by the same SMO
/// with `z = y`, `p = −1`; a large C (1e6) is the hard margin.
#[derive(Clone, Debug, PartialEq)]
pub struct MaxMargin {
    kernel: Kernel,
    support: Vec<Vec<f64>>,
    /// `β_i y_i` of each support vector.
    weight: Vec<f64>,
    /// The offset d.
    pub offset: f64,
}

impl MaxMargin {
    /// Trains on points `x` with labels ±1 (`above[i]` true for +1).
    pub fn fit(
        x: &[Vec<f64>],
        above: &[bool],
        kernel: Kernel,
        c: f64,
        tol: f64,
    ) -> Result<Self, SvrError> {
        let m = x.len();
        if m == 0 || above.len() != m || x.iter().any(|r| r.len() != x[0].len()) {
            return Err(SvrError::Shape {
                inputs: m,
                outputs: above.len(),
            });
        }
        check_parameters(c, 0.0, tol)?;
        if let Some(i) = (0..m).find(|&i| x[i].iter().any(|v| !v.is_finite())) {
            return Err(SvrError::NonFinite(i));
        }
        let z: Vec<f64> = above.iter().map(|&a| if a { 1.0 } else { -1.0 }).collect();
        let k = DMatrix::from_fn(m, m, |i, j| kernel.eval(&x[i], &x[j]));
        let mut dual = Dual::new(z.clone(), vec![-1.0; m], c);
        let q = |s: usize, t: usize| z[s] * z[t] * k[(s, t)];
        dual.solve(q, tol, 10_000 + 1000 * m)
            .map_err(|e| SvrError::NotConverged(e.0))?;
        let offset = -dual.rho();
        let (support, weight) = (0..m)
            .filter(|&i| dual.beta[i] > 0.0)
            .map(|i| (x[i].clone(), dual.beta[i] * z[i]))
            .unzip();
        Ok(Self {
            kernel,
            support,
            weight,
            offset,
        })
    }

    /// `w·F(x) + d`: positive above the separator.
    pub fn decision(&self, x: &[f64]) -> f64 {
        kernel_expansion(&self.kernel, &self.support, &self.weight, x) + self.offset
    }

    /// `w = Σ β_i y_i x_i` (linear kernel).
    pub fn normal(&self) -> Vec<f64> {
        weighted_sum(&self.support, &self.weight)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn col(v: &[f64]) -> Vec<Vec<f64>> {
        v.iter().map(|x| vec![*x]).collect()
    }

    #[test]
    fn tv_c10_two_points_linear_kernel() {
        let (x, y) = (col(&[1.0, 2.0]), [1.0, 2.0]);
        for (eps, c, w, d) in [(0.1, 10.0, 0.8, 0.3), (0.2, 10.0, 0.6, 0.6)] {
            let s = Svr::fit(&x, &y, Kernel::Linear, c, eps, 1e-10).unwrap();
            assert!(
                (s.linear_weights()[0] - w).abs() < 1e-9,
                "{eps}: {:?}",
                s.linear_weights()
            );
            assert!((s.bias - d).abs() < 1e-9, "{eps}: {}", s.bias);
        }
        // C < 1 − 2ε: w = C (d not unique).
        let s = Svr::fit(&x, &y, Kernel::Linear, 0.7, 0.1, 1e-10).unwrap();
        assert!((s.linear_weights()[0] - 0.7).abs() < 1e-9);
    }

    #[test]
    fn tv_c11_svr_on_the_tv_c1_points() {
        let x = col(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        let y = [9.0, 21.0, 33.0, 39.0, 50.0];
        for (eps, c, w, d) in [
            (0.1, 10.0, 29.0 / 3.0, 47.0 / 30.0),
            (1.0, 10.0, 10.0, 0.0),
            (2.0, 100.0, 10.0, 1.0),
            (2.5, 100.0, 9.5, 2.0),
            (3.0, 100.0, 9.0, 3.0),
            (1.0, 1.0, 6.0, 14.0),
            (0.5, 1000.0, 29.0 / 3.0, 7.0 / 6.0),
        ] {
            let s = Svr::fit(&x, &y, Kernel::Linear, c, eps, 1e-10).unwrap();
            // f is unique: compare f, not θ.
            for t in [0.0, 2.5, 6.0] {
                let got = s.predict(&[t]);
                assert!(
                    (got - (w * t + d)).abs() < 1e-6,
                    "(ε {eps}, C {c}) at {t}: {got}"
                );
            }
        }
    }

    #[test]
    fn tv_c13_kernel_svr_fits_a_parabola() {
        let xs = [-2.0, -1.0, 0.0, 1.0, 2.0];
        let x = col(&xs);
        let y: Vec<f64> = xs.iter().map(|v| v * v).collect();
        for kernel in [
            Kernel::Polynomial { degree: 2, c0: 0.0 },
            Kernel::Polynomial { degree: 2, c0: 1.0 },
        ] {
            let s = Svr::fit(&x, &y, kernel, 100.0, 0.1, 1e-10).unwrap();
            for (t, want) in [(0.0, 0.1), (1.0, 1.05), (2.0, 3.9), (3.0, 8.65)] {
                assert!((s.predict(&[t]) - want).abs() < 1e-6, "{kernel:?} at {t}");
            }
        }
        let s = Svr::fit(&x, &y, Kernel::Linear, 100.0, 0.1, 1e-10).unwrap();
        for t in [-3.0, 0.0, 2.0] {
            assert!(
                (s.predict(&[t]) - 1.1).abs() < 1e-6,
                "linear at {t}: {}",
                s.predict(&[t])
            );
        }
    }

    #[test]
    fn tv_c12_the_quadratic_kernel_is_a_feature_space_dot_product() {
        let (a, b) = ([1.0, 2.0], [3.0, 4.0]);
        let f = |v: [f64; 2]| [v[0] * v[0], v[0] * v[1], v[1] * v[0], v[1] * v[1]];
        let fd: f64 = f(a).iter().zip(f(b)).map(|(x, y)| x * y).sum();
        assert_eq!(fd, 121.0);
        assert_eq!(
            Kernel::Polynomial { degree: 2, c0: 0.0 }.eval(&a, &b),
            121.0
        );
        assert_eq!(
            Kernel::Polynomial { degree: 2, c0: 1.0 }.eval(&a, &b),
            144.0
        );
    }

    #[test]
    fn bad_svr_inputs_are_typed_errors() {
        let x = col(&[1.0, 2.0]);
        assert!(matches!(
            Svr::fit(&x, &[1.0], Kernel::Linear, 1.0, 0.1, 1e-3),
            Err(SvrError::Shape { .. })
        ));
        assert!(matches!(
            Svr::fit(&x, &[1.0, 2.0], Kernel::Linear, -1.0, 0.1, 1e-3),
            Err(SvrError::Parameter { name: "C", .. })
        ));
        assert_eq!(
            Svr::fit(&x, &[1.0, f64::NAN], Kernel::Linear, 1.0, 0.1, 1e-3),
            Err(SvrError::NonFinite(1))
        );
    }

    /// TV-C6: the minimax line of the TV-C1 points is y = 10x + 1 with max error 2: the
    /// hard ε-tube (C large) is feasible at ε = 2, where it is that line, and not below.
    #[test]
    fn tv_c6_the_minimax_line_and_the_hard_tube() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        let ys = [9.0, 21.0, 33.0, 39.0, 50.0];
        let x = col(&xs);
        let max_err = |s: &Svr| {
            xs.iter()
                .zip(&ys)
                .map(|(a, b)| (s.predict(&[*a]) - b).abs())
                .fold(0.0, f64::max)
        };
        let at_2 = Svr::fit(&x, &ys, Kernel::Linear, 100.0, 2.0, 1e-10).unwrap();
        assert!((at_2.linear_weights()[0] - 10.0).abs() < 1e-6 && (at_2.bias - 1.0).abs() < 1e-6);
        assert!((max_err(&at_2) - 2.0).abs() < 1e-6);
        let below = Svr::fit(&x, &ys, Kernel::Linear, 100.0, 1.9, 1e-10).unwrap();
        assert!(max_err(&below) > 1.9 + 1e-3, "{}", max_err(&below));
        // The minimax line itself, as the LP max −t s.t. |y_i − (b + m x_i)| ≤ t.
        use crate::math::linear::maximise_small_lp;
        use nalgebra::DVector;
        let mut a = DMatrix::zeros(10, 3);
        let mut rhs = DVector::zeros(10);
        for (i, (&xi, &yi)) in xs.iter().zip(&ys).enumerate() {
            a.row_mut(2 * i).copy_from_slice(&[1.0, xi, -1.0]);
            rhs[2 * i] = yi;
            a.row_mut(2 * i + 1).copy_from_slice(&[-1.0, -xi, -1.0]);
            rhs[2 * i + 1] = -yi;
        }
        let lp = maximise_small_lp(&DVector::from_vec(vec![0.0, 0.0, -1.0]), &a, &rhs).unwrap();
        assert!(
            (lp.x[0] - 1.0).abs() < 1e-9 && (lp.x[1] - 10.0).abs() < 1e-9,
            "{}",
            lp.x
        );
        assert!((lp.x[2] - 2.0).abs() < 1e-9);
    }

    /// TV-C7 (Ex. 7.2): (2, 2) above, (0, 0) below → w = (0.5, 0.5), d = −1, margin √2.
    #[test]
    fn tv_c7_max_margin_of_two_points() {
        let x = vec![vec![2.0, 2.0], vec![0.0, 0.0]];
        let s = MaxMargin::fit(&x, &[true, false], Kernel::Linear, 1e6, 1e-12).unwrap();
        let w = s.normal();
        assert!(
            (w[0] - 0.5).abs() < 1e-9 && (w[1] - 0.5).abs() < 1e-9,
            "{w:?}"
        );
        assert!((s.offset + 1.0).abs() < 1e-9);
        assert!((s.decision(&x[0]) - 1.0).abs() < 1e-9 && (s.decision(&x[1]) + 1.0).abs() < 1e-9);
        let margin = 1.0 / (w[0] * w[0] + w[1] * w[1]).sqrt();
        assert!((margin - 2f64.sqrt()).abs() < 1e-9);
    }

    /// TV-C8 (Fig. 7.8): above (1,3), (2,3), below (1,0), (2,1) → w = (0, 1), d = −2,
    /// margin 1; x1, x2, x4 on the margin (value 1), x3 at 2.
    #[test]
    fn tv_c8_max_margin_of_four_points() {
        let x = vec![
            vec![1.0, 3.0],
            vec![2.0, 3.0],
            vec![1.0, 0.0],
            vec![2.0, 1.0],
        ];
        let above = [true, true, false, false];
        let s = MaxMargin::fit(&x, &above, Kernel::Linear, 1e6, 1e-12).unwrap();
        let w = s.normal();
        assert!(w[0].abs() < 1e-9 && (w[1] - 1.0).abs() < 1e-9, "{w:?}");
        assert!((s.offset + 2.0).abs() < 1e-9);
        let value = |i: usize| if above[i] { 1.0 } else { -1.0 } * s.decision(&x[i]);
        for (i, want) in [(0, 1.0), (1, 1.0), (2, 2.0), (3, 1.0)] {
            assert!((value(i) - want).abs() < 1e-9, "x{}: {}", i + 1, value(i));
        }
    }

    /// TV-C9: 400 points in [−2, 2]², positive inside the unit circle: no line separates
    /// them with margin 1 (hard-margin linear fit leaves violations), the quadratic kernel
    /// (x·y)² = F(x)·F(y) separates all, and the plane x̃1 + x̃4 = 1 in F-space does too.
    #[test]
    fn tv_c9_separable_only_after_the_feature_map() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let x: Vec<Vec<f64>> = (0..400)
            .map(|_| vec![rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)])
            .collect();
        let inside: Vec<bool> = x.iter().map(|p| p[0] * p[0] + p[1] * p[1] < 1.0).collect();
        let sign = |b: bool| if b { 1.0 } else { -1.0 };
        // The hard margin is infeasible for a line, so a soft one (C = 10) stands for it.
        let linear = MaxMargin::fit(&x, &inside, Kernel::Linear, 10.0, 1e-6).unwrap();
        assert!(
            (0..400).any(|i| sign(inside[i]) * linear.decision(&x[i]) < 1.0 - 1e-6),
            "a line cannot separate the disc"
        );
        let quad = MaxMargin::fit(
            &x,
            &inside,
            Kernel::Polynomial { degree: 2, c0: 0.0 },
            1e6,
            1e-6,
        )
        .unwrap();
        for i in 0..400 {
            assert!(sign(inside[i]) * quad.decision(&x[i]) > 0.0, "point {i}");
        }
        // After the feature map F(x) = (x1², x1 x2, x2 x1, x2²) explicitly (no kernel), a
        // plane separates every point with the hard margin's constraints met...
        let features = |p: &[f64]| vec![p[0] * p[0], p[0] * p[1], p[1] * p[0], p[1] * p[1]];
        let fx: Vec<Vec<f64>> = x.iter().map(|p| features(p)).collect();
        let plane = MaxMargin::fit(&fx, &inside, Kernel::Linear, 1e6, 1e-6).unwrap();
        for i in 0..400 {
            assert!(
                sign(inside[i]) * plane.decision(&fx[i]) > 1.0 - 1e-3,
                "point {i} within the margin: {}",
                plane.decision(&fx[i])
            );
        }
        // ...and it is the spec's plane x̃1 + x̃4 = 1: the unit circle lies near it, the
        // centre well inside.
        let centre = plane.decision(&features(&[0.0, 0.0]));
        for k in 0..16 {
            let t = k as f64 * std::f64::consts::TAU / 16.0;
            let d = plane.decision(&features(&[t.cos(), t.sin()]));
            assert!(d.abs() < 0.2 * centre, "angle {t}: {d} against {centre}");
        }
    }
}
