//! `medrob bench prediction`: every predictor of book ch. 8 on the R1 preset (spec
//! motion.md §2.2) at a 115 ms horizon: the relative RMS (spec eq. 8.61; mean and worst
//! over the seeds), the jitter, and the cost per sample in µs. The horizon is not a whole
//! number of 50-ms samples: each predictor runs at δ = 2 and the rest is interpolated
//! ([`Horizon`]); the reference ("no prediction") holds the last sample for the same 115 ms.
//! Spec §5 goals on R1: wLMS ≤ 0.47, MULIN ≤ 0.55, SVRpred ≤ 0.50, LMS ≤ 0.75, wSVR ≤ wLMS,
//! and the ranking wLMS < MULIN0 < LMS; the book's Table 8.3 ordering over its clinical
//! database, wLMS < MULIN < SVRpred < LMS, is reported too (the spec's own prototype has
//! SVRpred ahead of MULIN on R1). The costs are wall-clock figures of this machine, for comparison
//! between the predictors of one run.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::motion::predict::Predictor;
use crate::motion::predictors::{AnyPredictor, Horizon, Method, Params, variants};
use crate::motion::{Breathing, Preset};

/// One predictor's figures.
#[derive(Clone, Debug, Serialize)]
pub struct PredictorFigures {
    /// Name and parameters.
    pub name: String,
    /// Mean relative RMS over the seeds.
    pub relative_rms_mean: f64,
    /// Worst relative RMS over the seeds.
    pub relative_rms_worst: f64,
    /// Mean jitter of the predicted curve (mm/s).
    pub jitter_mm_per_s: f64,
    /// Wall time per sample (µs), mean over the runs.
    pub us_per_sample: f64,
}

/// The benchmark's JSON.
#[derive(Clone, Debug, Serialize)]
pub struct PredictionBench {
    /// The signal.
    pub preset: &'static str,
    /// Seconds per seed.
    pub duration_s: f64,
    /// Seeds run (0..seeds).
    pub seeds: u64,
    /// Horizon (ms).
    pub horizon_ms: f64,
    /// Evaluation from this time on (s), after every warm-up.
    pub eval_from_s: f64,
    /// The predictors.
    pub predictors: Vec<PredictorFigures>,
    /// The spec §5 goals, each with its measured value.
    pub spec_goals: Vec<Goal>,
    /// The spec §5 ranking on R1: wLMS < MULIN (order 0) < LMS.
    pub spec_ranking_holds: bool,
    /// Book Table 8.3's ordering of the means, wLMS (J = 3) < MULIN (order 0) < SVRpred <
    /// LMS.
    pub table_8_3_ordering_holds: bool,
    /// Those four by their mean relative RMS here, best first.
    pub table_8_3_order_measured: Vec<&'static str>,
}

/// One goal of spec §5: the mean relative RMS at most `limit`.
#[derive(Clone, Debug, Serialize)]
pub struct Goal {
    /// What is bounded.
    pub goal: String,
    /// Measured.
    pub value: f64,
    /// The bound.
    pub limit: f64,
    /// value ≤ limit.
    pub met: bool,
}

fn bank() -> Vec<(String, Method, Params)> {
    let mut bank: Vec<(String, Method, Params)> = variants()
        .into_iter()
        .map(|v| (v.label.to_string(), v.method, v.params))
        .collect();
    bank.push((
        "fast lane (default bank, W 10 s)".into(),
        Method::FastLane,
        Params::defaults(Method::FastLane),
    ));
    bank
}

