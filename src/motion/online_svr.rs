//! Online ε-SVR over a sliding window (book §8.4.1; spec motion.md §4.6): one sample learnt
//! and the oldest un-learnt per step, the dual kept at its exact KKT optimum between steps.
//! This is the spec's accepted alternative to the AOSVR bookkeeping of Ma, Theiler &
//! Perkins: a warm-started SMO, where the entering sample starts at β = 0, the leaving one
//! is driven to 0 by pair steps, and SMO then closes the gap (checked against the batch
//! solution by ST-9).

use std::collections::VecDeque;

use super::smo::Dual;
use super::svr::{Kernel, SvrError};

/// An ε-SVR that learns and forgets one sample at a time over a window of `capacity`.
#[derive(Clone, Debug, PartialEq)]
pub struct OnlineSvr {
    kernel: Kernel,
    capacity: usize,
    epsilon: f64,
    tol: f64,
    /// Inputs and outputs by slot.
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    /// Slots in the window, oldest first.
    order: VecDeque<usize>,
    free: Vec<usize>,
    /// The kernel matrix over slots, `capacity × capacity`.
    gram: Vec<f64>,
    /// Slot s holds α_s at s and α'_s at s + capacity.
    dual: Dual,
    bias: f64,
    /// Solves that ran out of budget (the state stays feasible, only less optimal).
    pub unconverged: usize,
    /// SMO iterations so far (a cost figure).
    pub iterations: usize,
}

impl OnlineSvr {
    /// An empty window of `capacity` ≥ 1 samples with box `c`, tube `epsilon` and SMO
    /// tolerance `tol`.
    pub fn new(
        kernel: Kernel,
        capacity: usize,
        c: f64,
        epsilon: f64,
        tol: f64,
    ) -> Result<Self, SvrError> {
        for (name, value, ok) in [
            ("capacity", capacity as f64, capacity >= 1),
            ("C", c, c > 0.0 && c.is_finite()),
            ("epsilon", epsilon, epsilon >= 0.0 && epsilon.is_finite()),
            ("tol", tol, tol > 0.0 && tol.is_finite()),
        ] {
            if !ok {
                return Err(SvrError::Parameter {
                    name,
                    value,
                    why: "must be a finite number (capacity ≥ 1, C, tol > 0; ε ≥ 0)",
                });
            }
        }
        let mut dual = Dual::new(vec![1.0; 2 * capacity], vec![0.0; 2 * capacity], c);
        for t in capacity..2 * capacity {
            dual.z[t] = -1.0;
        }
        dual.active.fill(false);
        Ok(Self {
            kernel,
            capacity,
            epsilon,
            tol,
            x: vec![Vec::new(); capacity],
            y: vec![0.0; capacity],
            order: VecDeque::with_capacity(capacity),
            free: (0..capacity).rev().collect(),
            gram: vec![0.0; capacity * capacity],
            dual,
            bias: 0.0,
            unconverged: 0,
            iterations: 0,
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

    fn q(&self) -> impl Fn(usize, usize) -> f64 + '_ {
        let l = self.capacity;
        move |s: usize, t: usize| {
            let k = self.gram[(s % l) * l + t % l];
            if (s < l) == (t < l) {
                k
            } else {
                -k
            }
        }
    }

    fn theta(&self, slot: usize) -> f64 {
        self.dual.beta[slot] - self.dual.beta[slot + self.capacity]
    }

    /// Learns `(x, y)`, first forgetting the oldest sample when the window is full.
    /// A non-finite sample is refused and changes nothing.
    pub fn learn(&mut self, x: &[f64], y: f64) -> Result<(), SvrError> {
        if !y.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return Err(SvrError::NonFinite(self.order.len()));
        }
        if let Some(&first) = self.order.front() {
            if self.x[first].len() != x.len() {
                return Err(SvrError::Shape {
                    inputs: x.len(),
                    outputs: self.x[first].len(),
                });
            }
        }
        if self.is_full() {
            self.forget_oldest();
        }
        let Some(s) = self.free.pop() else {
            return Err(SvrError::Shape {
                inputs: self.capacity + 1,
                outputs: self.capacity,
            });
        };
        let l = self.capacity;
        self.x[s] = x.to_vec();
        self.y[s] = y;
        let mut f = 0.0;
        for &t in &self.order {
            let k = self.kernel.eval(&self.x[t], x);
            self.gram[s * l + t] = k;
            self.gram[t * l + s] = k;
            f += self.theta(t) * k;
        }
        self.gram[s * l + s] = self.kernel.eval(x, x);
        self.order.push_back(s);
        // β_s = β'_s = 0: the gradient is p plus the current model's sum.
        self.dual.beta[s] = 0.0;
        self.dual.beta[s + l] = 0.0;
        self.dual.grad[s] = self.epsilon - y + f;
        self.dual.grad[s + l] = self.epsilon + y - f;
        self.dual.active[s] = true;
        self.dual.active[s + l] = true;
        self.resolve();
        Ok(())
    }

    /// Forgets the oldest sample (no-op on an empty window).
    pub fn forget_oldest(&mut self) {
        let Some(s) = self.order.pop_front() else {
            return;
        };
        let l = self.capacity;
        let mut dual = std::mem::replace(&mut self.dual, Dual::new(Vec::new(), Vec::new(), 1.0));
        {
            let q = self.q();
            dual.drive_to_zero(s, &q);
            dual.drive_to_zero(s + l, &q);
        }
        dual.active[s] = false;
        dual.active[s + l] = false;
        self.dual = dual;
        self.free.push(s);
        if !self.order.is_empty() {
            self.resolve();
        } else {
            self.bias = 0.0;
        }
    }

    fn resolve(&mut self) {
        let n = 2 * self.order.len();
        let mut dual = std::mem::replace(&mut self.dual, Dual::new(Vec::new(), Vec::new(), 1.0));
        match dual.solve(self.q(), self.tol, 10_000 + 200 * n) {
            Ok(k) => self.iterations += k,
            Err(e) => {
                self.iterations += e.0;
                self.unconverged += 1;
            }
        }
        self.bias = -dual.rho();
        self.dual = dual;
    }

    /// `f(x) = Σ θ_i K(x_i, x) + b` over the window (eq. 7.21).
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.order
            .iter()
            .map(|&s| {
                let th = self.theta(s);
                if th == 0.0 {
                    0.0
                } else {
                    th * self.kernel.eval(&self.x[s], x)
                }
            })
            .sum::<f64>()
            + self.bias
    }

