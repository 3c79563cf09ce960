//! Wavelet-based prediction (book §8.3; spec motion.md §4.4): the causal à trous (stationary
//! Haar) decomposition, the wLMS predictor built on its bands, and the decimated Haar and
//! Daubechies-4 transforms of the book's exercises (which are not shift-invariant, hence not
//! used for prediction).

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use super::predict::Predictor;

/// Spec §4.4.1: the à trous coefficients of one sample, `c_{0..J, n}` (NaN where `c_{j,n}`
/// does not exist yet, n < 2^j − 1). Bands: `W_{j,n} = c_{j−1,n} − c_{j,n}`.
#[derive(Clone, Debug, PartialEq)]
pub struct ATrous {
    levels: usize,
    /// `c_{0..J}` of the most recent samples, newest last.
    rows: VecDeque<Vec<f64>>,
    keep: usize,
    n: u64,
}

impl ATrous {
    /// Depth `J` (number of W bands), keeping at least `history` past samples.
    pub fn new(levels: usize, history: usize) -> Self {
        Self {
            levels,
            rows: VecDeque::new(),
            keep: history.max((1 << levels) + 1),
            n: 0,
        }
    }

    /// Adds `y_n`: `c_{0,n} = y_n`, `c_{j+1,n} = ½ (c_{j,n−2^j} + c_{j,n})`.
    pub fn push(&mut self, y: f64) {
        // The oldest row is recycled once the history is full: no allocation per sample (a
        // tremor filter pushes at every control tick).
        let mut row = if self.rows.len() >= self.keep {
            self.rows.pop_front().unwrap_or_default()
        } else {
            Vec::with_capacity(self.levels + 1)
        };
        row.clear();
        row.resize(self.levels + 1, f64::NAN);
        row[0] = y;
        for j in 0..self.levels {
            let lag = 1usize << j;
            let back = self.c(j, lag);
            row[j + 1] = 0.5 * (back + row[j]);
        }
        self.rows.push_back(row);
        while self.rows.len() > self.keep {
            self.rows.pop_front();
        }
        self.n += 1;
    }

    /// `c_{j, n − lag}` for the newest n (NaN if unknown). Before the push of the current
    /// sample completes, lag counts from the previous sample.
    fn c(&self, j: usize, lag: usize) -> f64 {
        // Called during `push` (before the new row is appended): lag ≥ 1 counts back from
        // the sample being added, so the row is `lag − 1` before the newest stored one.
        let len = self.rows.len();
        if lag == 0 || lag > len {
            return f64::NAN;
        }
        self.rows[len - lag][j]
    }

    /// `c_{j,m}` where m is `back` samples before the newest (NaN if unknown).
    pub fn coarse(&self, j: usize, back: usize) -> f64 {
        let len = self.rows.len();
        if back >= len || j > self.levels {
            return f64::NAN;
        }
        self.rows[len - 1 - back][j]
    }

    /// `W_{j,m}` (j ≥ 1), m `back` samples before the newest.
    pub fn band(&self, j: usize, back: usize) -> f64 {
        self.coarse(j - 1, back) - self.coarse(j, back)
    }

    /// Samples pushed.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether nothing was pushed.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.rows.clear();
        self.n = 0;
    }
}

/// Book §8.3, eqs. 8.45–8.56 (spec §4.4.2–4.4.4): wLMS. At each sample the à trous bands
/// `W_1..W_J, c_J` form the feature row `φ(m)` (band j at lags 0, 2^j, …, (a_j − 1)2^j);
/// the weights are the least-squares solution over the last M rows `φ(m)`, targets
/// `y_{m+δ}`, with ridge λ (`(BᵀB + λI) w = Bᵀt`), smoothed as `w ← (1 − μ) w + μ w_LS`;
/// the prediction is `ŷ_{n+δ} = φ(n)·w`.
#[derive(Clone, Debug, PartialEq)]
pub struct Wlms {
    levels: usize,
    /// a_1..a_{J+1}.
    scale_lengths: Vec<usize>,
    rows: usize,
    horizon: usize,
    mu: f64,
    lambda: f64,
    decomposition: ATrous,
    w: Option<DVector<f64>>,
    /// `(BᵀB, Bᵀt, updates since the last full build)` of the current window, kept by
    /// adding the entering row and removing the leaving one (O(P²) a step instead of
    /// O(M P²)); rebuilt in full every [`REBUILD_EVERY`] steps so rounding cannot drift.
    gram: Option<(DMatrix<f64>, DVector<f64>, u32)>,
}