/// Runs the bench over `seeds` seeds of `duration_s` each.
pub fn run(seeds: u64, duration_s: f64) -> Result<PredictionBench, String> {
    let dt = 0.05;
    let horizon_s = 0.115;
    let eval_from_s = 60.0_f64.min(duration_s / 2.0);
    let h = Horizon::new(horizon_s, dt);
    let n = (duration_s / dt) as usize;
    let mut signals = Vec::new();
    for seed in 0..seeds {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let b = Breathing::preset(Preset::R1, duration_s, &mut rng).map_err(|e| e.to_string())?;
        let mut noise = ChaCha8Rng::seed_from_u64(seed + 1000);
        // The samples, and the truth at each sample's time plus the horizon.
        let y: Vec<f64> = (0..n)
            .map(|k| b.sample(k as f64 * dt, &mut noise))
            .collect();
        let ahead: Vec<f64> = (0..n)
            .map(|k| b.sample(k as f64 * dt + horizon_s, &mut noise))
            .collect();
        signals.push((y, ahead));
    }
    let first = (eval_from_s / dt) as usize;
    let mut out = Vec::new();
    for (name, method, params) in bank() {
        let mut rels = Vec::new();
        let mut jitter = 0.0;
        let mut wall = 0.0;
        for (y, ahead) in &signals {
            let c0 = if method.needs_centring() {
                let k = (15.0 / dt) as usize;
                y[..k.min(n)].iter().sum::<f64>() / k.min(n).max(1) as f64
            } else {
                0.0
            };
            let mut p = AnyPredictor::new_at(method, &params, h.samples, dt);
            let mut previous = None;
            let mut guess = vec![f64::NAN; n];
            let start = Instant::now();
            for k in 0..n {
                if let Some(v) = p.observe(k as f64 * dt, y[k] - c0) {
                    guess[k] = if p.predicts() {
                        h.blend(v, previous)
                    } else {
                        v
                    } + c0;
                    previous = Some(v);
                }
            }
            wall += start.elapsed().as_secs_f64() / n as f64;
            let (mut e_p, mut e_n) = (0.0, 0.0);
            let mut path = 0.0;
            for k in first..n {
                let g = if guess[k].is_finite() { guess[k] } else { y[k] };
                e_p += (ahead[k] - g).powi(2);
                e_n += (ahead[k] - y[k]).powi(2);
                if k > first {
                    let g0 = if guess[k - 1].is_finite() {
                        guess[k - 1]
                    } else {
                        y[k - 1]
                    };
                    path += (g - g0).abs();
                }
            }
            rels.push((e_p / e_n).sqrt());
            jitter += path / ((n - first - 1) as f64 * dt);
        }
        let s = signals.len().max(1) as f64;
        out.push(PredictorFigures {
            name,
            relative_rms_mean: rels.iter().sum::<f64>() / s,
            relative_rms_worst: rels.iter().copied().fold(0.0, f64::max),
            jitter_mm_per_s: jitter / s,
            us_per_sample: wall / s * 1e6,
        });
    }
    // A predictor's figures by the start of its name; NaN when the bank has none.
    let figure = |prefix: &str, of: fn(&PredictorFigures) -> f64| {
        out.iter()
            .find(|p| p.name.starts_with(prefix))
            .map_or(f64::NAN, of)
    };
    let mean = |prefix: &str| figure(prefix, |p| p.relative_rms_mean);
    // ST-5's thresholds hold for every seed: the goals bound the worst seed.
    let worst = |prefix: &str| figure(prefix, |p| p.relative_rms_worst);
    let cost = |prefix: &str| figure(prefix, |p| p.us_per_sample);
    let mut four = [
        ("wLMS", mean("wlms J 3, M 100")),
        ("MULIN", mean("mulin order 0")),
        ("SVRpred", mean("svrpred")),
        ("LMS", mean("lms")),
    ];
    let ordering = four.windows(2).all(|w| w[0].1 < w[1].1);
    let goal = |goal: &str, value: f64, limit: f64| Goal {
        goal: goal.to_string(),
        value,
        limit,
        met: value <= limit,
    };
    let (wlms, mulin, lms) = (four[0].1, four[1].1, four[3].1);
    let spec_goals = vec![
        goal("wLMS ≤ 0.47 (worst seed)", worst("wlms J 3, M 100"), 0.47),
        goal(
            "MULIN order 0 ≤ 0.55 (worst seed)",
            worst("mulin order 0"),
            0.55,
        ),
        goal("SVRpred ≤ 0.50 (worst seed)", worst("svrpred"), 0.50),
        goal("LMS ≤ 0.75 (worst seed)", worst("lms"), 0.75),
        goal("wSVR ≤ wLMS (means)", mean("wsvr"), wlms),
        // ST-16: the cost per step, reported (never a CI gate: these machines are shared).
        goal(
            "ST-16: wLMS (M 100) ≤ 1000 µs/step",
            cost("wlms J 3, M 100"),
            1000.0,
        ),
        goal("ST-16: MULIN ≤ 1000 µs/step", cost("mulin order 0"), 1000.0),
        goal("ST-16: LMS ≤ 1000 µs/step", cost("lms"), 1000.0),
        goal("ST-16: nLMS ≤ 1000 µs/step", cost("nlms"), 1000.0),
        goal("ST-16: AOSVR L = 200 ≤ 5000 µs/step", cost("aosvr"), 5000.0),
    ];
    let spec_ranking_holds = wlms < mulin && mulin < lms;
    four.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(PredictionBench {
        preset: "R1",
        duration_s,
        seeds,
        horizon_ms: horizon_s * 1e3,
        eval_from_s,
        predictors: out,
        spec_goals,
        spec_ranking_holds,
        table_8_3_ordering_holds: ordering,
        table_8_3_order_measured: four.iter().map(|f| f.0).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ST-16 (spec motion §7): the cost per step of every predictor is reported with its
    /// goal, in the benchmark's output, not as a hard gate (tests never assert wall-clock
    /// times): each ST-16 line is there with a finite cost.
    #[test]
    fn st_16_the_prediction_bench_reports_each_predictors_cost_against_its_goal() {
        let b = run(1, 60.0).unwrap();
        let st16: Vec<&Goal> = b
            .spec_goals
            .iter()
            .filter(|g| g.goal.starts_with("ST-16"))
            .collect();
        assert_eq!(st16.len(), 5, "{:?}", b.spec_goals);
        for g in st16 {
            assert!(g.value.is_finite() && g.value > 0.0, "{g:?}");
        }
        assert!(b.predictors.iter().all(|p| p.us_per_sample.is_finite()));
    }
}
