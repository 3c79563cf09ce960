//! Motion prediction over a fixed horizon (book ch. 8; spec motion.md §4): MULIN (§4.2) and
//! LMS / nLMS (§4.3), behind the spec's contract `observe(t_n, y_n) → Option<ŷ_{n+δ}>` on a
//! scalar stream of equidistant samples (3-D signals use one predictor per coordinate).
//! `None` means "still warming up": the caller then uses `y_n` (no prediction).

use std::collections::VecDeque;

/// The spec's predictor contract (§4.1).
pub trait Predictor {
    /// Takes sample `y_n` (at time `t_n`) and returns the prediction of `y_{n+δ}`, once the
    /// method has the history it needs.
    fn observe(&mut self, t_s: f64, y: f64) -> Option<f64>;
    /// Forgets everything observed.
    fn reset(&mut self);
}

/// Book Ex. 8.1, eq. 8.63: the MULIN coefficients of order k,
/// `c_i = (−1)^i 2^{k−i} k!/(i!(k−i)!)`, i.e. the operator `(2 − z⁻¹)^k`.
pub fn mulin_coefficients(k: usize) -> Vec<f64> {
    let mut c = vec![1.0];
    for _ in 0..k {
        // Multiply by (2 − z⁻¹).
        let mut next = vec![0.0; c.len() + 1];
        for (i, v) in c.iter().enumerate() {
            next[i] += 2.0 * v;
            next[i + 1] -= v;
        }
        c = next;
    }
    c
}

/// Book §8.1, eqs. 8.1–8.15 (spec §4.2 with A-16): the MULIN predictor of order k, horizon
/// δ samples and look-back step s, with the robot curve `r(n) = p(n − δ)` (the robot follows
/// the patient with the latency): `p̂(n+δ) = p(n) + Σ_i c_i e(n − i s)`, `e(m) = p(m) − r(m)`,
/// smoothed as `p*(n+δ) = μ p̂(n+δ) + (1 − μ) p*(n+δ−1)`. First output at n = k s + δ.
#[derive(Clone, Debug, PartialEq)]
pub struct Mulin {
    coefficients: Vec<f64>,
    horizon: usize,
    step: usize,
    mu: f64,
    /// The last `k s + δ + 1` samples, newest last.
    history: VecDeque<f64>,
    smoothed: Option<f64>,
}

impl Mulin {
    /// Order `k`, horizon `δ ≥ 1`, look-back `s ≥ 1`, smoothing `μ ∈ (0, 1]`.
    pub fn new(order: usize, horizon: usize, step: usize, mu: f64) -> Self {
        Self {
            coefficients: mulin_coefficients(order),
            horizon: horizon.max(1),
            step: step.max(1),
            mu: if mu > 0.0 && mu <= 1.0 { mu } else { 1.0 },
            history: VecDeque::new(),
            smoothed: None,
        }
    }

    fn needed(&self) -> usize {
        (self.coefficients.len() - 1) * self.step + self.horizon + 1
    }

    /// One MULIN step with an explicit robot curve (book eq. 8.2; spec TV-P2): `p̂(n+1) =
    /// p(n) + Σ c_i e(n − i)` with `e = p − r`, for the last sample of `p` and `r`.
    pub fn step_with_robot(order: usize, p: &[f64], r: &[f64]) -> Option<f64> {
        let c = mulin_coefficients(order);
        let n = p.len().checked_sub(1)?;
        if r.len() != p.len() || n + 1 < c.len() {
            return None;
        }
        Some(
            p[n] + c
                .iter()
                .enumerate()
                .map(|(i, ci)| ci * (p[n - i] - r[n - i]))
                .sum::<f64>(),
        )
    }
}

impl Predictor for Mulin {
    fn observe(&mut self, _t_s: f64, y: f64) -> Option<f64> {
        self.history.push_back(y);
        let needed = self.needed();
        while self.history.len() > needed {
            self.history.pop_front();
        }
        if self.history.len() < needed {
            return None;
        }
        // p(n − j) is history[last − j].
        let last = self.history.len() - 1;
        let p = |j: usize| self.history[last - j];
        let e = |j: usize| p(j) - p(j + self.horizon);
        let raw = p(0)
            + self
                .coefficients
                .iter()
                .enumerate()
                .map(|(i, c)| c * e(i * self.step))
                .sum::<f64>();
        let out = match self.smoothed {
            Some(prev) => self.mu * raw + (1.0 - self.mu) * prev,
            None => raw,
        };
        self.smoothed = Some(out);
        Some(out)
    }

