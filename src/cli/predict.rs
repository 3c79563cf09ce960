//! `medrob predict`: runs one predictor of book ch. 8 (spec motion.md §4) on a recorded
//! trace (CSV: time plus 1–3 axes, equidistant samples) over a fixed horizon, and returns
//! the predicted series (CSV) and the spec's measures (§4.9, JSON). One predictor per axis;
//! the LMS family runs on the signal centred by the mean of its first 15 s (spec §4.1).

use std::path::Path;

use serde::Serialize;

use crate::bounds::fmt_num;
use crate::motion::measures;
use crate::motion::predict::Predictor;
use crate::motion::predictors::AnyPredictor;
use crate::motion::{Trace, TraceEnd};

pub use crate::motion::predictors::{Method, Params};

/// Run a motion predictor (book ch. 8) on a trace: the predicted series as CSV, the
/// measures (RMS, relative RMS, max error, jitter) as JSON.
#[derive(clap::Args)]
pub struct Args {
    /// The trace: CSV of time (s) plus 1–3 axes, equidistant samples.
    #[arg(long, value_name = "FILE")]
    trace: std::path::PathBuf,
    /// The predictor.
    #[arg(long, value_enum, default_value = "wlms")]
    method: Method,
    /// The horizon (ms): the latency to predict over (rounded to whole samples).
    #[arg(long, default_value_t = 100.0)]
    horizon_ms: f64,
    /// Evaluate the measures from this time (s after the first sample) on, and after the
    /// predictor's warm-up; a common start makes methods comparable.
    #[arg(long, default_value_t = 0.0)]
    eval_from_s: f64,
    /// A predictor parameter, e.g. --param order=1 (repeatable). By method: extrapolate
    /// order; mulin order, step, mu; lms taps, mu; nlms taps, mu, alpha; wlms levels, rows,
    /// mu, lambda; svr window, stride, rows, c, epsilon, sigma, refit; aosvr window, stride,
    /// rows, c, epsilon, sigma; wsvr levels, rows, c, epsilon, sigma; none and fast_lane
    /// none. A parameter the method does not read is an error.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    param: Vec<String>,
    /// Write the predicted series (CSV) here instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<std::path::PathBuf>,
    /// Write the measures (JSON) here instead of stderr.
    #[arg(long, value_name = "FILE")]
    measures: Option<std::path::PathBuf>,
}

/// Runs `medrob predict`.
pub fn main(a: Args) -> std::process::ExitCode {
    use super::answer::{bad_input, say, say_err};
    use crate::files::check_outputs;
    let outputs = crate::files::given(&[
        ("--out", a.out.as_deref()),
        ("--measures", a.measures.as_deref()),
    ]);
    if let Err(m) = check_outputs(&[("--trace", &a.trace)], &outputs) {
        return bad_input(m);
    }
    let (csv, m) = match run(&a.trace, a.method, a.horizon_ms, a.eval_from_s, &a.param) {
        Ok(r) => r,
        Err(e) => return bad_input(e),
    };
    let json = serde_json::to_string_pretty(&m).unwrap_or_default();
    let written = match &a.out {
        Some(path) => crate::files::write(path, csv).map_err(|e| format!("--out {e}")),
        None => {
            say(&csv);
            Ok(())
        }
    }
    .and_then(|()| match &a.measures {
        Some(path) => crate::files::write(path, &json).map_err(|e| format!("--measures {e}")),
        None => {
            say_err(&json);
            Ok(())
        }
    });
    match written {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => bad_input(e),
    }
}

/// Applies `key=value` from `--param` to `method`'s parameters.
fn set_param(p: &mut Params, method: Method, assignment: &str) -> Result<(), String> {
    let (key, v) = super::param_assignment(assignment)?;
    p.set_for(method, key, v).map_err(|e| {
        if e.starts_with("is not") {
            format!(
                "--param {key}: not a parameter ({})",
                crate::motion::predictors::PARAM_NAMES
            )
        } else {
            format!("--param {assignment}: {e}")
        }
    })
}

