//! Tremor filtering of a master's position stream (book §9.1; spec
//! planning-replication-control.md §3.2): the band filter on the causal à trous
//! decomposition (TF-B, the default), the book's regression-predict-threshold method (TF-A,
//! with a least-squares polynomial in time as the deterministic reference or an online ε-SVR
//! as the book has it), and the safety clamp both share. Per axis on 3-D positions;
//! orientation is not filtered (spec §3.2.2 [P]). Lengths in the caller's unit.

use std::collections::VecDeque;

use nalgebra::{Complex, Vector3};

use super::online_svr::OnlineSvr;
use super::svr::Kernel;
use super::wavelet::ATrous;

/// Spec §3.2.1: `|H_cj(f)|`, the gain of `c_j`, the causal moving average of `N = 2^j`
/// samples at rate `fs` (as a complex response, so that band responses can be differenced).
pub fn coarse_response(j: usize, f: f64, fs: f64) -> Complex<f64> {
    let n = (1usize << j) as f64;
    let w = std::f64::consts::TAU * f / fs;
    // Σ_{k<N} e^{−iwk} / N, written as a sum so that f = 0 and the zeros need no limits.
    let mut s = Complex::new(0.0, 0.0);
    for k in 0..(1usize << j) {
        s += Complex::from_polar(1.0, -w * k as f64);
    }
    s / n
}

/// The response of band `W_j = c_{j−1} − c_j` at frequency `f`.
pub fn band_response(j: usize, f: f64, fs: f64) -> Complex<f64> {
    coarse_response(j - 1, f, fs) - coarse_response(j, f, fs)
}

/// Where band `W_j` peaks and its −3 dB span (Hz), found on a 0.01-Hz grid up to `fs/2`.
pub fn band_span(j: usize, fs: f64) -> (f64, f64, f64) {
    let steps = (fs / 2.0 / 0.01).round() as usize;
    let gain = |k: usize| band_response(j, k as f64 * 0.01, fs).norm();
    let (mut peak_k, mut peak) = (0, 0.0);
    for k in 0..=steps {
        let g = gain(k);
        if g > peak {
            (peak_k, peak) = (k, g);
        }
    }
    let half = peak / std::f64::consts::SQRT_2;
    let lo = (0..=peak_k)
        .rev()
        .find(|&k| gain(k) < half)
        .map_or(0, |k| k + 1);
    let hi = (peak_k..=steps)
        .find(|&k| gain(k) < half)
        .map_or(steps, |k| k - 1);
    (peak_k as f64 * 0.01, lo as f64 * 0.01, hi as f64 * 0.01)
}

/// Spec §3.2.2 default gains [P]: 0 for every band whose −3 dB span reaches `f_lo` or above
/// (noise and tremor), 1 for the others.
pub fn default_gains(levels: usize, fs: f64, f_lo: f64) -> Vec<f64> {
    (1..=levels)
        .map(|j| if band_span(j, fs).2 >= f_lo { 0.0 } else { 1.0 })
        .collect()
}

/// TF-B (book §9.1 method B, the default): `y = Σ_j g_j W_j + c_J` on each axis; the input
/// passes through until every band exists (n < 2^J − 1). With every gain 0 this is exactly
/// the moving average of the last 2^J samples (spec TV-26), zero at `k fs / 2^J`, delayed by
/// `(2^J − 1)/2` samples.
#[derive(Clone, Debug, PartialEq)]
pub struct BandFilter {
    gains: Vec<f64>,
    axes: [ATrous; 3],
}

impl BandFilter {
    /// J = `gains.len()` bands, each kept by its gain in [0, 1].
    pub fn new(gains: Vec<f64>) -> Self {
        let levels = gains.len();
        Self {
            axes: std::array::from_fn(|_| ATrous::new(levels, 1)),
            gains,
        }
    }

    /// Samples before the output is filtered: 2^J − 1.
    pub fn warm_up(&self) -> u64 {
        (1u64 << self.gains.len()) - 1
    }

    /// Filters one sample.
    pub fn filter(&mut self, x: &Vector3<f64>) -> Vector3<f64> {
        let levels = self.gains.len();
        let mut out = *x;
        for (axis, a) in self.axes.iter_mut().enumerate() {
            a.push(x[axis]);
            if a.len() < (1u64 << levels) {
                continue;
            }
            let mut y = a.coarse(levels, 0);
            for (j, g) in self.gains.iter().enumerate() {
                if *g != 0.0 {
                    y += g * a.band(j + 1, 0);
                }
            }
            out[axis] = y;
        }
        out
    }