/// The samples of history the à trous decomposition must keep for `rows` training rows of
/// the feature rows with scale lengths `a` over `horizon` (one row more than the window:
/// the row leaving it is still there).
pub fn wavelet_history(levels: usize, a: &[usize], rows: usize, horizon: usize) -> usize {
    let max_lag = a
        .iter()
        .enumerate()
        .map(|(j, &aj)| (aj.max(1) - 1) << (j + 1).min(levels))
        .max()
        .unwrap_or(0);
    rows + horizon + max_lag + (1 << levels) + 3
}

/// The wLMS feature row (spec §4.4.2, eq. 8.56) of the sample `back` before the newest:
/// `a_j` coefficients of each band W_1..W_J at spacing 2^j, then `a_{J+1}` of c_J at
/// spacing 2^J; None until every coefficient exists.
pub fn wavelet_features(
    d: &ATrous,
    levels: usize,
    scale_lengths: &[usize],
    back: usize,
) -> Option<Vec<f64>> {
    let mut out = Vec::with_capacity(scale_lengths.iter().sum());
    for (k, &a) in scale_lengths.iter().enumerate() {
        let (j, spacing) = if k < levels {
            (k + 1, 1usize << (k + 1))
        } else {
            (levels, 1usize << levels)
        };
        for i in 0..a {
            let v = if k < levels {
                d.band(j, back + i * spacing)
            } else {
                d.coarse(j, back + i * spacing)
            };
            if !v.is_finite() {
                return None;
            }
            out.push(v);
        }
    }
    Some(out)
}

/// Steps between full rebuilds of the normal equations.
const REBUILD_EVERY: u32 = 256;

impl Wlms {
    /// Depth `J`, scale lengths `a` (J + 1 of them; the book's base method is all 2), `M`
    /// training rows, horizon δ, smoothing μ ∈ (0, 1], ridge λ ≥ 0.
    pub fn new(
        levels: usize,
        scale_lengths: &[usize],
        rows: usize,
        horizon: usize,
        mu: f64,
        lambda: f64,
    ) -> Self {
        let mut a: Vec<usize> = scale_lengths.iter().map(|&v| v.max(1)).collect();
        a.resize(levels + 1, 2);
        let horizon = horizon.max(1);
        let history = wavelet_history(levels, &a, rows, horizon);
        Self {
            levels,
            scale_lengths: a,
            rows: rows.max(1),
            horizon,
            mu: if mu > 0.0 && mu <= 1.0 { mu } else { 1.0 },
            lambda: lambda.max(0.0),
            decomposition: ATrous::new(levels, history),
            w: None,
            gram: None,
        }
    }

    /// `(BᵀB, Bᵀt)` over the rows r = 0..M (targets `y_{m+δ} = c_{0, n − r}`), built in full.
    fn build_gram(&self, p: usize) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let mut b = DMatrix::zeros(self.rows, p);
        let mut t = DVector::zeros(self.rows);
        for r in 0..self.rows {
            let phi = self.features(self.horizon + r)?;
            let target = self.decomposition.coarse(0, r);
            if !target.is_finite() {
                return None;
            }
            b.row_mut(r).copy_from_slice(&phi);
            t[r] = target;
        }
        Some((b.transpose() * &b, b.transpose() * t))
    }

    /// The window's normal equations after the newest sample: the entering row added and
    /// the leaving one removed, or built in full.
    fn update_gram(&mut self, p: usize) -> Option<()> {
        let incremental = match &self.gram {
            Some((_, _, n)) if *n < REBUILD_EVERY => {
                let enter = self.features(self.horizon)?;
                let leave = self.features(self.horizon + self.rows);
                let (t_in, t_out) = (
                    self.decomposition.coarse(0, 0),
                    self.decomposition.coarse(0, self.rows),
                );
                leave
                    .filter(|_| t_in.is_finite() && t_out.is_finite())
                    .map(|leave| {
                        (
                            DVector::from_vec(enter),
                            DVector::from_vec(leave),
                            t_in,
                            t_out,
                        )
                    })
            }
            _ => None,
        };
        match (incremental, self.gram.as_mut()) {
            (Some((a, b, t_in, t_out)), Some((btb, btt, n))) => {
                *btb += &a * a.transpose() - &b * b.transpose();
                *btt += &a * t_in - &b * t_out;
                *n += 1;
            }
            _ => {
                let (btb, btt) = self.build_gram(p)?;
                self.gram = Some((btb, btt, 0));
            }
        }
        Some(())
    }

    /// The feature row of the sample `back` before the newest, if every coefficient exists.
    fn features(&self, back: usize) -> Option<Vec<f64>> {
        wavelet_features(&self.decomposition, self.levels, &self.scale_lengths, back)
    }

    /// The weights in use (after the last update).
    pub fn weights(&self) -> Option<&DVector<f64>> {
        self.w.as_ref()
    }
}