/// The measures of a run (spec §4.9), over the samples after the predictor's warm-up.
#[derive(Clone, Debug, Serialize)]
pub struct Measures {
    /// The trace read.
    pub trace: String,
    /// The method.
    pub method: Method,
    /// Its parameters.
    pub params: Params,
    /// Axes predicted.
    pub axes: usize,
    /// Sample period of the trace (s).
    pub dt_s: f64,
    /// Horizon asked (ms).
    pub horizon_ms: f64,
    /// Horizon used, in samples (the nearest whole number, spec A-30).
    pub horizon_samples: usize,
    /// First sample index of the evaluation (after the warm-up and `--eval-from-s`).
    pub evaluated_from: usize,
    /// Samples evaluated.
    pub evaluated: usize,
    /// RMS(y, ŷ) (trace units).
    pub rms: f64,
    /// RMS(y, y_δ): following with the latency.
    pub rms_no_prediction: f64,
    /// RMS(y, ŷ) / RMS(y, y_δ).
    pub relative_rms: f64,
    /// max ‖y − ŷ‖.
    pub max_error: f64,
    /// Jitter of ŷ (trace units per second).
    pub jitter_per_s: f64,
    /// A warning about the horizon not being a whole number of samples, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// Runs `method` on the trace at `path`: returns the CSV (t_s, each axis, each predicted
/// axis) and the measures. Errors name the file (and line) and are bad input.
pub fn run(
    path: &Path,
    method: Method,
    horizon_ms: f64,
    eval_from_s: f64,
    params: &[String],
) -> Result<(String, Measures), String> {
    let shown = path.display().to_string();
    let mut p = Params::defaults(method);
    for a in params {
        set_param(&mut p, method, a)?;
    }
    if !(0.0..=1e9).contains(&eval_from_s) {
        return Err(format!(
            "--eval-from-s {}: must be zero or a positive number of seconds",
            fmt_num(eval_from_s)
        ));
    }
    if !(horizon_ms > 0.0 && horizon_ms <= 1e6) {
        return Err(format!(
            "--horizon-ms {}: must be a positive number of milliseconds up to 1e6",
            fmt_num(horizon_ms)
        ));
    }
    let text = crate::assets::read_text_file(path, crate::assets::MAX_DATA_BYTES)
        .map_err(|e| format!("{shown}: {e}"))?;
    let trace = Trace::parse(&text, TraceEnd::Hold)
        .map_err(|e| format!("{shown}:{}: {}", e.line, e.kind))?;
    let t = trace.times();
    if t.len() < 3 {
        return Err(format!(
            "{shown}: {} samples; a prediction needs at least 3",
            t.len()
        ));
    }
    // The median step is the trace's period; every step must be within 1 % of it.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps[steps.len() / 2];
    if let Some(k) = (1..t.len()).find(|&k| ((t[k] - t[k - 1]) - dt).abs() > 0.01 * dt) {
        return Err(format!(
            "{shown}: sample {} (time {} s) is {:.6} s after the previous one, but the trace's period is {} s: predictors need equidistant samples (within 1 %)",
            k + 1,
            fmt_num(t[k]),
            t[k] - t[k - 1],
            fmt_num(dt)
        ));
    }
    let horizon_s = horizon_ms * 1e-3;
    let delta = (horizon_s / dt).round() as usize;
    if delta == 0 {
        return Err(format!(
            "--horizon-ms {horizon_ms}: shorter than half of the trace's sample period ({} ms)",
            dt * 1e3
        ));
    }
    if delta >= t.len() {
        return Err(format!(
            "--horizon-ms {horizon_ms}: {delta} samples, as long as the trace ({} samples)",
            t.len()
        ));
    }
    let warning = ((horizon_s - delta as f64 * dt).abs() > dt / 4.0).then(|| {
        format!(
            "the horizon {horizon_ms} ms is not a whole number of samples: {delta} samples ({} ms) used",
            delta as f64 * dt * 1e3
        )
    });
    let axes = trace.axes();
    let n = t.len();
    let centre_lms = method.needs_centring();
    let first_15 = t.iter().take_while(|&&s| s - t[0] < 15.0).count().max(1);
    // predicted[a][i]: the prediction of y_i, made at i − δ.
    let mut predicted = vec![vec![None; n]; axes];
    let mut warm = 0;
    for (a, out) in predicted.iter_mut().enumerate() {
        let c0 = if centre_lms {
            (0..first_15).map(|i| trace.sample(i, a)).sum::<f64>() / first_15 as f64
        } else {
            0.0
        };
        let mut pred = AnyPredictor::new_at(method, &p, delta, dt);
        for i in 0..n {
            let y_hat = if method == Method::None {
                Some(trace.sample(i, a))
            } else {
                pred.observe(t[i], trace.sample(i, a) - c0).map(|v| v + c0)
            };
            if i + delta < n {
                out[i + delta] = y_hat;
            }
        }
        warm = warm.max(out.iter().position(Option::is_some).unwrap_or(n));
    }
    if warm >= n {
        return Err(format!(
            "{shown}: {} predicts none of its {n} samples: its warm-up and the horizon of {delta} samples ({} ms) need more; give a longer trace or a shorter --horizon-ms",
            method.name(),
            fmt_num(delta as f64 * dt * 1e3)
        ));
    }
    // The evaluation starts after the warm-up and not before --eval-from-s (a common start
    // makes methods comparable, spec A-21).
    let warm = warm.max(t.partition_point(|&s| s - t[0] < eval_from_s));
    if warm >= n {
        return Err(format!(
            "--eval-from-s {eval_from_s}: the trace ends at {} s",
            t[n - 1] - t[0]
        ));
    }
    let truth: Vec<[f64; 3]> = (warm..n)
        .map(|i| std::array::from_fn(|a| if a < axes { trace.sample(i, a) } else { 0.0 }))
        .collect();
    let guess: Vec<[f64; 3]> = (warm..n)
        .map(|i| {
            std::array::from_fn(|a| {
                if a < axes {
                    predicted[a][i].unwrap_or(f64::NAN)
                } else {
                    0.0
                }
            })
        })
        .collect();
    let all: Vec<[f64; 3]> = (0..n)
        .map(|i| std::array::from_fn(|a| if a < axes { trace.sample(i, a) } else { 0.0 }))
        .collect();
    let rms = measures::rms(&truth, &guess);
    let rms_no = measures::delayed_rms(&all, delta, warm);
    let m = Measures {
        trace: shown,
        method,
        params: p,
        axes,
        dt_s: dt,
        horizon_ms,
        horizon_samples: delta,
        evaluated_from: warm,
        evaluated: n - warm,
        rms,
        rms_no_prediction: rms_no,
        relative_rms: rms / rms_no,
        max_error: measures::max_error(&truth, &guess),
        jitter_per_s: measures::jitter(&guess, dt),
        warning,
    };
    let mut csv = String::from("t_s");
    for a in 0..axes {
        csv.push_str(&format!(",y{a}"));
    }
    for a in 0..axes {
        csv.push_str(&format!(",predicted{a}"));
    }
    csv.push('\n');
    for i in 0..n {
        csv.push_str(&format!("{}", t[i]));
        for a in 0..axes {
            csv.push_str(&format!(",{}", trace.sample(i, a)));
        }
        for a in 0..axes {
            match predicted[a][i] {
                Some(v) => csv.push_str(&format!(",{v}")),
                None => csv.push(','),
            }
        }
        csv.push('\n');
    }
    Ok((csv, m))
}