    /// Forgets the past (a clutch re-engaged).
    pub fn reset(&mut self) {
        for a in &mut self.axes {
            a.clear();
        }
    }
}

/// How TF-A predicts the next sample from its window.
#[derive(Clone, Debug, PartialEq)]
pub enum Regressor {
    /// Least-squares polynomial of this degree (≤ 2) in time: the deterministic reference.
    Polynomial(usize),
    /// An online ε-SVR on time (the book's method), with its kernel, box C and tube ε.
    Svr {
        /// The kernel on the (sample-index) time.
        kernel: Kernel,
        /// Box C.
        c: f64,
        /// Tube ε (the signal's unit).
        epsilon: f64,
    },
}

/// TF-A (book §9.1 method A): regress the last `window` samples on time, predict the next,
/// and output the prediction while the master's step is ≤ `delta`; a larger step is intended
/// motion: the raw sample goes out, the window is cleared, and samples pass through
/// unfiltered until the window is full again (spec TV-29).
#[derive(Clone, Debug, PartialEq)]
pub struct RegressionFilter {
    window: usize,
    delta: f64,
    regressor: Regressor,
    past: VecDeque<Vector3<f64>>,
    /// Sample index of `past[0]`.
    first: u64,
    svr: Option<[OnlineSvr; 3]>,
}

/// Errors of the filters' parameters.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TremorError {
    /// A parameter out of range.
    #[error("{name} = {value} {why}")]
    Parameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
}

impl RegressionFilter {
    /// A filter over `window` ≥ 3 samples with threshold `delta` > 0.
    pub fn new(window: usize, delta: f64, regressor: Regressor) -> Result<Self, TremorError> {
        if window < 3 {
            return Err(TremorError::Parameter {
                name: "window",
                value: window as f64,
                why: "must be at least 3 samples",
            });
        }
        if !(delta > 0.0) || !delta.is_finite() {
            return Err(TremorError::Parameter {
                name: "delta",
                value: delta,
                why: "must be positive and finite",
            });
        }
        if let Regressor::Polynomial(d) = regressor
            && d > 2
        {
            return Err(TremorError::Parameter {
                name: "degree",
                value: d as f64,
                why: "must be 0, 1 or 2",
            });
        }
        let svr = match &regressor {
            Regressor::Svr { kernel, c, epsilon } => {
                let make = || {
                    OnlineSvr::new(*kernel, window, *c, *epsilon, 1e-9).map_err(|_| {
                        TremorError::Parameter {
                            name: "svr",
                            value: *c,
                            why: "C and ε must be positive and finite",
                        }
                    })
                };
                Some([make()?, make()?, make()?])
            }
            Regressor::Polynomial(_) => None,
        };
        Ok(Self {
            window,
            delta,
            regressor,
            past: VecDeque::with_capacity(window + 1),
            first: 0,
            svr,
        })
    }

    /// Filters sample `x` (the n-th): the prediction from the window, or `x` itself.
    pub fn filter(&mut self, x: &Vector3<f64>) -> Vector3<f64> {
        let n = self.first + self.past.len() as u64;
        let step_ok = self
            .past
            .back()
            .is_none_or(|last| (x - last).norm() <= self.delta);
        let out = if !step_ok {
            self.past.clear();
            if let Some(s) = self.svr.as_mut() {
                for m in s.iter_mut() {
                    while !m.is_empty() {
                        m.forget_oldest();
                    }
                }
            }
            self.first = n;
            *x
        } else if self.past.len() < self.window {
            *x
        } else {
            self.predict(n).unwrap_or(*x)
        };
        self.past.push_back(*x);
        let t = [self.time(n)];
        if let Some(s) = self.svr.as_mut() {
            for (axis, m) in s.iter_mut().enumerate() {
                if m.is_full() {
                    m.forget_oldest();
                }
                // A failed update leaves the window as it was; the next full window predicts.
                let _ = m.learn(&t, x[axis]);
            }
        }
        if self.past.len() > self.window {
            self.past.pop_front();
            self.first += 1;
        }
        out
    }

    /// The regression's time of sample n, centred near the window so the fits stay well
    /// conditioned however long the run.
    fn time(&self, n: u64) -> f64 {
        (n % 1_000_000) as f64 / self.window as f64
    }

