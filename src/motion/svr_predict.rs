//! SVR-based prediction (book §8.4; spec motion.md §4.5–4.7): an ε-SVR with the RBF kernel
//! learns the map from an input row at sample m to `y_{m+δ}` over the latest L rows whose
//! targets are known, and predicts `ŷ_{n+δ} = f(x_n)`.
//! - **SVRpred**: the input is the window `(y_{m−(s−1)τ}, …, y_{m−τ}, y_m)` of s past values
//!   at stride τ; the model is refitted in batch every few samples.
//! - **AOSVR**: the same input, learnt online every sample ([`OnlineSvr`]).
//! - **wSVR**: the wLMS feature row (§4.4.2) as the input, learnt online.
//!
//! The RBF kernel is translation invariant and Σθ = 0 makes the fit invariant to an offset
//! of y, so the samples need no centring.

use std::collections::VecDeque;

use super::online_svr::OnlineSvr;
use super::predict::Predictor;
use super::svr::{Kernel, Svr};
use super::wavelet::{ATrous, wavelet_features, wavelet_history};

/// SMO iterations a batch refit may take.
const BATCH_BUDGET: usize = 30_000;

/// What the SVR sees of the past.
#[derive(Clone, Debug, PartialEq)]
pub enum Inputs {
    /// `length` samples at spacing `stride` (SVRpred, AOSVR).
    Window {
        /// s.
        length: usize,
        /// τ.
        stride: usize,
    },
    /// The wLMS feature row of depth `levels` with `scale_lengths` (wSVR).
    Wavelet {
        /// J.
        levels: usize,
        /// a_1..a_{J+1}.
        scale_lengths: Vec<usize>,
    },
}

/// How the window's model is trained.
#[derive(Clone, Debug, PartialEq)]
enum Training {
    /// A batch SMO fit every `every` samples over the stored rows.
    Batch {
        every: usize,
        rows: VecDeque<(Vec<f64>, f64)>,
        model: Option<Svr>,
        since_fit: usize,
    },
    /// One learn and one un-learn per sample.
    Online(Box<OnlineSvr>),
}

/// The SVR parameters (spec §4.5/§4.7 defaults: L = 200, C = 100, ε = 0.05 mm, σ = 10 mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SvrSettings {
    /// L, the training rows.
    pub rows: usize,
    /// C.
    pub c: f64,
    /// ε (signal units).
    pub epsilon: f64,
    /// The RBF width σ (signal units).
    pub sigma: f64,
    /// SMO tolerance (spec: 1e-3 in production).
    pub tol: f64,
}

impl Default for SvrSettings {
    fn default() -> Self {
        Self {
            rows: 200,
            c: 100.0,
            epsilon: 0.05,
            sigma: 10.0,
            tol: 1e-3,
        }
    }
}

/// An SVR predictor over horizon δ (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct SvrPredictor {
    inputs: Inputs,
    horizon: usize,
    settings: SvrSettings,
    /// Raw samples, newest last (window inputs).
    history: VecDeque<f64>,
    history_len: usize,
    /// The decomposition (wavelet inputs).
    decomposition: Option<ATrous>,
    training: Training,
}