    fn reset(&mut self) {
        self.history.clear();
        self.smoothed = None;
    }
}

/// Polynomial extrapolation from the last `d + 1` samples (control spec §4.5, TV-41: the
/// "linear extrapolation from the last 2 samples" and its quadratic sibling): the Lagrange
/// polynomial through samples n, n−1, …, n−d evaluated δ samples ahead.
#[derive(Clone, Debug, PartialEq)]
pub struct Extrapolate {
    weights: Vec<f64>,
    history: VecDeque<f64>,
}

impl Extrapolate {
    /// Degree `d` (0: hold the last value), horizon δ samples.
    pub fn new(degree: usize, horizon: usize) -> Self {
        let x = horizon as f64;
        // Node j sits at −j; weight L_j(x) = Π_{m≠j} (x + m)/(m − j).
        let weights = (0..=degree)
            .map(|j| {
                (0..=degree)
                    .filter(|&m| m != j)
                    .map(|m| (x + m as f64) / (m as f64 - j as f64))
                    .product()
            })
            .collect();
        Self {
            weights,
            history: VecDeque::new(),
        }
    }
}

impl Predictor for Extrapolate {
    fn observe(&mut self, _t_s: f64, y: f64) -> Option<f64> {
        self.history.push_front(y);
        self.history.truncate(self.weights.len());
        (self.history.len() == self.weights.len()).then(|| {
            self.weights
                .iter()
                .zip(&self.history)
                .map(|(w, v)| w * v)
                .sum()
        })
    }

    fn reset(&mut self) {
        self.history.clear();
    }
}

/// Which update the LMS family uses (spec §4.3 and A-14).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LmsForm {
    /// The standard (Widrow–Hoff) pairing: the error of ŷ_n corrects the regressor that made
    /// it, `u_{n−δ}`; valid for any horizon.
    Standard,
    /// The book's literal equations 8.16–8.28 (horizon 1 only), for its test vectors.
    BookLiteral,
}

/// Book §8.2, eqs. 8.16–8.32 (spec §4.3): LMS (`w ← w + μ e u`) or normalised LMS
/// (`w ← w + μ e u / (‖u‖² + α)`, A-13) on the last M samples `u_n = (y_{n−M+1}, …, y_n)`,
/// predicting `ŷ_{n+δ} = wᵀu_n`; `w` starts as `(0, …, 0, 1)` (the last value). The LMS
/// family has no bias term: callers centre the signal (spec §4.1).
#[derive(Clone, Debug, PartialEq)]
pub struct Lms {
    m: usize,
    horizon: usize,
    mu: f64,
    /// `Some(α)` for nLMS.
    normalised: Option<f64>,
    form: LmsForm,
    w: Vec<f64>,
    /// The last `M + δ` samples, newest last.
    history: VecDeque<f64>,
    /// Predictions made, with the regressor that made them: (for sample n, ŷ_n, u).
    pending: VecDeque<(u64, f64, Vec<f64>)>,
    /// The book form's running prediction y^LMS_n and its sample count.
    book: Option<(f64, u64)>,
    n: u64,
}

impl Lms {
    /// LMS with `m` taps, horizon `δ`, step `μ`.
    pub fn plain(m: usize, horizon: usize, mu: f64, form: LmsForm) -> Self {
        Self::build(m, horizon, mu, None, form)
    }

    /// nLMS with `m` taps, horizon `δ`, step `μ` and regulariser `α`.
    pub fn nlms(m: usize, horizon: usize, mu: f64, alpha: f64, form: LmsForm) -> Self {
        Self::build(m, horizon, mu, Some(alpha.max(0.0)), form)
    }

    fn build(m: usize, horizon: usize, mu: f64, normalised: Option<f64>, form: LmsForm) -> Self {
        let m = m.max(1);
        let mut w = vec![0.0; m];
        w[m - 1] = 1.0;
        Self {
            m,
            horizon: if form == LmsForm::BookLiteral {
                1
            } else {
                horizon.max(1)
            },
            mu,
            normalised,
            form,
            w,
            history: VecDeque::new(),
            pending: VecDeque::new(),
            book: None,
            n: 0,
        }
    }

    /// The weights now.
    pub fn weights(&self) -> &[f64] {
        &self.w
    }

    fn regressor(&self) -> Vec<f64> {
        self.history
            .iter()
            .rev()
            .take(self.m)
            .rev()
            .copied()
            .collect()
    }