    fn predict(&self, n: u64) -> Option<Vector3<f64>> {
        match &self.regressor {
            Regressor::Polynomial(degree) => {
                let mut out = Vector3::zeros();
                // Times relative to the newest sample: t = −(k−1) … 0, predicting t = 1.
                let k = self.past.len();
                let d = *degree + 1;
                let mut a = nalgebra::DMatrix::zeros(k, d);
                for i in 0..k {
                    let t = i as f64 - (k - 1) as f64;
                    for p in 0..d {
                        a[(i, p)] = t.powi(p as i32);
                    }
                }
                let svd = a.svd(true, true);
                for axis in 0..3 {
                    let b = nalgebra::DVector::from_iterator(k, self.past.iter().map(|v| v[axis]));
                    let c = svd.solve(&b, 1e-12).ok()?;
                    out[axis] = c.iter().sum();
                }
                Some(out)
            }
            Regressor::Svr { .. } => {
                let s = self.svr.as_ref()?;
                let t = [self.time(n)];
                Some(Vector3::new(
                    s[0].predict(&t),
                    s[1].predict(&t),
                    s[2].predict(&t),
                ))
            }
        }
    }
}

/// Spec §3.2.2 safety clamp (book §9.1: filtering never changes the commanded position by
/// more than a threshold): `filtered` moved onto the ball of radius `delta_safe` about `raw`,
/// and whether it had to be.
pub fn clamp_to_raw(
    raw: &Vector3<f64>,
    filtered: &Vector3<f64>,
    delta_safe: f64,
) -> (Vector3<f64>, bool) {
    let d = filtered - raw;
    let n = d.norm();
    if n > delta_safe && n.is_finite() {
        (raw + d * (delta_safe / n), true)
    } else if !n.is_finite() {
        (*raw, true)
    } else {
        (*filtered, false)
    }
}

