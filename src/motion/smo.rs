//! The SMO solver of spec motion.md §3.6.6 (LIBSVM form) for the dual
//! `min ½βᵀQβ + pᵀβ` s.t. `zᵀβ = 0`, `0 ≤ β_t ≤ C`, `Q_st = z_s z_t K_st`, kept as a state
//! that can be solved again after variables enter or leave: the batch ε-SVR and the
//! max-margin separator (book §7.3.2–7.3.3) start it from β = 0; the online SVR re-solves
//! from its current multipliers when its incremental bookkeeping needs repair.
//!
//! The working pair is the maximal violating `i` with the second-order choice of `j`
//! (Fan, Chen & Lin 2005, LIBSVM's WSS 2): the same optimum as the spec's first-order pair,
//! in far fewer iterations on RBF problems.

/// Curvature floor of a two-variable step (spec §3.6.6: τ = 1e-12).
const TAU: f64 = 1e-12;

/// The dual's state: the multipliers and their gradient, so a solve can start from any
/// feasible point.
#[derive(Clone, Debug, PartialEq)]
pub struct Dual {
    /// The multipliers β.
    pub beta: Vec<f64>,
    /// The gradient `Qβ + p`, kept incrementally.
    pub grad: Vec<f64>,
    /// The signs z (±1).
    pub z: Vec<f64>,
    /// The box C.
    pub c: f64,
}

/// SMO ran out of its iteration budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NotConverged(pub usize);

impl Dual {
    /// β = 0 (so the gradient is `p`).
    pub fn new(z: Vec<f64>, p: Vec<f64>, c: f64) -> Self {
        Self {
            beta: vec![0.0; z.len()],
            grad: p,
            z,
            c,
        }
    }

    fn up(&self, t: usize) -> bool {
        (self.z[t] > 0.0 && self.beta[t] < self.c) || (self.z[t] < 0.0 && self.beta[t] > 0.0)
    }

    fn low(&self, t: usize) -> bool {
        (self.z[t] > 0.0 && self.beta[t] > 0.0) || (self.z[t] < 0.0 && self.beta[t] < self.c)
    }

    /// The KKT gap `max_{I_up} −z G − min_{I_low} −z G` (≤ tol at the optimum; 0 when a
    /// set is empty).
    pub fn gap(&self) -> f64 {
        let (mut hi, mut lo) = (f64::NEG_INFINITY, f64::INFINITY);
        for t in 0..self.beta.len() {
            let s = -self.z[t] * self.grad[t];
            if self.up(t) {
                hi = hi.max(s);
            }
            if self.low(t) {
                lo = lo.min(s);
            }
        }
        if hi.is_finite() && lo.is_finite() {
            hi - lo
        } else {
            0.0
        }
    }

    /// Iterates SMO steps from the current (feasible) state until the KKT gap is below
    /// `tol`; `q(s, t)` is `Q_st`. Returns the iterations taken.
    pub fn solve(
        &mut self,
        q: impl Fn(usize, usize) -> f64,
        tol: f64,
        budget: usize,
    ) -> Result<usize, NotConverged> {
        let n = self.beta.len();
        for iteration in 0..budget {
            // i: the maximal violator in I_up.
            let mut i = None;
            let mut gmax = f64::NEG_INFINITY;
            let mut gmin = f64::INFINITY;
            for t in 0..n {
                let s = -self.z[t] * self.grad[t];
                if self.up(t) && s > gmax {
                    gmax = s;
                    i = Some(t);
                }
                if self.low(t) && s < gmin {
                    gmin = s;
                }
            }
            let Some(i) = i else {
                return Ok(iteration);
            };
            if !gmin.is_finite() || gmax - gmin < tol {
                return Ok(iteration);
            }
            // j: the largest second-order decrease among the I_low partners that violate
            // with i.
            let qii = q(i, i);
            let mut j = None;
            let mut best = f64::INFINITY;
            for t in 0..n {
                if !self.low(t) {
                    continue;
                }
                let b = gmax + self.z[t] * self.grad[t];
                if b > 0.0 {
                    let a = (qii + q(t, t) - 2.0 * self.z[i] * self.z[t] * q(i, t)).max(TAU);
                    let decrease = -b * b / a;
                    if decrease < best {
                        best = decrease;
                        j = Some(t);
                    }
                }
            }
            let Some(j) = j else {
                return Ok(iteration);
            };
            self.pair_step(i, j, &q);
        }
        Err(NotConverged(budget))
    }

    /// The optimal step on the pair (i, j) within the box (spec §3.6.6 step 3).
    fn pair_step(&mut self, i: usize, j: usize, q: &impl Fn(usize, usize) -> f64) {
        let c = self.c;
        let (bi, bj) = (self.beta[i], self.beta[j]);
        let (qii, qjj, qij) = (q(i, i), q(j, j), q(i, j));
        let (gi, gj) = (self.grad[i], self.grad[j]);
        let (di, dj) = if self.z[i] != self.z[j] {
            let curv = (qii + qjj + 2.0 * qij).max(TAU);
            let d = (-(gi + gj) / curv).clamp((-bi).max(-bj), (c - bi).min(c - bj));
            (d, d)
        } else {
            let curv = (qii + qjj - 2.0 * qij).max(TAU);
            let d = ((gi - gj) / curv).clamp((-bj).max(bi - c), bi.min(c - bj));
            (-d, d)
        };
        self.beta[i] = (bi + di).clamp(0.0, c);
        self.beta[j] = (bj + dj).clamp(0.0, c);
        let (di, dj) = (self.beta[i] - bi, self.beta[j] - bj);
        for t in 0..self.beta.len() {
            self.grad[t] += q(t, i) * di + q(t, j) * dj;
        }
    }

    /// `ρ` of spec §3.6.6 step 4: the mean of `z_t G_t` over the free variables, else the
    /// LIBSVM midpoint; the bias is `−ρ`.
    pub fn rho(&self) -> f64 {
        let (mut sum, mut count) = (0.0, 0usize);
        let (mut ub, mut lb) = (f64::INFINITY, f64::NEG_INFINITY);
        for t in 0..self.beta.len() {
            let v = self.z[t] * self.grad[t];
            let (b, z) = (self.beta[t], self.z[t]);
            if b > 0.0 && b < self.c {
                sum += v;
                count += 1;
            } else if (z < 0.0 && b >= self.c) || (z > 0.0 && b <= 0.0) {
                ub = ub.min(v);
            } else {
                lb = lb.max(v);
            }
        }
        if count > 0 {
            sum / count as f64
        } else if ub.is_finite() && lb.is_finite() {
            0.5 * (ub + lb)
        } else if ub.is_finite() {
            ub
        } else if lb.is_finite() {
            lb
        } else {
            0.0
        }
    }
}
