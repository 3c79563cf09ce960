//! Online ε-SVR over a sliding window (book §8.4.1; spec motion.md §4.6, AOSVR after Ma,
//! Theiler & Perkins 2003): one sample learnt and the oldest un-learnt per step, the dual
//! kept at its exact KKT optimum between steps. Each operation moves the new (or leaving)
//! sample's θ in steps that keep every other sample's KKT conditions, as far as the first
//! sample changes set (margin S, error E, remaining R); the margin set's bordered kernel
//! matrix is kept inverted by rank-one updates. A warm-started SMO re-solve (spec §3.6.6)
//! takes over if the bookkeeping ever loses the optimum (a KKT check after every
//! operation, O(L²) on the cached kernel matrix).

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use super::smo::Dual;
use super::svr::{Kernel, SvrError, check_parameters};

/// Where a sample stands (spec §4.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Set {
    /// Not in the window.
    Unused,
    /// Margin support vector: 0 < |θ| < C, h = −ε·sign θ.
    Margin,
    /// Error support vector: |θ| = C, beyond the tube.
    Error,
    /// θ = 0, inside the tube.
    Remaining,
}

/// What ended an incremental step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Event {
    /// The moving sample reached its margin (learn) or θ = 0 (un-learn).
    Done,
    /// The moving sample's θ reached ±C (learn).
    AtBound,
    /// A margin vector's θ reached 0 or ±C.
    LeavesMargin(usize),
    /// An error or remaining sample reached the margin.
    EntersMargin(usize),
}

/// SMO iterations a re-solve may take per operation.
const RESOLVE_BUDGET: usize = 20_000;

/// KKT violation (signal units) above which the bookkeeping is replaced by a re-solve, at
/// least the re-solve's own tolerance.
const KKT_LIMIT: f64 = 1e-8;

/// An ε-SVR that learns and forgets one sample at a time over a window of `capacity`.
#[derive(Clone, Debug, PartialEq)]
pub struct OnlineSvr {
    kernel: Kernel,
    capacity: usize,
    c: f64,
    epsilon: f64,
    tol: f64,
    /// Inputs, outputs, θ, margins h = f(x) − y and sets, by slot.
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    theta: Vec<f64>,
    h: Vec<f64>,
    set: Vec<Set>,
    /// Slots in the window, oldest first.
    order: VecDeque<usize>,
    free: Vec<usize>,
    /// The kernel matrix over slots, `capacity × capacity`.
    gram: Vec<f64>,
    /// The margin set in the order of `rinv`'s rows 1.., and the inverse of its bordered
    /// matrix `[[0, 1ᵀ], [1, K_SS]]`.
    margin: Vec<usize>,
    rinv: DMatrix<f64>,
    bias: f64,
    /// Operations the bookkeeping could not finish exactly, repaired by a re-solve.
    pub resolves: usize,
    /// Incremental steps so far (a cost figure).
    pub steps: usize,
}

impl OnlineSvr {
    /// An empty window of `capacity` ≥ 1 samples with box `c`, tube `epsilon`, and the SMO
    /// tolerance `tol` of a repairing re-solve.
    pub fn new(
        kernel: Kernel,
        capacity: usize,
        c: f64,
        epsilon: f64,
        tol: f64,
    ) -> Result<Self, SvrError> {
        if capacity == 0 {
            return Err(SvrError::Parameter {
                name: "capacity",
                value: 0.0,
                why: "must be at least 1",
            });
        }
        check_parameters(c, epsilon, tol)?;
        Ok(Self {
            kernel,
            capacity,
            c,
            epsilon,
            tol,
            x: vec![Vec::new(); capacity],
            y: vec![0.0; capacity],
            theta: vec![0.0; capacity],
            h: vec![0.0; capacity],
            set: vec![Set::Unused; capacity],
            order: VecDeque::with_capacity(capacity),
            free: (0..capacity).rev().collect(),
            gram: vec![0.0; capacity * capacity],
            margin: Vec::new(),
            rinv: DMatrix::zeros(0, 0),
            bias: 0.0,
            resolves: 0,
            steps: 0,
        })
    }

