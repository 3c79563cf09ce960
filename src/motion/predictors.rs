//! The predictors of book ch. 8 by name, with the spec's default parameters (motion.md §9),
//! as one value type a controller can hold in its state and `medrob predict` can build from
//! flags; and the horizon of a controller, whose latency need not be a whole number of
//! samples (spec A-30).

use serde::{Deserialize, Serialize};

use super::fastlane::FastLane;
use super::predict::{Extrapolate, Lms, LmsForm, Mulin, Predictor};
use super::svr_predict::{SvrPredictor, SvrSettings};
use super::wavelet::Wlms;

/// The predictors by name.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// No prediction: the robot follows with the latency (the reference).
    None,
    /// Polynomial extrapolation of degree `order` from the last samples (control spec TV-41).
    Extrapolate,
    /// MULIN (§4.2).
    Mulin,
    /// LMS (§4.3).
    Lms,
    /// Normalised LMS (§4.3).
    Nlms,
    /// Wavelet-based LMS (§4.4).
    Wlms,
    /// The fast-lane selector over the spec's default bank (§4.8; its parameters are the
    /// bank's defaults).
    #[value(name = "fast_lane")]
    FastLane,
    /// SVRpred (§4.5): an RBF ε-SVR on a window of past samples, refitted in batch every
    /// `refit` samples.
    Svr,
    /// SVRpred learnt online every sample (§4.6: AOSVR, incremental on the sliding window).
    Aosvr,
    /// wSVR (§4.7): the wLMS feature row into the online SVR.
    Wsvr,
}

impl Method {
    /// The names a scene or a flag may give.
    pub const NAMES: &'static str =
        "none, extrapolate, mulin, lms, nlms, wlms, fast_lane, svr, aosvr, wsvr";

    /// The parameters ([`Params::set`] names) this method reads; the others would be
    /// silently unused.
    pub fn parameters(self) -> &'static [&'static str] {
        match self {
            Method::None => &[],
            Method::Extrapolate => &["order"],
            Method::Mulin => &["order", "step", "mu"],
            Method::Lms => &["taps", "mu"],
            Method::Nlms => &["taps", "mu", "alpha"],
            Method::Wlms => &["levels", "rows", "mu", "lambda"],
            // The bank's members keep their own defaults.
            Method::FastLane => &[],
            Method::Svr => &["window", "stride", "rows", "c", "epsilon", "sigma", "refit"],
            Method::Aosvr => &["window", "stride", "rows", "c", "epsilon", "sigma"],
            Method::Wsvr => &["levels", "rows", "c", "epsilon", "sigma"],
        }
    }

    /// The method's name as a flag or a scene writes it.
    pub fn name(self) -> &'static str {
        match self {
            Method::None => "none",
            Method::Extrapolate => "extrapolate",
            Method::Mulin => "mulin",
            Method::Lms => "lms",
            Method::Nlms => "nlms",
            Method::Wlms => "wlms",
            Method::FastLane => "fast_lane",
            Method::Svr => "svr",
            Method::Aosvr => "aosvr",
            Method::Wsvr => "wsvr",
        }
    }

    /// Whether the method needs a signal centred by a reference (the LMS family has no bias
    /// term, spec §4.1).
    pub fn needs_centring(self) -> bool {
        matches!(self, Method::Lms | Method::Nlms)
    }
}

/// Predictor parameters (spec §9 defaults), each settable by name.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Params {
    /// MULIN order k, or the extrapolation's degree.
    pub order: usize,
    /// MULIN look-back s in samples (0: the horizon).
    pub step: usize,
    /// Step size (LMS, nLMS) or smoothing (MULIN, wLMS).
    pub mu: f64,
    /// LMS/nLMS taps M.
    pub taps: usize,
    /// nLMS regulariser α.
    pub alpha: f64,
    /// wLMS depth J.
    pub levels: usize,
    /// Training rows: wLMS's M, the SVR predictors' L.
    pub rows: usize,
    /// wLMS ridge λ.
    pub lambda: f64,
    /// SVR input window s (samples).
    pub window: usize,
    /// SVR input stride τ (samples).
    pub stride: usize,
    /// SVR box C.
    pub c: f64,
    /// SVR tube half-width ε (signal units, mm).
    pub epsilon: f64,
    /// SVR RBF width σ (signal units, mm).
    pub sigma: f64,
    /// SVRpred's batch refit interval (samples).
    pub refit: usize,
}

/// The parameter names [`Params::set`] takes.
pub const PARAM_NAMES: &str =
    "order, step, mu, taps, alpha, levels, rows, lambda, window, stride, c, epsilon, sigma, refit";