    fn update(&mut self, error: f64, u: &[f64]) {
        let gain = match self.normalised {
            Some(alpha) => self.mu * error / (u.iter().map(|v| v * v).sum::<f64>() + alpha),
            None => self.mu * error,
        };
        if gain.is_finite() {
            for (w, v) in self.w.iter_mut().zip(u) {
                *w += gain * v;
            }
        }
    }

    fn dot(&self, u: &[f64]) -> f64 {
        self.w.iter().zip(u).map(|(w, v)| w * v).sum()
    }
}

impl Predictor for Lms {
    fn observe(&mut self, _t_s: f64, y: f64) -> Option<f64> {
        let n = self.n;
        self.n += 1;
        self.history.push_back(y);
        while self.history.len() > self.m {
            self.history.pop_front();
        }
        match self.form {
            LmsForm::Standard => {
                if let Some(&(due, y_hat, _)) = self.pending.front()
                    && due == n
                {
                    let (_, _, u) = self.pending.pop_front().expect("just seen");
                    self.update(y - y_hat, &u);
                }
                if self.history.len() < self.m {
                    return None;
                }
                let u = self.regressor();
                let y_hat = self.dot(&u);
                self.pending.push_back((n + self.horizon as u64, y_hat, u));
                Some(y_hat)
            }
            LmsForm::BookLiteral => {
                // Eqs. 8.16–8.18 / 8.24–8.28: y^LMS_1..M are placeholders (y_0), w stays w_0
                // until n = M; from then y^LMS_{n+1} = w_nᵀu_n and w_{n+1} = w_n + μ e_n u_n.
                let (y_lms, _) = *self.book.get_or_insert((y, 0));
                let m = self.m as u64;
                if self.m == 1 || n >= m {
                    let u = self.regressor();
                    let next = self.dot(&u);
                    self.update(y - y_lms, &u);
                    self.book = Some((next, n + 1));
                    Some(next)
                } else {
                    // Placeholder predictions before the regressor is full.
                    let first = self.history[0];
                    self.book = Some((first, n + 1));
                    Some(first)
                }
            }
        }
    }

    fn reset(&mut self) {
        let m = self.m;
        self.w = vec![0.0; m];
        self.w[m - 1] = 1.0;
        self.history.clear();
        self.pending.clear();
        self.book = None;
        self.n = 0;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn run(p: &mut dyn Predictor, y: &[f64]) -> Vec<Option<f64>> {
        y.iter()
            .enumerate()
            .map(|(n, v)| p.observe(n as f64 * 0.05, *v))
            .collect()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn tv_p1_mulin_coefficients() {
        let want: [&[f64]; 5] = [
            &[1.0],
            &[2.0, -1.0],
            &[4.0, -4.0, 1.0],
            &[8.0, -12.0, 6.0, -1.0],
            &[16.0, -32.0, 24.0, -8.0, 1.0],
        ];
        for (k, w) in want.iter().enumerate() {
            let c = mulin_coefficients(k);
            assert_eq!(c, *w, "order {k}");
            assert_eq!(c.iter().sum::<f64>(), 1.0);
        }
    }

    #[test]
    fn tv_p2_mulin_with_an_explicit_robot_curve() {
        let p = [1.0, 2.0, 4.0, 7.0];
        let r = [0.0, 1.0, 2.0, 4.0];
        for (k, want) in [(0, 10.0), (1, 11.0), (2, 12.0)] {
            assert_eq!(Mulin::step_with_robot(k, &p, &r), Some(want), "order {k}");
        }
    }

    #[test]
    fn tv_p3_mulin_on_n_squared_with_the_robot_one_sample_behind() {
        let p: Vec<f64> = (0..5).map(|n| (n * n) as f64).collect();
        for (k, want) in [(0, 23.0), (1, 25.0), (2, 27.0)] {
            let mut m = Mulin::new(k, 1, 1, 1.0);
            let out = run(&mut m, &p);
            assert_eq!(out[4], Some(want), "order {k}: {out:?}");
            // Warm-up: first output at n = k s + δ.
            assert!(out[..k + 1].iter().all(Option::is_none) && out[k + 1].is_some());
        }
    }

    #[test]
    fn tv_p4_mulin_smoothing_lags_a_ramp_by_v_1_minus_mu_over_mu() {
        let v = 0.3;
        let ramp: Vec<f64> = (0..200).map(|n| v * n as f64).collect();
        let mut exact = Mulin::new(0, 1, 1, 1.0);
        let out = run(&mut exact, &ramp);
        assert!(close(out[199].unwrap(), v * 200.0, 1e-9));
        let mut half = Mulin::new(0, 1, 1, 0.5);
        let out = run(&mut half, &ramp);
        assert!(close(
            out[199].unwrap(),
            v * 200.0 - v * (1.0 - 0.5) / 0.5,
            1e-9
        ));
    }

    #[test]
    fn tv_p5_mulin_relative_rms_on_preset_r0() {
        // R0: 10 sin(2πt/4) mm at 20 Hz, δ = 2, RMS over t ≥ 60 s.
        let n = 20 * 200;
        let y: Vec<f64> = (0..n)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / 20.0 / 4.0).sin())
            .collect();
        let from = 20 * 60;
        let delayed = crate::motion::measures::rms(&y[from..], &y[from - 2..n - 2]);
        assert!(close(delayed, 1.109579, 1e-6), "{delayed}");
        let table = [
            (0, 1, 0.156918, 0.538417),
            (1, 1, 0.079480, 0.503675),
            (1, 2, 0.024623, 0.473350),
            (2, 1, 0.012369, 0.485124),
            (2, 2, 0.160782, 0.479299),
            (3, 1, 0.079972, 0.485047),
            (3, 2, 0.321611, 0.558151),
        ];
        for (k, s, full, half) in table {
            for (mu, want) in [(1.0, full), (0.5, half)] {
                let mut m = Mulin::new(k, 2, s, mu);
                let out = run(&mut m, &y);
                // ŷ made at i − δ predicts y_i.
                let pred: Vec<f64> = (from..n).map(|i| out[i - 2].unwrap()).collect();
                let rel = crate::motion::measures::rms(&y[from..], &pred) / delayed;
                assert!(
                    close(rel, want, 2e-6),
                    "k {k} s {s} μ {mu}: {rel} vs {want}"
                );
            }
        }
    }