    /// Samples in the window.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Whether the window holds `capacity` samples.
    pub fn is_full(&self) -> bool {
        self.order.len() == self.capacity
    }

    fn k(&self, i: usize, j: usize) -> f64 {
        self.gram[i * self.capacity + j]
    }

    /// Learns `(x, y)`, first forgetting the oldest sample when the window is full.
    /// A non-finite sample, or one of another length, is refused and changes nothing.
    pub fn learn(&mut self, x: &[f64], y: f64) -> Result<(), SvrError> {
        if !y.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return Err(SvrError::NonFinite(self.order.len()));
        }
        if let Some(&first) = self.order.front()
            && self.x[first].len() != x.len()
        {
            return Err(SvrError::Shape {
                inputs: x.len(),
                outputs: self.x[first].len(),
            });
        }
        if self.is_full() {
            self.forget_oldest();
        }
        let Some(c) = self.free.pop() else {
            return Err(SvrError::Shape {
                inputs: self.capacity + 1,
                outputs: self.capacity,
            });
        };
        let l = self.capacity;
        self.x[c] = x.to_vec();
        self.y[c] = y;
        let mut f = self.bias;
        for &t in &self.order {
            let k = self.kernel.eval(&self.x[t], x);
            self.gram[c * l + t] = k;
            self.gram[t * l + c] = k;
            f += self.theta[t] * k;
        }
        self.gram[c * l + c] = self.kernel.eval(x, x);
        self.order.push_back(c);
        self.theta[c] = 0.0;
        self.h[c] = f - y;
        self.set[c] = Set::Remaining;
        if self.h[c].abs() > self.epsilon {
            let q = -self.h[c].signum();
            if !self.drive(c, q, false) {
                self.resolve();
            }
        }
        self.check();
        Ok(())
    }

    /// Forgets the oldest sample (no-op on an empty window).
    pub fn forget_oldest(&mut self) {
        let Some(&c) = self.order.front() else {
            return;
        };
        if self.set[c] == Set::Margin {
            self.remove_margin(c);
        }
        if self.theta[c] != 0.0 {
            self.set[c] = Set::Error;
            let q = -self.theta[c].signum();
            if !self.drive(c, q, true) {
                self.resolve_without(c);
            }
        }
        self.order.pop_front();
        self.theta[c] = 0.0;
        self.set[c] = Set::Unused;
        self.free.push(c);
        if self.order.is_empty() {
            self.bias = 0.0;
            self.margin.clear();
            self.rinv = DMatrix::zeros(0, 0);
        } else {
            self.check();
        }
    }

    /// β = −Rinv·(1; K_{S,c}): the change of (b, θ_S) per unit change of θ_c.
    fn sensitivities(&self, c: usize) -> DVector<f64> {
        let mut u = DVector::zeros(self.margin.len() + 1);
        u[0] = 1.0;
        for (k, &j) in self.margin.iter().enumerate() {
            u[k + 1] = self.k(j, c);
        }
        -(&self.rinv * u)
    }

    /// Moves θ_c in direction q (learn: until c reaches its margin or the bound; un-learn:
    /// until θ_c = 0), keeping the others' KKT conditions. False if it could not finish.
    fn drive(&mut self, c: usize, q: f64, unlearn: bool) -> bool {
        let (cap, eps) = (self.c, self.epsilon);
        let budget = 4 * self.capacity + 50;
        for _ in 0..budget {
            self.steps += 1;
            let empty = self.margin.is_empty();
            // γ_i: the change of h_i per unit step; with S = ∅ only b moves (γ = 1) and θ_c
            // stays.
            let beta = (!empty).then(|| self.sensitivities(c));
            let gamma: Vec<f64> = (0..self.capacity)
                .map(|i| {
                    if self.set[i] == Set::Unused || self.set[i] == Set::Margin {
                        return 0.0;
                    }
                    match &beta {
                        None => 1.0,
                        Some(b) => {
                            let mut g = self.k(i, c) + b[0];
                            for (k, &j) in self.margin.iter().enumerate() {
                                g += self.k(i, j) * b[k + 1];
                            }
                            g
                        }
                    }
                })
                .collect();
            // With S = ∅ the direction of b: towards c's margin when learning; when
            // un-learning, whichever way reaches a margin first.
            let directions: &[f64] = if empty && unlearn { &[1.0, -1.0] } else { &[q] };
            let mut best: Option<(f64, Event)> = None;
            let mut offer = |delta: f64, event: Event, sign: f64| {
                if !delta.is_finite() {
                    return;
                }
                // Rounding can put a due event a hair behind: take it now.
                let delta = if delta * sign < 0.0 { 0.0 } else { delta };
                if best.is_none_or(|(d, _)| delta.abs() < d.abs()) {
                    best = Some((delta, event));
                }
            };
            for &dir in directions {
                if unlearn {
                    if !empty {
                        offer(-self.theta[c], Event::Done, dir);
                    }
                } else {
                    let gc = gamma[c];
                    if gc.abs() > 1e-12 {
                        let target = if self.h[c] > 0.0 { eps } else { -eps };
                        offer((target - self.h[c]) / gc, Event::Done, dir);
                    }
                    if !empty {
                        offer(dir * cap - self.theta[c], Event::AtBound, dir);
                    }
                }
                if let Some(b) = &beta {
                    for (k, &j) in self.margin.iter().enumerate() {
                        let bj = b[k + 1];
                        if bj.abs() < 1e-12 {
                            continue;
                        }
                        let th = self.theta[j];
                        // The sign θ_j may take: its own, or for a vector that has just
                        // entered at θ = 0, the one its margin allows (h = ∓ε ↔ θ ≷ 0).
                        let side = if th != 0.0 {
                            th.signum()
                        } else {
                            -self.h[j].signum()
                        };
                        let edge = if bj * dir * side > 0.0 {
                            side * cap
                        } else {
                            0.0
                        };
                        offer((edge - th) / bj, Event::LeavesMargin(j), dir);
                    }
                }
                for &i in &self.order {
                    if i == c || self.set[i] == Set::Margin {
                        continue;
                    }
                    let g = gamma[i];
                    if g.abs() < 1e-12 {
                        continue;
                    }
                    let rising = g * dir > 0.0;
                    let target = match self.set[i] {
                        Set::Error if self.theta[i] > 0.0 && rising => -eps,
                        Set::Error if self.theta[i] < 0.0 && !rising => eps,
                        Set::Remaining => {
                            if rising {
                                eps
                            } else {
                                -eps
                            }
                        }
                        _ => continue,
                    };
                    offer((target - self.h[i]) / g, Event::EntersMargin(i), dir);
                }
            }
            let Some((delta, event)) = best else {
                return false;
            };
            // Apply the step.
            match &beta {
                None => self.bias += delta,
                Some(b) => {
                    self.theta[c] += delta;
                    self.bias += b[0] * delta;
                    for (k, &j) in self.margin.iter().enumerate() {
                        self.theta[j] += b[k + 1] * delta;
                    }
                }
            }
            for &i in &self.order {
                if self.set[i] != Set::Margin {
                    self.h[i] += gamma[i] * delta;
                }
            }
            match event {
                Event::Done => {
                    if unlearn {
                        self.theta[c] = 0.0;
                    } else if empty || self.theta[c] == 0.0 {
                        self.set[c] = Set::Remaining;
                    } else {
                        return self.add_margin(c);
                    }
                    return true;
                }
                Event::AtBound => {
                    self.theta[c] = q * cap;
                    self.set[c] = Set::Error;
                    return true;
                }
                Event::LeavesMargin(j) => {
                    let th = self.theta[j];
                    self.remove_margin(j);
                    if th.abs() >= 0.5 * cap {
                        self.theta[j] = cap * th.signum();
                        self.set[j] = Set::Error;
                    } else {
                        self.theta[j] = 0.0;
                        self.set[j] = Set::Remaining;
                    }
                }
                Event::EntersMargin(i) => {
                    self.h[i] = self.h[i].clamp(-eps, eps);
                    if !self.add_margin(i) {
                        return false;
                    }
                }
            }
        }
        false
    }

    /// Adds slot t to the margin set: Rinv grows by the bordered Schur complement. False
    /// (and nothing changed) when the complement vanishes: t's kernel row is spanned by the
    /// margin set's (a repeated input), a degenerate case the bookkeeping leaves to a
    /// re-solve.
    fn add_margin(&mut self, t: usize) -> bool {
        if self.margin.is_empty() {
            self.set[t] = Set::Margin;
            self.rinv = DMatrix::from_row_slice(2, 2, &[-self.k(t, t), 1.0, 1.0, 0.0]);
            self.margin.push(t);
            return true;
        }
        let beta = self.sensitivities(t);
        let mut g = self.k(t, t) + beta[0];
        for (k, &j) in self.margin.iter().enumerate() {
            g += self.k(t, j) * beta[k + 1];
        }
        if !(g > 1e-9 * self.k(t, t).abs().max(1e-300)) {
            return false;
        }
        let n = self.rinv.nrows();
        let mut grown = self.rinv.clone().resize(n + 1, n + 1, 0.0);
        let mut v = beta.resize_vertically(n + 1, 0.0);
        v[n] = 1.0;
        grown += (&v * v.transpose()) / g;
        self.set[t] = Set::Margin;
        self.rinv = grown;
        self.margin.push(t);
        true
    }

    /// Removes slot t from the margin set (Rinv shrinks by the inverse's Schur rule).
    fn remove_margin(&mut self, t: usize) {
        let Some(pos) = self.margin.iter().position(|&j| j == t) else {
            return;
        };
        self.margin.remove(pos);
        if self.margin.is_empty() {
            self.rinv = DMatrix::zeros(0, 0);
            return;
        }
        let k = pos + 1;
        let r = &self.rinv;
        let pivot = r[(k, k)];
        let keep: Vec<usize> = (0..r.nrows()).filter(|&i| i != k).collect();
        let n = keep.len();
        let shrunk = DMatrix::from_fn(n, n, |a, b| {
            let (i, j) = (keep[a], keep[b]);
            r[(i, j)] - r[(i, k)] * r[(k, j)] / pivot
        });
        self.rinv = shrunk;
    }

    /// After every operation: the margins recomputed from the cached kernel matrix, and a
    /// re-solve if the KKT conditions fail by more than [`KKT_LIMIT`].
    fn check(&mut self) {
        self.refresh_margins();
        if self.kkt_violation() > KKT_LIMIT.max(self.tol) {
            self.resolve();
        }
    }

    fn refresh_margins(&mut self) {
        for &i in &self.order {
            let mut f = self.bias;
            for &j in &self.order {
                if self.theta[j] != 0.0 {
                    f += self.theta[j] * self.k(i, j);
                }
            }
            self.h[i] = f - self.y[i];
        }
    }

    fn resolve_without(&mut self, c: usize) {
        self.theta[c] = 0.0;
        self.set[c] = Set::Unused;
        let position = self.order.iter().position(|&s| s == c);
        if let Some(p) = position {
            self.order.remove(p);
        }
        self.resolve();
        if position.is_some() {
            // The caller removes it from the front.
            self.order.push_front(c);
            self.set[c] = Set::Remaining;
        }
    }

    /// Re-solves the window by SMO from the current θ (warm start), then rebuilds the sets
    /// and Rinv from the solution.
    fn resolve(&mut self) {
        self.resolves += 1;
        let slots: Vec<usize> = self.order.iter().copied().collect();
        let m = slots.len();
        if m == 0 {
            return;
        }
        let mut z = vec![1.0; 2 * m];
        z[m..].fill(-1.0);
        let mut p = vec![0.0; 2 * m];
        for (a, &s) in slots.iter().enumerate() {
            p[a] = self.epsilon - self.y[s];
            p[a + m] = self.epsilon + self.y[s];
        }
        let mut dual = Dual::new(z, p, self.c);
        for (a, &s) in slots.iter().enumerate() {
            dual.beta[a] = self.theta[s].clamp(0.0, self.c);
            dual.beta[a + m] = (-self.theta[s]).clamp(0.0, self.c);
        }
        // Σθ = 0 must hold for a feasible warm start; otherwise start from zero.
        let imbalance = dual.beta[..m].iter().sum::<f64>() - dual.beta[m..].iter().sum::<f64>();
        if !(imbalance.abs() <= 1e-9) {
            dual.beta.fill(0.0);
        }
        for a in 0..m {
            let mut f = 0.0;
            for b in 0..m {
                f += (dual.beta[b] - dual.beta[b + m]) * self.k(slots[a], slots[b]);
            }
            dual.grad[a] += f;
            dual.grad[a + m] -= f;
        }
        let q = |s: usize, t: usize| {
            let k = self.k(slots[s % m], slots[t % m]);
            if (s < m) == (t < m) { k } else { -k }
        };
        // A bounded budget: on an ill-conditioned window (a huge C, a kernel wider than the
        // data) the repair continues from where it stopped at the next operation, instead of
        // one operation taking unbounded time.
        let _ = dual.solve(q, self.tol, RESOLVE_BUDGET);
        self.bias = -dual.rho();
        self.margin.clear();
        let snap = 1e-12 * self.c;
        for (a, &s) in slots.iter().enumerate() {
            let th = dual.beta[a] - dual.beta[a + m];
            self.theta[s] = if th.abs() <= snap {
                0.0
            } else if th.abs() >= self.c - snap {
                self.c * th.signum()
            } else {
                th
            };
            self.set[s] = if self.theta[s] == 0.0 {
                Set::Remaining
            } else if self.theta[s].abs() == self.c {
                Set::Error
            } else {
                Set::Margin
            };
        }
        self.refresh_margins();
        self.margin = slots
            .iter()
            .copied()
            .filter(|&s| self.set[s] == Set::Margin)
            .collect();
        self.rebuild_rinv();
    }

    fn rebuild_rinv(&mut self) {
        let n = self.margin.len();
        if n == 0 {
            self.rinv = DMatrix::zeros(0, 0);
            return;
        }
        let bordered = DMatrix::from_fn(n + 1, n + 1, |a, b| match (a, b) {
            (0, 0) => 0.0,
            (0, _) | (_, 0) => 1.0,
            _ => self.k(self.margin[a - 1], self.margin[b - 1]),
        });
        self.rinv = bordered
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(n + 1, n + 1));
    }

    /// `f(x) = Σ θ_i K(x_i, x) + b` over the window (eq. 7.21).
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.order
            .iter()
            .filter(|&&s| self.theta[s] != 0.0)
            .map(|&s| self.theta[s] * self.kernel.eval(&self.x[s], x))
            .sum::<f64>()
            + self.bias
    }

    /// Margin support vectors (0 < |θ| < C): with none, the bias is not unique.
    pub fn margin_count(&self) -> usize {
        self.margin.len()
    }

    /// The window's samples, oldest first.
    pub fn samples(&self) -> impl Iterator<Item = (&[f64], f64)> + '_ {
        self.order
            .iter()
            .map(|&s| (self.x[s].as_slice(), self.y[s]))
    }

    /// The largest violation of the KKT conditions of spec §3.6.2 over the window (signal
    /// units, from the margins h): |Σθ|, θ outside [−C, C], and each sample's margin on the
    /// side its θ says (θ = 0: |h| ≤ ε; free θ ≷ 0: h = ∓ε; θ = ±C: beyond ∓ε).
    pub fn kkt_violation(&self) -> f64 {
        let (c, eps) = (self.c, self.epsilon);
        let mut worst: f64 = self.order.iter().map(|&s| self.theta[s]).sum::<f64>().abs();
        for &s in &self.order {
            let (th, h) = (self.theta[s], self.h[s]);
            let v = if th == 0.0 {
                (h.abs() - eps).max(0.0)
            } else if th.abs() > c {
                th.abs() - c
            } else if th.abs() == c {
                if th > 0.0 {
                    (h + eps).max(0.0)
                } else {
                    (eps - h).max(0.0)
                }
            } else if th > 0.0 {
                (h + eps).abs()
            } else {
                (h - eps).abs()
            };
            // NaN must count as a violation, not compare away.
            worst = if v.is_nan() {
                f64::INFINITY
            } else {
                worst.max(v)
            };
        }
        if worst.is_nan() || !self.bias.is_finite() {
            f64::INFINITY
        } else {
            worst
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::svr::Svr;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// ST-9: over 300 learn/un-learn operations on a window of 100 (RBF, 1-D and 5-D), the
    /// KKT conditions hold to 1e-8 after every operation and the online model equals the
    /// batch SMO solution of the same window within 1e-6 on 50 probe points.
    #[test]
    fn st_9_online_svr_equals_the_batch_solution() {
        for dim in [1usize, 5] {
            let mut rng = ChaCha8Rng::seed_from_u64(9 + dim as u64);
            let kernel = Kernel::Rbf { gamma: 0.5 };
            let (c, eps) = (10.0, 0.05);
            let mut online = OnlineSvr::new(kernel, 100, c, eps, 1e-10).unwrap();
            let sample = |rng: &mut ChaCha8Rng| {
                let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-2.0..2.0)).collect();
                let y = x.iter().map(|v| v.sin()).sum::<f64>() + rng.random_range(-0.2..0.2);
                (x, y)
            };
            let probes: Vec<Vec<f64>> = (0..50).map(|_| sample(&mut rng).0).collect();
            for op in 0..300 {
                let (x, y) = sample(&mut rng);
                online.learn(&x, y).unwrap();
                assert!(
                    online.kkt_violation() <= 1e-8,
                    "{dim}-D, op {op}: KKT {}",
                    online.kkt_violation()
                );
                // After every operation (spec ST-9). With no margin vector the bias is not
                // unique (spec §3.6.6): compare f where it is determined.
                if online.margin_count() > 0 {
                    let (xs, ys): (Vec<Vec<f64>>, Vec<f64>) =
                        online.samples().map(|(x, y)| (x.to_vec(), y)).unzip();
                    let batch = Svr::fit(&xs, &ys, kernel, c, eps, 1e-10).unwrap();
                    for p in &probes {
                        let (a, b) = (online.predict(p), batch.predict(p));
                        assert!((a - b).abs() <= 1e-6, "{dim}-D, op {op}: {a} vs {b}");
                    }
                }
            }
            assert_eq!(online.len(), 100);
            assert!(online.margin_count() > 0);
            assert_eq!(online.resolves, 0, "{dim}-D");
        }
    }

    /// On a breathing signal with the SVRpred defaults (σ = 10 mm, C = 100, ε = 0.05 mm,
    /// L = 200) the incremental bookkeeping alone keeps the optimum: no re-solve is needed
    /// and each operation takes a few tens of steps.
    #[test]
    fn aosvr_needs_no_re_solve_on_breathing_data() {
        let y = crate::motion::predict::tests::r1(0);
        let mut s =
            OnlineSvr::new(Kernel::Rbf { gamma: 1.0 / 200.0 }, 200, 100.0, 0.05, 1e-3).unwrap();
        for n in 7..1400 {
            s.learn(&y[n - 7..n - 2], y[n]).unwrap();
            assert!(s.kkt_violation() <= 1e-6, "op {n}: {}", s.kkt_violation());
        }
        assert_eq!(s.resolves, 0);
        assert!(s.steps < 100 * 1400, "{} steps", s.steps);
        assert!(s.margin_count() > 0);
    }

    #[test]
    fn forgetting_everything_leaves_an_empty_model() {
        let mut s = OnlineSvr::new(Kernel::Rbf { gamma: 1.0 }, 3, 1.0, 0.1, 1e-6).unwrap();
        for k in 0..5 {
            s.learn(&[k as f64], (k * k) as f64).unwrap();
        }
        assert!(s.is_full());
        for _ in 0..4 {
            s.forget_oldest();
        }
        assert!(s.is_empty());
        assert_eq!(s.predict(&[1.0]), 0.0);
        assert!(matches!(
            s.learn(&[f64::NAN], 1.0),
            Err(SvrError::NonFinite(_))
        ));
        assert!(matches!(
            OnlineSvr::new(Kernel::Linear, 0, 1.0, 0.1, 1e-3),
            Err(SvrError::Parameter { .. })
        ));
        s.learn(&[1.0], 1.0).unwrap();
        assert!(matches!(
            s.learn(&[1.0, 2.0], 1.0),
            Err(SvrError::Shape { .. })
        ));
    }
}