impl Params {
    /// The spec's defaults for `method`.
    pub fn defaults(method: Method) -> Self {
        let mu = match method {
            Method::Lms => 2e-4,
            Method::Nlms => 0.2,
            _ => 1.0,
        };
        Self {
            order: 0,
            step: 0,
            mu,
            taps: if method == Method::Lms { 5 } else { 3 },
            alpha: 1e-4,
            levels: 3,
            rows: if matches!(method, Method::Svr | Method::Aosvr | Method::Wsvr) {
                200
            } else {
                100
            },
            lambda: 1e-6,
            window: 5,
            stride: 1,
            c: 100.0,
            epsilon: 0.05,
            sigma: 10.0,
            refit: 5,
        }
    }

    /// Sets parameter `key` of `method` to `value`: a parameter the method does not read is
    /// an error too (it would be accepted and ignored).
    pub fn set_for(&mut self, method: Method, key: &str, value: f64) -> Result<(), String> {
        if PARAM_NAMES.split(", ").any(|n| n == key) && !method.parameters().contains(&key) {
            let takes = method.parameters();
            return Err(format!(
                "does not apply to {}, which takes {}",
                method.name(),
                if takes.is_empty() {
                    "no parameters".to_string()
                } else {
                    takes.join(", ")
                }
            ));
        }
        self.set(key, value)
    }

    /// Sets parameter `key` to `value`; the error says what the value must be.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), String> {
        let count = |lo: usize, hi: usize| -> Result<usize, String> {
            (value.fract() == 0.0 && value >= lo as f64 && value <= hi as f64)
                .then_some(value as usize)
                .ok_or_else(|| format!("must be a whole number from {lo} to {hi}"))
        };
        let real = |lo: f64, hi: f64, open_low: bool| -> Result<f64, String> {
            (value.is_finite() && value <= hi && (value > lo || (!open_low && value == lo)))
                .then_some(value)
                .ok_or_else(|| {
                    format!(
                        "must be a number in {}{lo}, {hi}]",
                        if open_low { "(" } else { "[" }
                    )
                })
        };
        match key {
            "order" => self.order = count(0, 6)?,
            "step" => self.step = count(0, 1000)?,
            "mu" => self.mu = real(0.0, 10.0, true)?,
            "taps" => self.taps = count(1, 1000)?,
            "alpha" => self.alpha = real(0.0, 1e6, false)?,
            "levels" => self.levels = count(1, 8)?,
            "rows" => self.rows = count(1, 5000)?,
            "lambda" => self.lambda = real(0.0, 1e6, false)?,
            "window" => self.window = count(1, 100)?,
            "stride" => self.stride = count(1, 100)?,
            // Above 1e4 the dual on a breathing window is so ill-conditioned that neither
            // solver keeps a real-time budget.
            "c" => self.c = real(0.0, 1e4, true)?,
            "epsilon" => self.epsilon = real(0.0, 1e6, false)?,
            "sigma" => self.sigma = real(0.0, 1e9, true)?,
            "refit" => self.refit = count(1, 10_000)?,
            _ => return Err(format!("is not a parameter ({PARAM_NAMES})")),
        }
        Ok(())
    }
}

/// A named parameter version of a predictor (the book's "versions" of §8.5).
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// Short key.
    pub key: &'static str,
    /// Name and parameters, for reports.
    pub label: &'static str,
    /// The method.
    pub method: Method,
    /// Its parameters.
    pub params: Params,
}

/// The fast lane's default bank (spec §4.8), by [`Variant::key`].
pub const FAST_LANE_BANK: [&str; 6] = ["mulin0", "mulin1", "nlms", "lms", "wlms2", "wlms3"];