    #[test]
    fn tv_p6_scalar_lms_book_form() {
        let mut p = Lms::plain(1, 1, 0.1, LmsForm::BookLiteral);
        let mut ws = vec![p.weights()[0]];
        let mut preds = vec![1.0];
        for (n, y) in [1.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
            preds.push(p.observe(n as f64, y).unwrap());
            ws.push(p.weights()[0]);
        }
        for (a, b) in preds.iter().zip([1.0, 1.0, 2.0, 3.6, 6.0]) {
            assert!(close(*a, b, 1e-12), "{preds:?}");
        }
        for (a, b) in ws.iter().zip([1.0, 1.0, 1.2, 1.5, 1.66]) {
            assert!(close(*a, b, 1e-12), "{ws:?}");
        }
    }

    #[test]
    fn tv_p7_scalar_lms_standard_form() {
        let mut p = Lms::plain(1, 1, 0.1, LmsForm::Standard);
        let mut ws = Vec::new();
        let mut preds = Vec::new();
        for (n, y) in [1.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
            preds.push(p.observe(n as f64, y).unwrap());
            ws.push(p.weights()[0]);
        }
        for (a, b) in preds.iter().zip([1.0, 2.2, 3.78, 5.304]) {
            assert!(close(*a, b, 1e-12), "{preds:?}");
        }
        for (a, b) in ws[1..].iter().zip([1.1, 1.26, 1.326]) {
            assert!(close(*a, b, 1e-12), "{ws:?}");
        }
    }

    #[test]
    fn tv_p8_and_p9_scalar_nlms_book_and_standard() {
        let mut book = Lms::nlms(1, 1, 0.5, 0.0, LmsForm::BookLiteral);
        let mut std_form = Lms::nlms(1, 1, 0.5, 0.0, LmsForm::Standard);
        let (mut b, mut s, mut bw, mut sw) = (vec![1.0], Vec::new(), vec![1.0], Vec::new());
        for (n, y) in [1.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
            b.push(book.observe(n as f64, y).unwrap());
            bw.push(book.weights()[0]);
            s.push(std_form.observe(n as f64, y).unwrap());
            sw.push(std_form.weights()[0]);
        }
        for (a, w) in b.iter().zip([1.0, 1.0, 2.0, 3.75, 17.0 / 3.0]) {
            assert!(close(*a, w, 1e-9), "{b:?}");
        }
        for (a, w) in bw.iter().zip([1.0, 1.0, 1.25, 17.0 / 12.0, 1.447917]) {
            assert!(close(*a, w, 1e-6), "{bw:?}");
        }
        for (a, w) in s.iter().zip([1.0, 3.0, 4.5, 17.0 / 3.0]) {
            assert!(close(*a, w, 1e-9), "{s:?}");
        }
        for (a, w) in sw[1..].iter().zip([1.5, 1.5, 17.0 / 12.0]) {
            assert!(close(*a, w, 1e-9), "{sw:?}");
        }
    }