impl Predictor for Wlms {
    fn observe(&mut self, _t_s: f64, y: f64) -> Option<f64> {
        self.decomposition.push(y);
        let p = self.scale_lengths.iter().sum::<usize>();
        // Rows m = n − δ − r (r = 0..M), targets y_{m+δ} = c_{0, n − r}.
        if self.update_gram(p).is_none() {
            self.gram = None;
            return None;
        }
        let (btb, btt, _) = self.gram.as_ref()?;
        let mut btb = btb.clone();
        for k in 0..p {
            btb[(k, k)] += self.lambda;
        }
        let fresh = btb
            .cholesky()
            .map(|c| c.solve(btt))
            .filter(|w| w.iter().all(|v| v.is_finite()));
        if let Some(fresh) = fresh {
            self.w = Some(match self.w.take() {
                Some(old) => old * (1.0 - self.mu) + fresh * self.mu,
                None => fresh,
            });
        }
        let phi = DVector::from_vec(self.features(0)?);
        self.w.as_ref().map(|w| w.dot(&phi))
    }

    fn reset(&mut self) {
        self.decomposition.clear();
        self.w = None;
        self.gram = None;
    }
}

/// Book Ex. 8.3 (spec §4.4.5): one level of the Haar transform, `a_k = (y_{2k−1} +
/// y_{2k})/√2`, `d_k = (y_{2k−1} − y_{2k})/√2` (a zero padded to an odd length).
pub fn haar(y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let s = std::f64::consts::SQRT_2;
    y.chunks(2)
        .map(|p| {
            let (a, b) = (p[0], p.get(1).copied().unwrap_or(0.0));
            ((a + b) / s, (a - b) / s)
        })
        .unzip()
}

/// The inverse of [`haar`].
pub fn inverse_haar(a: &[f64], d: &[f64]) -> Vec<f64> {
    let s = std::f64::consts::SQRT_2;
    a.iter()
        .zip(d)
        .flat_map(|(a, d)| [(a + d) / s, (a - d) / s])
        .collect()
}