/// Every predictor version the benchmark compares and the fast lane draws from: the spec's
/// defaults (§9) and the variants ST-5 names.
pub fn variants() -> Vec<Variant> {
    let with = |m: Method, f: &dyn Fn(&mut Params)| {
        let mut p = Params::defaults(m);
        f(&mut p);
        p
    };
    let v = |key, label, method, params| Variant {
        key,
        label,
        method,
        params,
    };
    vec![
        v("none", "none", Method::None, with(Method::None, &|_| {})),
        v(
            "extrapolate1",
            "extrapolate order 1",
            Method::Extrapolate,
            with(Method::Extrapolate, &|p| p.order = 1),
        ),
        v(
            "mulin0",
            "mulin order 0",
            Method::Mulin,
            with(Method::Mulin, &|_| {}),
        ),
        v(
            "mulin1",
            "mulin order 1, mu 0.5",
            Method::Mulin,
            with(Method::Mulin, &|p| {
                p.order = 1;
                p.mu = 0.5
            }),
        ),
        v(
            "lms",
            "lms M 5, mu 2e-4",
            Method::Lms,
            with(Method::Lms, &|_| {}),
        ),
        v(
            "nlms",
            "nlms M 3, mu 0.2",
            Method::Nlms,
            with(Method::Nlms, &|_| {}),
        ),
        v(
            "wlms3",
            "wlms J 3, M 100",
            Method::Wlms,
            with(Method::Wlms, &|_| {}),
        ),
        v(
            "wlms2",
            "wlms J 2, M 100",
            Method::Wlms,
            with(Method::Wlms, &|p| p.levels = 2),
        ),
        v(
            "wlms3_200",
            "wlms J 3, M 200",
            Method::Wlms,
            with(Method::Wlms, &|p| p.rows = 200),
        ),
        v(
            "svr",
            "svrpred s 5, L 200, batch every 5",
            Method::Svr,
            with(Method::Svr, &|_| {}),
        ),
        v(
            "aosvr",
            "aosvr s 5, L 200, online",
            Method::Aosvr,
            with(Method::Aosvr, &|_| {}),
        ),
        v(
            "wsvr",
            "wsvr J 3, M 200, online",
            Method::Wsvr,
            with(Method::Wsvr, &|_| {}),
        ),
    ]
}

/// The spec's default fast-lane bank (§4.8): MULIN 0 (μ = 1), MULIN 1 (μ = 0.5), nLMS
/// (M = 3, μ = 0.2), LMS (M = 5, μ = 2e-4), wLMS J = 2 and J = 3 (M = 100), over `horizon`
/// samples of period `dt_s`, scored over `window_s`, with hysteresis `h`.
pub fn default_fast_lane(
    horizon: usize,
    dt_s: f64,
    window_s: f64,
    h: f64,
) -> FastLane<AnyPredictor> {
    let all = variants();
    let bank = FAST_LANE_BANK
        .iter()
        .filter_map(|k| all.iter().find(|v| v.key == *k))
        .map(|v| {
            (
                v.key.to_string(),
                AnyPredictor::new(v.method, &v.params, horizon.max(1)),
                v.method.needs_centring(),
            )
        })
        .collect();
    FastLane::new(bank, horizon, dt_s, window_s, h)
}

/// Any predictor of [`Method`], as a value (Clone, comparable), behind the spec's contract.
#[derive(Clone, Debug, PartialEq)]
pub enum AnyPredictor {
    /// Returns the sample itself (no prediction).
    Identity,
    /// MULIN.
    Mulin(Mulin),
    /// Polynomial extrapolation.
    Extrapolate(Extrapolate),
    /// LMS or nLMS.
    Lms(Lms),
    /// wLMS.
    Wlms(Box<Wlms>),
    /// The fast-lane selector.
    FastLane(Box<FastLane<AnyPredictor>>),
    /// SVRpred, AOSVR or wSVR.
    Svr(Box<SvrPredictor>),
}

impl AnyPredictor {
    /// `method` with parameters `p` over a horizon of `delta` samples (≥ 1), on a stream of
    /// the book's 50-ms period.
    pub fn new(method: Method, p: &Params, delta: usize) -> Self {
        Self::new_at(method, p, delta, 0.05)
    }

    /// [`Self::new`] on a stream of period `dt_s` (the fast lane's scoring window and
    /// centring are in seconds).
    pub fn new_at(method: Method, p: &Params, delta: usize, dt_s: f64) -> Self {
        let delta = delta.max(1);
        let step = if p.step == 0 { delta } else { p.step };
        match method {
            Method::None => AnyPredictor::Identity,
            Method::Mulin => AnyPredictor::Mulin(Mulin::new(p.order, delta, step, p.mu)),
            Method::Extrapolate => AnyPredictor::Extrapolate(Extrapolate::new(p.order, delta)),
            Method::Lms => AnyPredictor::Lms(Lms::plain(p.taps, delta, p.mu, LmsForm::Standard)),
            Method::Nlms => {
                AnyPredictor::Lms(Lms::nlms(p.taps, delta, p.mu, p.alpha, LmsForm::Standard))
            }
            Method::Wlms => AnyPredictor::Wlms(Box::new(Wlms::new(
                p.levels,
                &vec![2; p.levels + 1],
                p.rows,
                delta,
                p.mu,
                p.lambda,
            ))),
            Method::FastLane => {
                AnyPredictor::FastLane(Box::new(default_fast_lane(delta, dt_s, 10.0, 0.0)))
            }
            Method::Svr | Method::Aosvr | Method::Wsvr => {
                let s = SvrSettings {
                    rows: p.rows,
                    c: p.c,
                    epsilon: p.epsilon,
                    sigma: p.sigma,
                    tol: 1e-3,
                };
                AnyPredictor::Svr(Box::new(match method {
                    Method::Svr => SvrPredictor::batch(p.window, p.stride, delta, s, p.refit),
                    Method::Aosvr => SvrPredictor::online(p.window, p.stride, delta, s),
                    _ => SvrPredictor::wavelet(p.levels, &vec![2; p.levels + 1], delta, s),
                }))
            }
        }
    }
}