    #[test]
    fn tv_p10_and_p11_vector_lms_and_nlms_book_form() {
        let y = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let cases = [
            (
                Lms::plain(2, 1, 0.01, LmsForm::BookLiteral),
                [3.0, 4.36, 5.78, 7.27],
                [
                    [0.04, 1.06],
                    [0.07, 1.10],
                    [0.0956, 1.132],
                    [0.1066, 1.1452],
                ],
                1e-9,
            ),
            (
                Lms::nlms(2, 1, 0.5, 0.0, LmsForm::BookLiteral),
                [3.0, 5.384615, 7.409231, 8.699325],
                [
                    [2.0 / 13.0, 16.0 / 13.0],
                    [0.213846, 1.310769],
                    [0.195084, 1.287317],
                    [0.137329, 1.218011],
                ],
                1e-6,
            ),
        ];
        for (mut p, preds, weights, tol) in cases {
            let mut out = Vec::new();
            let mut ws = Vec::new();
            for (n, v) in y.iter().enumerate() {
                out.push(p.observe(n as f64, *v).unwrap());
                ws.push(p.weights().to_vec());
            }
            // out[n] is y^LMS_{n+1}; placeholders y^LMS_1 = y^LMS_2 = y_0.
            assert!(
                close(out[0], 1.0, 0.0) && close(out[1], 1.0, 0.0),
                "{out:?}"
            );
            for (k, want) in preds.iter().enumerate() {
                assert!(close(out[k + 2], *want, tol), "{out:?}");
            }
            // ws[n] is w_{n+1}: w_3 after observing y_2.
            for (k, want) in weights.iter().enumerate() {
                let w = &ws[k + 2];
                assert!(
                    close(w[0], want[0], tol) && close(w[1], want[1], tol),
                    "{ws:?}"
                );
            }
        }
    }

    #[test]
    fn standard_lms_waits_for_its_regressor_and_pairs_errors_over_the_horizon() {
        let mut p = Lms::nlms(3, 2, 0.5, 1e-4, LmsForm::Standard);
        let out = run(&mut p, &[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(out[..2], [None, None]);
        // w = (0, 0, 1) until the error of ŷ_4 (made at n = 2) arrives at n = 4.
        assert_eq!(out[2], Some(3.0));
        assert_eq!(out[3], Some(4.0));
        // Resetting forgets the history.
        p.reset();
        assert_eq!(p.observe(0.0, 5.0), None);
    }

    /// The R1 signal of seed `seed`, 300 s at 20 Hz (noise included).
    pub(crate) fn r1(seed: u64) -> Vec<f64> {
        use crate::motion::{Breathing, Preset};
        let mut rng = crate::rng::rng_for(seed, "st/r1");
        let mut noise = crate::rng::rng_for(seed, "st/r1/noise");
        let g = Breathing::preset(Preset::R1, 300.0, &mut rng).unwrap();
        (0..6000)
            .map(|k| g.sample(k as f64 / 20.0, &mut noise))
            .collect()
    }

    /// Relative RMS of a predictor at δ = 2 over t ≥ 60 s, and its jitter (mm/s); `centre`
    /// subtracts the mean of the first 15 s (the LMS family has no bias term).
    pub(crate) fn relative(p: &mut dyn Predictor, y: &[f64], centre: bool) -> (f64, f64) {
        let c0 = if centre {
            y[..300].iter().sum::<f64>() / 300.0
        } else {
            0.0
        };
        let out: Vec<Option<f64>> = y
            .iter()
            .enumerate()
            .map(|(n, v)| p.observe(n as f64 / 20.0, v - c0).map(|x| x + c0))
            .collect();
        let from = 1200;
        // Before a method's first output the controller uses y_n (spec §4.1).
        let pred: Vec<f64> = (from..y.len())
            .map(|i| out[i - 2].unwrap_or(y[i - 2]))
            .collect();
        let delayed = crate::motion::measures::delayed_rms(y, 2, from);
        (
            crate::motion::measures::rms(&y[from..], &pred) / delayed,
            crate::motion::measures::jitter(&pred, 0.05),
        )
    }

    #[test]
    fn st_2_nlms_on_r0_converges_to_the_sinusoid() {
        let y: Vec<f64> = (0..4000)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / 80.0).sin())
            .collect();
        let (a, _) = relative(
            &mut Lms::nlms(3, 2, 0.2, 1e-4, LmsForm::Standard),
            &y,
            false,
        );
        assert!(a < 1e-4, "{a}");
        let (b, _) = relative(
            &mut Lms::nlms(2, 2, 0.5, 1e-4, LmsForm::Standard),
            &y,
            false,
        );
        assert!(b < 1e-6, "{b}");
        // Horizon 1: the book-literal form (M = 3, μ = 0.2) and plain LMS (M = 5, μ = 1e-3)
        // in both forms.
        let at_one = |p: &mut dyn Predictor| {
            let out: Vec<Option<f64>> = y
                .iter()
                .enumerate()
                .map(|(n, v)| p.observe(n as f64 / 20.0, *v))
                .collect();
            let (mut e, mut e0) = (0.0, 0.0);
            for i in 1200..y.len() {
                e += (y[i] - out[i - 1].unwrap_or(y[i - 1])).powi(2);
                e0 += (y[i] - y[i - 1]).powi(2);
            }
            (e / e0).sqrt()
        };
        let c = at_one(&mut Lms::nlms(3, 1, 0.2, 1e-4, LmsForm::BookLiteral));
        assert!(c < 1e-5, "book-literal nLMS {c}");
        for form in [LmsForm::BookLiteral, LmsForm::Standard] {
            let d = at_one(&mut Lms::plain(5, 1, 1e-3, form));
            assert!(d < 0.05, "{form:?} LMS {d}");
        }
    }