impl SvrPredictor {
    fn build(inputs: Inputs, horizon: usize, settings: SvrSettings, batch_every: usize) -> Self {
        let horizon = horizon.max(1);
        let settings = SvrSettings {
            rows: settings.rows.max(1),
            c: if settings.c > 0.0 && settings.c.is_finite() {
                settings.c
            } else {
                100.0
            },
            epsilon: if settings.epsilon >= 0.0 && settings.epsilon.is_finite() {
                settings.epsilon
            } else {
                0.05
            },
            sigma: if settings.sigma > 0.0 && settings.sigma.is_finite() {
                settings.sigma
            } else {
                10.0
            },
            tol: if settings.tol > 0.0 && settings.tol.is_finite() {
                settings.tol
            } else {
                1e-3
            },
        };
        let inputs = match inputs {
            Inputs::Window { length, stride } => Inputs::Window {
                length: length.max(1),
                stride: stride.max(1),
            },
            Inputs::Wavelet {
                levels,
                scale_lengths,
            } => {
                let levels = levels.clamp(1, 8);
                let mut a: Vec<usize> = scale_lengths.iter().map(|&v| v.max(1)).collect();
                a.resize(levels + 1, 2);
                Inputs::Wavelet {
                    levels,
                    scale_lengths: a,
                }
            }
        };
        let (history_len, decomposition) = match &inputs {
            Inputs::Window { length, stride } => ((length - 1) * stride + horizon + 1, None),
            Inputs::Wavelet {
                levels,
                scale_lengths,
            } => (
                0,
                Some(ATrous::new(
                    *levels,
                    wavelet_history(*levels, scale_lengths, 1, horizon),
                )),
            ),
        };
        let kernel = Kernel::Rbf {
            gamma: 1.0 / (2.0 * settings.sigma * settings.sigma),
        };
        let batch = |every: usize| Training::Batch {
            every,
            rows: VecDeque::with_capacity(settings.rows + 1),
            model: None,
            since_fit: 0,
        };
        let training = if batch_every == 0 {
            // The settings were sanitised above, so this succeeds; were it ever to fail, a
            // refit every sample is the same model without the incremental bookkeeping.
            match OnlineSvr::new(
                kernel,
                settings.rows,
                settings.c,
                settings.epsilon,
                settings.tol,
            ) {
                Ok(svr) => Training::Online(Box::new(svr)),
                Err(_) => batch(1),
            }
        } else {
            batch(batch_every)
        };
        Self {
            inputs,
            horizon,
            settings,
            history: VecDeque::with_capacity(history_len + 1),
            history_len,
            decomposition,
            training,
        }
    }

    /// SVRpred: window inputs, refitted in batch every `refit_every` ≥ 1 samples.
    pub fn batch(
        length: usize,
        stride: usize,
        horizon: usize,
        s: SvrSettings,
        refit_every: usize,
    ) -> Self {
        Self::build(
            Inputs::Window { length, stride },
            horizon,
            s,
            refit_every.max(1),
        )
    }

    /// AOSVR: window inputs, learnt online.
    pub fn online(length: usize, stride: usize, horizon: usize, s: SvrSettings) -> Self {
        Self::build(Inputs::Window { length, stride }, horizon, s, 0)
    }

    /// wSVR: the wLMS feature row, learnt online.
    pub fn wavelet(levels: usize, scale_lengths: &[usize], horizon: usize, s: SvrSettings) -> Self {
        Self::build(
            Inputs::Wavelet {
                levels,
                scale_lengths: scale_lengths.to_vec(),
            },
            horizon,
            s,
            0,
        )
    }

    /// The input row of the sample `back` before the newest, if it exists and is finite.
    fn row(&self, back: usize) -> Option<Vec<f64>> {
        match &self.inputs {
            Inputs::Window { length, stride } => {
                let n = self.history.len();
                let span = (length - 1) * stride + back;
                if n <= span {
                    return None;
                }
                let newest = n - 1 - back;
                let row: Vec<f64> = (0..*length)
                    .rev()
                    .map(|i| self.history[newest - i * stride])
                    .collect();
                row.iter().all(|v| v.is_finite()).then_some(row)
            }
            Inputs::Wavelet {
                levels,
                scale_lengths,
            } => wavelet_features(self.decomposition.as_ref()?, *levels, scale_lengths, back),
        }
    }
}

impl Predictor for SvrPredictor {
    fn observe(&mut self, _t_s: f64, y: f64) -> Option<f64> {
        match &mut self.decomposition {
            Some(d) => d.push(y),
            None => {
                if self.history.len() == self.history_len {
                    self.history.pop_front();
                }
                self.history.push_back(y);
            }
        }
        // The row δ samples back now has its target: y_n.
        let pair = self.row(self.horizon).filter(|_| y.is_finite());
        let rows = self.settings.rows;
        let ready = match &mut self.training {
            Training::Online(svr) => {
                if let Some(x) = pair {
                    // Refused only for a non-finite sample, which `row` already excludes.
                    let _ = svr.learn(&x, y);
                }
                svr.is_full()
            }
            Training::Batch {
                every,
                rows: stored,
                model,
                since_fit,
            } => {
                if let Some(x) = pair {
                    if stored.len() == rows {
                        stored.pop_front();
                    }
                    stored.push_back((x, y));
                    *since_fit += 1;
                }
                if stored.len() == rows && (model.is_none() || *since_fit >= *every) {
                    let (xs, ys): (Vec<Vec<f64>>, Vec<f64>) = stored.iter().cloned().unzip();
                    let kernel = Kernel::Rbf {
                        gamma: 1.0 / (2.0 * self.settings.sigma * self.settings.sigma),
                    };
                    // Within a bounded budget (an ill-conditioned window, e.g. a huge C, must
                    // not stall the stream): SMO's feasible point where it stopped is the
                    // model; a fit that fails outright keeps the previous one.
                    if let Ok((m, _converged)) = Svr::fit_within(
                        &xs,
                        &ys,
                        kernel,
                        self.settings.c,
                        self.settings.epsilon,
                        self.settings.tol,
                        BATCH_BUDGET,
                    ) {
                        *model = Some(m);
                    }
                    *since_fit = 0;
                }
                model.is_some()
            }
        };
        if !ready {
            return None;
        }
        let x = self.row(0)?;
        let out = match &self.training {
            Training::Online(svr) => svr.predict(&x),
            Training::Batch { model, .. } => model.as_ref()?.predict(&x),
        };
        out.is_finite().then_some(out)
    }