impl AnyPredictor {
    /// Whether it predicts at all (the identity does not: nothing to interpolate over the
    /// rest of the horizon either).
    pub fn predicts(&self) -> bool {
        !matches!(self, AnyPredictor::Identity)
    }
}

impl Predictor for AnyPredictor {
    fn observe(&mut self, t_s: f64, y: f64) -> Option<f64> {
        match self {
            AnyPredictor::Identity => Some(y),
            AnyPredictor::Mulin(p) => p.observe(t_s, y),
            AnyPredictor::Extrapolate(p) => p.observe(t_s, y),
            AnyPredictor::Lms(p) => p.observe(t_s, y),
            AnyPredictor::Wlms(p) => p.observe(t_s, y),
            AnyPredictor::FastLane(p) => p.observe(t_s, y),
            AnyPredictor::Svr(p) => p.observe(t_s, y),
        }
    }

    fn reset(&mut self) {
        match self {
            AnyPredictor::Identity => {}
            AnyPredictor::Mulin(p) => p.reset(),
            AnyPredictor::Extrapolate(p) => p.reset(),
            AnyPredictor::Lms(p) => p.reset(),
            AnyPredictor::Wlms(p) => p.reset(),
            AnyPredictor::FastLane(p) => p.reset(),
            AnyPredictor::Svr(p) => p.reset(),
        }
    }
}

/// A horizon of `horizon_s` on a stream of period `dt_s`, split as spec A-30 does into the
/// nearest whole number of samples δ ≥ 1 the predictor runs at, and the rest `r` (in
/// samples, |r| ≤ ½ once the horizon is at least half a period): the prediction for
/// `t_n + horizon` interpolates the predictor's consecutive outputs,
/// `ŷ_{n+δ} + r (ŷ_{n+δ} − ŷ_{n+δ−1})`, so a latency between samples is not rounded away.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Horizon {
    /// Whole samples δ.
    pub samples: usize,
    /// The rest r (samples).
    pub rest: f64,
}

impl Horizon {
    /// Splits `horizon_s` (≥ 0) on period `dt_s` (> 0).
    pub fn new(horizon_s: f64, dt_s: f64) -> Self {
        let exact = (horizon_s / dt_s).max(0.0);
        let samples = (exact.round() as usize).max(1);
        Self {
            samples,
            rest: exact - samples as f64,
        }
    }

    /// The prediction for the whole horizon from the predictor's output now and its
    /// previous one.
    pub fn blend(&self, now: f64, previous: Option<f64>) -> f64 {
        match previous {
            Some(p) if self.rest != 0.0 => now + self.rest * (now - p),
            _ => now,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fractional_horizon_is_exact_for_a_ramp() {
        // Extrapolation of degree 1 is exact on a ramp at any whole horizon; the blend makes
        // it exact between samples too.
        for horizon_s in [0.1, 0.115, 0.13, 0.02, 0.07] {
            let dt = 0.05;
            let h = Horizon::new(horizon_s, dt);
            let mut p = AnyPredictor::new(
                Method::Extrapolate,
                &Params {
                    order: 1,
                    ..Params::defaults(Method::Extrapolate)
                },
                h.samples,
            );
            let mut previous = None;
            for n in 0..40 {
                let t = n as f64 * dt;
                let y = 3.0 * t - 1.0;
                if let Some(v) = p.observe(t, y) {
                    let got = h.blend(v, previous);
                    if previous.is_some() {
                        assert!(
                            (got - (3.0 * (t + horizon_s) - 1.0)).abs() < 1e-12,
                            "{horizon_s} {n}"
                        );
                    }
                    previous = Some(v);
                }
            }
            assert!(h.rest.abs() <= 0.5 + 1e-12 || horizon_s < dt / 2.0);
        }
    }

    #[test]
    fn parameters_out_of_range_are_refused_with_the_range() {
        let mut p = Params::defaults(Method::Wlms);
        assert!(p.set("levels", 0.0).unwrap_err().contains("1 to 8"));
        assert!(p.set("mu", f64::NAN).is_err());
        assert!(p.set("rows", 2.5).is_err());
        assert!(p.set("nope", 1.0).unwrap_err().contains("not a parameter"));
        p.set("rows", 50.0).unwrap();
        assert_eq!(p.rows, 50);
    }
}