    #[test]
    fn st_3_wlms_on_a_noise_free_sinusoid() {
        let y: Vec<f64> = (0..4000)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / 80.0).sin())
            .collect();
        for j in 1..=3 {
            let a = vec![2; j + 1];
            let mut p = crate::motion::wavelet::Wlms::new(j, &a, 100, 2, 1.0, 1e-6);
            let (r, _) = relative(&mut p, &y, false);
            assert!(r < 1e-5, "J = {j}: {r}");
        }
    }

    /// Relative RMS of `p` at horizon δ on R0 of amplitude `a` (20 Hz) over [100 s, 200 s];
    /// "converges" means finite and < 1 (spec ST-1).
    fn r0_relative(p: &mut dyn Predictor, a: f64, delta: usize) -> f64 {
        let y: Vec<f64> = (0..4000)
            .map(|k| a * (std::f64::consts::TAU * k as f64 / 80.0).sin())
            .collect();
        let out: Vec<Option<f64>> = y
            .iter()
            .enumerate()
            .map(|(n, v)| p.observe(n as f64 / 20.0, *v))
            .collect();
        let (mut e, mut e0) = (0.0, 0.0);
        for i in 2000..4000 {
            let guess = out[i - delta].unwrap_or(y[i - delta]);
            e += (y[i] - guess).powi(2);
            e0 += (y[i] - y[i - delta]).powi(2);
        }
        let r = (e / e0).sqrt();
        if r.is_finite() { r } else { f64::INFINITY }
    }

    /// ST-1 (Ex. 8.2): at δ = 1 nLMS converges at μ = 1.9 and diverges at 2.1 for every
    /// amplitude and M; at δ = 2 (M = 2) it converges at 0.95 and diverges at 1.1; the
    /// largest stable μ of plain LMS scales as 1/A² (ratios per decade of A in
    /// [0.007, 0.0125]).
    #[test]
    fn st_1_convergence_radius_of_lms_and_nlms() {
        for a in [1.0, 10.0, 100.0] {
            for m in [2, 3, 5] {
                let nlms = |mu: f64, delta: usize| {
                    r0_relative(
                        &mut Lms::nlms(m, delta, mu, 1e-4, LmsForm::Standard),
                        a,
                        delta,
                    )
                };
                assert!(nlms(1.9, 1) < 1.0, "A {a}, M {m}: μ 1.9 {}", nlms(1.9, 1));
                assert!(nlms(2.1, 1) >= 1.0, "A {a}, M {m}: μ 2.1 {}", nlms(2.1, 1));
            }
            let nlms2 =
                |mu: f64| r0_relative(&mut Lms::nlms(2, 2, mu, 1e-4, LmsForm::Standard), a, 2);
            assert!(
                nlms2(0.95) < 1.0 && nlms2(1.1) >= 1.0,
                "A {a}: δ 2 {} {}",
                nlms2(0.95),
                nlms2(1.1)
            );
        }
        let converges = |mu: f64, a: f64, m: usize| {
            r0_relative(&mut Lms::plain(m, 1, mu, LmsForm::Standard), a, 1) < 1.0
        };
        for m in [2, 3, 5] {
            // Bisection on log μ between a converging and a diverging step.
            let mu_max = |a: f64| {
                let (mut lo, mut hi) = (1e-3 / (a * a), 1e2 / (a * a));
                assert!(converges(lo, a, m) && !converges(hi, a, m));
                for _ in 0..40 {
                    let mid = (lo * hi).sqrt();
                    if converges(mid, a, m) {
                        lo = mid
                    } else {
                        hi = mid
                    }
                }
                lo
            };
            let (m1, m10, m100) = (mu_max(1.0), mu_max(10.0), mu_max(100.0));
            for r in [m10 / m1, m100 / m10] {
                assert!((0.007..=0.0125).contains(&r), "M {m}: {m1} {m10} {m100}");
            }
        }
    }

    /// ST-15: a robot that is a pure delay of L = 100 ms (δ = 2 at 20 Hz) follows the
    /// commanded prediction; its residual (target − tool) equals the predictor's error
    /// within 1 %, and with wLMS on R1 it is ≤ 0.47 × the residual when commanded to the
    /// current target instead.
    #[test]
    fn st_15_closed_loop_with_a_delayed_robot() {
        use crate::motion::wavelet::Wlms;
        use std::collections::VecDeque;
        for seed in 0..3 {
            let y = r1(seed);
            let run = |predict: bool| {
                let mut p = Wlms::new(3, &[2; 4], 100, 2, 1.0, 1e-6);
                let mut line: VecDeque<f64> = VecDeque::from(vec![y[0]; 2]);
                let (mut residual, mut predictor_error) = (0.0, 0.0);
                let mut made: VecDeque<Option<f64>> = VecDeque::from(vec![None; 2]);
                for (n, &target) in y.iter().enumerate() {
                    // The tool is where it was commanded L ago.
                    let tool = line.pop_front().unwrap_or(target);
                    let predicted = p.observe(n as f64 / 20.0, target);
                    let due = made.pop_front().flatten();
                    if n >= 1200 {
                        residual += (target - tool).powi(2);
                        predictor_error += (target - due.unwrap_or(tool)).powi(2);
                    }
                    made.push_back(predicted);
                    line.push_back(if predict {
                        predicted.unwrap_or(target)
                    } else {
                        target
                    });
                }
                (residual.sqrt(), predictor_error.sqrt())
            };
            let (with, predictor) = run(true);
            let (without, _) = run(false);
            assert!(
                (with / predictor - 1.0).abs() <= 0.01,
                "seed {seed}: {with} vs {predictor}"
            );
            assert!(with <= 0.47 * without, "seed {seed}: {with} vs {without}");
        }
    }

    #[test]
    fn st_5_predictor_goals_on_r1() {
        use crate::motion::wavelet::Wlms;
        let mut sums = [0.0; 4];
        for seed in 0..10 {
            let y = r1(seed);
            let cases: [(&str, Box<dyn Predictor>, bool, f64); 6] = [
                ("MULIN 0", Box::new(Mulin::new(0, 2, 2, 1.0)), false, 0.55),
                (
                    "MULIN 1 μ 0.5",
                    Box::new(Mulin::new(1, 2, 2, 0.5)),
                    false,
                    0.65,
                ),
                (
                    "nLMS 3",
                    Box::new(Lms::nlms(3, 2, 0.2, 1e-4, LmsForm::Standard)),
                    true,
                    0.85,
                ),
                (
                    "LMS 5",
                    Box::new(Lms::plain(5, 2, 2e-4, LmsForm::Standard)),
                    true,
                    0.75,
                ),
                (
                    "wLMS J 3",
                    Box::new(Wlms::new(3, &[2; 4], 100, 2, 1.0, 1e-6)),
                    false,
                    0.47,
                ),
                (
                    "wLMS J 2",
                    Box::new(Wlms::new(2, &[2; 3], 100, 2, 1.0, 1e-6)),
                    false,
                    0.48,
                ),
            ];
            for (k, (name, mut p, centre, bound)) in cases.into_iter().enumerate() {
                let (r, _) = relative(p.as_mut(), &y, centre);
                assert!(
                    r <= bound,
                    "seed {seed}, {name}: relative RMS {r} > {bound}"
                );
                match k {
                    0 => sums[0] += r,
                    3 => sums[1] += r,
                    4 => sums[2] += r,
                    _ => {}
                }
            }
            // Noise amplification is reproduced: order 2 without smoothing is worse than
            // no prediction.
            let (r2, _) = relative(&mut Mulin::new(2, 2, 2, 1.0), &y, false);
            assert!(r2 > 1.0, "seed {seed}: MULIN 2 {r2}");
            sums[3] += r2;
        }
        // Table 8.3's ordering: wLMS < MULIN < LMS.
        assert!(sums[2] < sums[0] && sums[0] < sums[1], "{sums:?}");
    }

    #[test]
    fn tv_41_extrapolation_over_two_cycles_of_a_sinusoid() {
        // 10 sin(2πt/4) mm sampled every 50 ms, latency 100 ms (δ = 2); whole periods.
        let y = |n: usize| 10.0 * (std::f64::consts::TAU * n as f64 * 0.05 / 4.0).sin();
        let errors = |p: &mut dyn Predictor| -> (f64, f64) {
            let mut e = Vec::new();
            for n in 0..2000 {
                if let Some(v) = p.observe(n as f64 * 0.05, y(n))
                    && n >= 400
                {
                    e.push(v - y(n + 2));
                }
            }
            let e = &e[..1600];
            let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
            (rms, e.iter().fold(0.0, |m: f64, v| m.max(v.abs())))
        };
        // The maxima are the spec's to its 4 digits. Its RMS values (1.1087, 0.1309,
        // 0.0137) are within 0.2 % of these: over whole periods the no-prediction RMS is
        // exactly √2·A·sin(πδΔt/T) = 1.109579 (motion spec TV-P18), so the window the
        // control spec used must have differed slightly.
        let cases = [
            (0, 1.1087, 1.5692, 1.109579),
            (1, 0.1309, 0.1848, 0.130697),
            (2, 0.0137, 0.0193, 0.013684),
        ];
        for (degree, spec_rms, spec_max, whole_periods) in cases {
            let (rms, max) = errors(&mut Extrapolate::new(degree, 2));
            assert!((rms - whole_periods).abs() < 1e-6, "degree {degree}: {rms}");
            assert!(
                (rms / spec_rms - 1.0).abs() < 2e-3,
                "degree {degree}: {rms}"
            );
            assert!((max - spec_max).abs() < 5e-5, "degree {degree}: {max}");
        }
    }

    /// G with shape n = 2 and no warp (r = 0.5), no pause, drift, heartbeat or noise,
    /// 10 mm, at 20 Hz; `jitter` = σ_T = σ_A. The spec's ST-3/ST-4 signal: its observed
    /// values (3.6e-5, 0.0024) are reproduced with r = 0.5, not with H1's r = 0.4.
    fn cos4(jitter: f64, seed: u64) -> Vec<f64> {
        use crate::motion::{Breathing, Preset};
        let mut params = Preset::H1.params(300.0);
        params.period_jitter = jitter;
        params.amplitude_jitter = jitter;
        params.amplitude = 10.0;
        params.inhale_fraction = 0.5;
        let mut rng = crate::rng::rng_for(seed, "st/cos4");
        let g = Breathing::generate(params, &mut rng).unwrap();
        (0..6000).map(|k| g.driver(k as f64 / 20.0)).collect()
    }

    #[test]
    fn st_3_wlms_on_a_regular_cos4() {
        let mut p = crate::motion::wavelet::Wlms::new(3, &[2; 4], 100, 2, 1.0, 1e-6);
        let (r, _) = relative(&mut p, &cos4(0.0, 0), false);
        assert!(r < 1e-3, "{r}");
    }

    #[test]
    fn st_4_wlms_stays_conditioned_on_an_irregular_noise_free_signal() {
        for seed in 0..5 {
            let mut p = crate::motion::wavelet::Wlms::new(3, &[2; 4], 50, 2, 1.0, 1e-6);
            let (r, _) = relative(&mut p, &cos4(0.1, seed), false);
            assert!(r < 0.01, "seed {seed}: {r}");
        }
    }
}