    fn reset(&mut self) {
        *self = Self::build(
            self.inputs.clone(),
            self.horizon,
            self.settings,
            match &self.training {
                Training::Batch { every, .. } => *every,
                Training::Online(_) => 0,
            },
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::predict::tests::{r1, relative};
    use crate::motion::wavelet::Wlms;

    /// ST-7 on R0: the noise-free sinusoid is learnt almost exactly (ε = 0.01).
    #[test]
    fn st_7_svr_prediction_on_r0() {
        let y: Vec<f64> = (0..2400)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / 80.0).sin())
            .collect();
        let s = SvrSettings {
            epsilon: 0.01,
            ..SvrSettings::default()
        };
        let (batch, _) = relative(&mut SvrPredictor::batch(5, 1, 2, s, 5), &y, false);
        let (online, _) = relative(&mut SvrPredictor::online(5, 1, 2, s), &y, false);
        assert!(batch < 0.02 && online < 0.02, "{batch} {online}");
    }

    /// ST-7 on R1 (150 s, seeds 0–3, ε = 0.05): ≤ 0.50, batch refit every 5 samples and
    /// online; ST-8: wSVR ≤ 0.45 and better than wLMS on average.
    #[test]
    fn st_7_and_st_8_svr_predictors_on_r1() {
        let (mut wsvr_sum, mut wlms_sum) = (0.0, 0.0);
        for seed in 0..4 {
            let y = &r1(seed)[..3000];
            let s = SvrSettings::default();
            let (batch, _) = relative(&mut SvrPredictor::batch(5, 1, 2, s, 5), y, false);
            let (online, _) = relative(&mut SvrPredictor::online(5, 1, 2, s), y, false);
            assert!(batch <= 0.50, "seed {seed}: SVRpred {batch}");
            assert!(online <= 0.50, "seed {seed}: AOSVR {online}");
            let (w, _) = relative(&mut SvrPredictor::wavelet(3, &[2; 4], 2, s), y, false);
            assert!(w <= 0.45, "seed {seed}: wSVR {w}");
            let (l, _) = relative(&mut Wlms::new(3, &[2; 4], 100, 2, 1.0, 1e-6), y, false);
            wsvr_sum += w;
            wlms_sum += l;
        }
        assert!(wsvr_sum < wlms_sum, "wSVR {wsvr_sum} vs wLMS {wlms_sum}");
    }

    #[test]
    fn non_finite_samples_are_skipped_and_reset_forgets() {
        let mut p = SvrPredictor::online(
            3,
            1,
            1,
            SvrSettings {
                rows: 5,
                ..SvrSettings::default()
            },
        );
        let mut out = Vec::new();
        for k in 0..60 {
            let y = if k == 20 {
                f64::NAN
            } else {
                (k as f64 * 0.3).sin()
            };
            out.push(p.observe(k as f64, y));
        }
        // The window is full (5 rows) by k = 9; a row holding the NaN (k = 20..22 for a
        // 3-sample window) is neither predicted from nor learnt, and prediction resumes.
        assert!(
            out[10..20].iter().all(|v| v.is_some_and(f64::is_finite)),
            "{out:?}"
        );
        assert!(out[20..23].iter().all(Option::is_none), "{out:?}");
        assert!(
            out[30..].iter().all(|v| v.is_some_and(f64::is_finite)),
            "{out:?}"
        );
        let last = out[59];
        assert!(last.is_some_and(f64::is_finite));
        p.reset();
        assert_eq!(p.observe(0.0, 1.0), None);
    }
}