    /// The window's samples, oldest first.
    pub fn samples(&self) -> impl Iterator<Item = (&[f64], f64)> + '_ {
        self.order.iter().map(|&s| (self.x[s].as_slice(), self.y[s]))
    }

    /// The largest violation of the KKT conditions of spec §3.6.2 over the window (signal
    /// units): Σθ = 0, and each sample's margin `h = f(x) − y` on the side its multipliers
    /// say (α free: h = −ε, α = C: h ≤ −ε, α = 0: h ≥ −ε; α' mirrored at +ε). A multiplier
    /// within 1e-12·C of a bound counts as at the bound (spec §4.6 hygiene).
    pub fn kkt_violation(&self) -> f64 {
        let (c, eps, l) = (self.dual.c, self.epsilon, self.capacity);
        let snap = 1e-12 * c;
        let mut worst: f64 = self.order.iter().map(|&s| self.theta(s)).sum::<f64>().abs();
        for &s in &self.order {
            let h = self.predict(&self.x[s]) - self.y[s];
            for (beta, side) in [(self.dual.beta[s], -1.0), (self.dual.beta[s + l], 1.0)] {
                // Distance of h from its margin, outward positive: (side·h − ε).
                let out = side * h - eps;
                let v = if beta <= snap {
                    out.max(0.0)
                } else if beta >= c - snap {
                    (-out).max(0.0)
                } else {
                    out.abs()
                };
                worst = worst.max(v);
            }
        }
        worst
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
                if op % 10 == 9 || op < 5 {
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
            assert_eq!(online.unconverged, 0);
        }
    }

    #[test]
    fn cost_probe() {
        let y = crate::motion::predict::tests::r1(0);
        let mut s = OnlineSvr::new(Kernel::Rbf { gamma: 1.0 / 200.0 }, 200, 100.0, 0.05, 1e-3).unwrap();
        let mut last = 0;
        for n in 7..1400 {
            let x = &y[n - 7..n - 2];
            s.learn(x, y[n]).unwrap();
            if n % 100 == 0 {
                eprintln!("{n}: {} iterations/step, unconverged {}", (s.iterations - last) / 100, s.unconverged);
                last = s.iterations;
            }
        }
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
        assert!(matches!(s.learn(&[f64::NAN], 1.0), Err(SvrError::NonFinite(_))));
        assert!(matches!(
            OnlineSvr::new(Kernel::Linear, 0, 1.0, 0.1, 1e-3),
            Err(SvrError::Parameter { .. })
        ));
        s.learn(&[1.0], 1.0).unwrap();
        assert!(matches!(s.learn(&[1.0, 2.0], 1.0), Err(SvrError::Shape { .. })));
    }
}