/// The amplitude of the `f`-Hz component of `x` sampled at `fs` (Goertzel, by a direct DFT
/// bin at `f`): how much tremor is left.
pub fn amplitude_at(x: &[f64], f: f64, fs: f64) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let w = std::f64::consts::TAU * f / fs;
    let mut s = Complex::new(0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        s += Complex::from_polar(*v, -w * k as f64);
    }
    2.0 * s.norm() / x.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn atrous_rows(y: &[f64], levels: usize) -> Vec<Vec<f64>> {
        let mut a = ATrous::new(levels, y.len() + 1);
        let mut rows = Vec::new();
        for v in y {
            a.push(*v);
            rows.push((0..=levels).map(|j| a.coarse(j, 0)).collect());
        }
        rows
    }

    #[test]
    fn tv_24_atrous_ramp() {
        let y: Vec<f64> = (0..9).map(f64::from).collect();
        let rows = atrous_rows(&y, 2);
        for (n, r) in rows.iter().enumerate() {
            if n >= 1 {
                assert_relative_eq!(r[1], n as f64 - 0.5, epsilon = 1e-12);
                assert_relative_eq!(r[0] - r[1], 0.5, epsilon = 1e-12);
            } else {
                assert!(r[1].is_nan());
            }
            if n >= 3 {
                assert_relative_eq!(r[2], n as f64 - 1.5, epsilon = 1e-12);
                assert_relative_eq!(r[1] - r[2], 1.0, epsilon = 1e-12);
                assert_relative_eq!((r[0] - r[1]) + (r[1] - r[2]) + r[2], y[n], epsilon = 1e-12);
            } else {
                assert!(r[2].is_nan());
            }
        }
    }

    #[test]
    fn tv_25_atrous_impulse() {
        let mut y = vec![0.0; 9];
        y[4] = 8.0;
        let rows = atrous_rows(&y, 3);
        let col = |j: usize| -> Vec<f64> { rows.iter().map(|r| r[j]).collect() };
        let (c1, c2, c3) = (col(1), col(2), col(3));
        for n in 1..9 {
            assert_relative_eq!(c1[n], if n == 4 || n == 5 { 4.0 } else { 0.0 });
        }
        for n in 3..9 {
            assert_relative_eq!(c2[n], if (4..=7).contains(&n) { 2.0 } else { 0.0 });
        }
        for n in 7..9 {
            assert_relative_eq!(c3[n], 1.0);
        }
        assert_relative_eq!(c2[7] - c3[7], 1.0);
        assert_relative_eq!(c2[8] - c3[8], -1.0);
    }

    #[test]
    fn tv_26_coarsest_level_is_the_moving_average() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let y: Vec<f64> = (0..64).map(|_| normal.sample(&mut rng)).collect();
        let rows = atrous_rows(&y, 3);
        for n in 7..64 {
            let ma: f64 = y[n - 7..=n].iter().sum::<f64>() / 8.0;
            assert!((rows[n][3] - ma).abs() < 1e-12);
            let bands: f64 = (1..=3).map(|j| rows[n][j - 1] - rows[n][j]).sum();
            assert!((bands + rows[n][3] - y[n]).abs() < 1e-12);
        }
    }

    #[test]
    fn tv_27_gains_of_the_coarsest_level() {
        let rows = [
            (160.0, 4, [0.984, 0.235, 0.000, 0.157], 46.9),
            (100.0, 4, [0.959, 0.194, 0.192, 0.042], 75.0),
            (200.0, 4, [0.990, 0.451, 0.235, 0.042], 37.5),
            (80.0, 3, [0.984, 0.238, 0.000, 0.162], 43.8),
        ];
        for (fs, j, gains, delay_ms) in rows {
            for (f, g) in [1.0, 8.0, 10.0, 12.0].iter().zip(gains) {
                let got = coarse_response(j, *f, fs).norm();
                assert!((got - g).abs() < 5e-4, "fs {fs} J {j} f {f}: {got} vs {g}");
            }
            let n = (1usize << j) as f64;
            assert!(((n - 1.0) / (2.0 * fs) * 1e3 - delay_ms).abs() < 0.05);
        }
    }

    /// The −3 dB table of spec §3.2.1 (peaks and spans of W1..W5 at three rates).
    #[test]
    fn band_spans_match_the_spec_table() {
        type Band = (f64, f64, f64);
        let table: [(f64, [Band; 5]); 3] = [
            (
                100.0,
                [
                    (50.0, 25.0, 50.0),
                    (19.6, 9.7, 30.4),
                    (9.4, 4.6, 14.7),
                    (4.65, 2.3, 7.3),
                    (2.3, 1.1, 3.6),
                ],
            ),
            (
                160.0,
                [
                    (80.0, 40.0, 80.0),
                    (31.4, 15.5, 48.7),
                    (15.0, 7.4, 23.5),
                    (7.45, 3.7, 11.7),
                    (3.7, 1.8, 5.8),
                ],
            ),
            (
                200.0,
                [
                    (100.0, 50.0, 100.0),
                    (39.2, 19.3, 60.8),
                    (18.8, 9.2, 29.4),
                    (9.3, 4.6, 14.6),
                    (4.6, 2.3, 7.3),
                ],
            ),
        ];
        for (fs, bands) in table {
            for (j, (peak, lo, hi)) in bands.iter().enumerate() {
                let (p, l, h) = band_span(j + 1, fs);
                let tol = |v: f64| 0.06 + 0.01 * v;
                assert!(
                    (p - peak).abs() <= tol(*peak),
                    "fs {fs} W{}: peak {p}",
                    j + 1
                );
                assert!((l - lo).abs() <= tol(*lo), "fs {fs} W{}: lo {l}", j + 1);
                assert!((h - hi).abs() <= tol(*hi), "fs {fs} W{}: hi {h}", j + 1);
            }
        }
        // The default gains remove every band at 160 Hz, J = 4 (TV-43's "all g = 0"), and
        // keep W4 at 100 Hz, whose span (2.3–7.3 Hz) stays below 8 Hz.
        assert_eq!(default_gains(4, 160.0, 8.0), vec![0.0; 4]);
        assert_eq!(default_gains(4, 100.0, 8.0), vec![0.0, 0.0, 0.0, 1.0]);
    }

    /// TV-28: a 10 mm/s ramp with a 0.1-mm 10-Hz tremor at 160 Hz, J = 4, every band removed:
    /// the tremor is gone and the ramp lags by exactly 7.5 samples.
    #[test]
    fn tv_28_ramp_with_tremor() {
        let fs = 160.0;
        for noise in [0.0f64, 0.01] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(28);
            let normal = Normal::new(0.0, noise.max(1e-300)).unwrap();
            let mut f = BandFilter::new(vec![0.0; 4]);
            let mut out = Vec::new();
            for n in 0..800 {
                let t = n as f64 / fs;
                let x = 10.0 * t
                    + 0.1 * (std::f64::consts::TAU * 10.0 * t).sin()
                    + if noise > 0.0 {
                        normal.sample(&mut rng)
                    } else {
                        0.0
                    };
                let y = f.filter(&Vector3::new(x, 0.0, 0.0));
                if n >= 15 {
                    out.push((t, y.x));
                }
            }
            let resid: Vec<f64> = out.iter().map(|(t, y)| y - 10.0 * (t - 0.046875)).collect();
            if noise == 0.0 {
                assert!(resid.iter().all(|r| r.abs() < 1e-9), "ramp lag");
                assert!(amplitude_at(&resid, 10.0, fs) < 1e-9);
            } else {
                // Noise of σ/√16 is left; the tremor is not.
                assert!(amplitude_at(&resid, 10.0, fs) < 0.003);
            }
        }
        for f in [8.0, 9.0, 10.0, 11.0, 12.0] {
            assert!(coarse_response(4, f, fs).norm() <= 0.24, "{f} Hz");
        }
    }

    /// TV-29: a 2-mm step is output unchanged at once, and the next k − 1 outputs are raw.
    #[test]
    fn tv_29_step_passes_through() {
        let k = 32;
        let mut f = RegressionFilter::new(k, 0.14, Regressor::Polynomial(1)).unwrap();
        let fs = 160.0;
        let x = |n: usize| {
            let t = n as f64 / fs;
            let step = if n >= 100 { 2.0 } else { 0.0 };
            Vector3::new(
                step + 0.05 * (std::f64::consts::TAU * 10.0 * t).sin(),
                0.0,
                0.0,
            )
        };
        for n in 0..100 {
            let y = f.filter(&x(n));
            if n >= k {
                assert!((y - x(n)).norm() > 1e-6, "filtered at {n}");
            }
        }
        let y = f.filter(&x(100));
        assert_eq!(y, x(100));
        for n in 101..100 + k {
            assert_eq!(f.filter(&x(n)), x(n), "sample {n}");
        }
        assert_ne!(f.filter(&x(100 + k)), x(100 + k));
        // The spec's property (§3.2.2): a line over k samples of a pure 10-Hz sine leaves
        // 36 % of it at k = 32 (k = 48: 15 %, k = 16: 135 %). Those are the figures at
        // 200 Hz; at the 160 Hz the spec names they are 50 %, 33 % and 103 % (README,
        // deviations). Both rates are asserted: method A stays weak either way.
        for (fs, k, left) in [
            (200.0, 16, 1.351),
            (200.0, 32, 0.361),
            (200.0, 48, 0.147),
            (160.0, 16, 1.025),
            (160.0, 32, 0.496),
            (160.0, 48, 0.327),
        ] {
            let mut f = RegressionFilter::new(k, 10.0, Regressor::Polynomial(1)).unwrap();
            let mut out = Vec::new();
            for n in 0..1600 {
                let t = n as f64 / fs;
                let y = f.filter(&Vector3::new(
                    (std::f64::consts::TAU * 10.0 * t).sin(),
                    0.0,
                    0.0,
                ));
                if n >= 160 {
                    out.push(y.x);
                }
            }
            let a = amplitude_at(&out, 10.0, fs);
            assert!((a - left).abs() < 0.01, "{fs} Hz, k {k}: {a}");
        }
    }

    #[test]
    fn tf_a_with_an_svr_follows_a_slow_motion() {
        let kernel = Kernel::Linear;
        let mut f = RegressionFilter::new(
            16,
            1.0,
            Regressor::Svr {
                kernel,
                c: 100.0,
                epsilon: 0.001,
            },
        )
        .unwrap();
        let mut last = Vector3::zeros();
        for n in 0..200 {
            let x = Vector3::new(0.01 * n as f64, 0.0, 0.0);
            last = f.filter(&x);
            assert!(last.iter().all(|v| v.is_finite()));
        }
        assert!((last.x - 1.99).abs() < 0.02, "{}", last.x);
        assert!(RegressionFilter::new(2, 0.1, Regressor::Polynomial(1)).is_err());
        assert!(RegressionFilter::new(8, f64::NAN, Regressor::Polynomial(1)).is_err());
        assert!(RegressionFilter::new(8, 0.1, Regressor::Polynomial(3)).is_err());
    }

    #[test]
    fn tv_30_safety_clamp() {
        let raw = Vector3::new(1.0, 2.0, 3.0);
        let dir = Vector3::new(0.6, 0.0, 0.8);
        let (out, clamped) = clamp_to_raw(&raw, &(raw + dir * 2.0), 0.5);
        assert!(clamped);
        assert_relative_eq!((out - raw).norm(), 0.5, epsilon = 1e-12);
        assert_relative_eq!((out - raw).normalize(), dir, epsilon = 1e-12);
        let (same, c) = clamp_to_raw(&raw, &(raw + dir * 0.3), 0.5);
        assert!(!c);
        assert_eq!(same, raw + dir * 0.3);
        let (nan, c) = clamp_to_raw(&raw, &Vector3::new(f64::NAN, 0.0, 0.0), 0.5);
        assert!(c);
        assert_eq!(nan, raw);
    }
}