/// Book eq. 8.66: the Daubechies-4 low-pass filter `((1+√3), (3+√3), (3−√3), (1−√3))/(4√2)`.
pub fn daubechies4_low_pass() -> [f64; 4] {
    let r3 = 3f64.sqrt();
    let k = 4.0 * std::f64::consts::SQRT_2;
    [
        (1.0 + r3) / k,
        (3.0 + r3) / k,
        (3.0 - r3) / k,
        (1.0 - r3) / k,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tv_p12_a_trous_table() {
        let y = [4.0, 8.0, 2.0, 6.0, 0.0, 10.0, 4.0, 2.0, 6.0];
        let mut d = ATrous::new(3, 16);
        let mut c = vec![Vec::new(); 4];
        let mut w = vec![Vec::new(); 4];
        for v in y {
            d.push(v);
            for j in 1..=3 {
                let cj = d.coarse(j, 0);
                if cj.is_finite() {
                    c[j].push(cj);
                    w[j].push(d.band(j, 0));
                }
            }
        }
        assert_eq!(c[1], [6.0, 5.0, 4.0, 3.0, 5.0, 7.0, 3.0, 4.0]);
        assert_eq!(c[2], [5.0, 4.0, 4.5, 5.0, 4.0, 5.5]);
        assert_eq!(c[3], [4.5, 4.75]);
        assert_eq!(w[1], [2.0, -3.0, 2.0, -3.0, 5.0, -3.0, -1.0, 2.0]);
        assert_eq!(w[2], [-1.0, -1.0, 0.5, 2.0, -1.0, -1.5]);
        assert_eq!(w[3], [-0.5, 0.75]);
        // Reconstruction (8.44): the bands and c_J sum to the signal.
        let sum = d.band(1, 0) + d.band(2, 0) + d.band(3, 0) + d.coarse(3, 0);
        assert_eq!(sum, 6.0);
    }

    #[test]
    fn tv_p13_wlms_least_squares_step() {
        let y = [
            4.0, 8.0, 2.0, 6.0, 0.0, 10.0, 4.0, 2.0, 6.0, 8.0, 1.0, 5.0, 7.0, 3.0, 9.0, 5.0,
        ];
        let mut p = Wlms::new(1, &[2, 2], 6, 1, 1.0, 0.0);
        let mut last = None;
        for (n, v) in y.iter().enumerate() {
            last = p.observe(n as f64, *v);
        }
        let want = 28075924.0 / 5505505.0;
        assert!((last.unwrap() - want).abs() < 1e-9, "{last:?} vs {want}");
        let w = p.weights().unwrap();
        let expect = [
            -535669.0 / 1101101.0,
            3675757.0 / 5505505.0,
            544919.0 / 5505505.0,
            5251263.0 / 5505505.0,
        ];
        for (a, b) in w.iter().zip(expect) {
            assert!((a - b).abs() < 1e-9, "{w:?}");
        }
    }

    #[test]
    fn wlms_warms_up_as_the_spec_counts() {
        // J = 3, a = 2, M = 100, δ = 2: the first prediction is made at n = 116.
        let mut p = Wlms::new(3, &[2, 2, 2, 2], 100, 2, 1.0, 1e-6);
        let first = (0..200)
            .position(|n| {
                let y = (n as f64 * 0.3).sin();
                p.observe(n as f64, y).is_some()
            })
            .unwrap();
        assert_eq!(first, 116);
    }

    #[test]
    fn tv_p14_haar_transform_and_denoising() {
        let y = [4.0, 6.0, 10.0, 12.0, 8.0, 6.0, 5.0, 5.0];
        let s = std::f64::consts::SQRT_2;
        let (a, d) = haar(&y);
        for (x, w) in a.iter().zip([5.0 * s, 11.0 * s, 7.0 * s, 5.0 * s]) {
            assert!((x - w).abs() < 1e-12);
        }
        for (x, w) in d.iter().zip([-s, -s, s, 0.0]) {
            assert!((x - w).abs() < 1e-12);
        }
        let energy = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        assert!((energy(&a) + energy(&d) - 446.0).abs() < 1e-9);
        let (a2, d2) = haar(&a);
        for (x, w) in a2.iter().chain(&d2).zip([16.0, 12.0, -6.0, 2.0]) {
            assert!((x - w).abs() < 1e-12);
        }
        let back = inverse_haar(&a, &d);
        for (x, w) in back.iter().zip(y) {
            assert!((x - w).abs() < 1e-12);
        }
        // Denoise with γ = 2: details below 2 in magnitude are zeroed.
        let dz: Vec<f64> = d
            .iter()
            .map(|v| if v.abs() < 2.0 { 0.0 } else { *v })
            .collect();
        let den = inverse_haar(&a, &dz);
        for (x, w) in den.iter().zip([5.0, 5.0, 11.0, 11.0, 7.0, 7.0, 5.0, 5.0]) {
            assert!((x - w).abs() < 1e-12);
        }
        assert!((energy(&den) / 446.0 - 440.0 / 446.0).abs() < 1e-12);
    }

    #[test]
    fn tv_p15_daubechies_4_low_pass() {
        let h = daubechies4_low_pass();
        for (x, w) in h.iter().zip([0.4829629, 0.8365163, 0.2241439, -0.1294095]) {
            assert!((x - w).abs() < 1e-7);
        }
        assert!((h.iter().sum::<f64>() - std::f64::consts::SQRT_2).abs() < 1e-12);
        assert!((h.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
        let a1: f64 = h.iter().zip([1.0, 2.0, 3.0, 4.0]).map(|(a, b)| a * b).sum();
        assert!((a1 - 2.3107890).abs() < 1e-7);
    }
}
