//! `medrob trace`: a breathing trace from generator G (spec motion.md §2.2) as CSV (time in
//! s, the signal in mm), the format `breathing.trace` and `medrob predict` read. The preset's
//! parameters can be changed one by one, so irregular breathing (longer pauses, more period
//! and depth jitter, drift) is one command away; the seed makes it reproducible.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::bounds::fmt_num;
use crate::motion::{Breathing, Preset};

/// Generate a breathing trace from generator G (spec motion §2.2) as CSV on stdout: a
/// preset with any of its parameters changed (irregular breathing on demand).
#[derive(clap::Args)]
pub struct Args {
    /// R0 (sine), R1 (realistic) or H1 (unit driver).
    #[arg(long, default_value = "R1")]
    preset: String,
    /// Length (s).
    #[arg(long, default_value_t = 120.0)]
    duration_s: f64,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 20.0)]
    rate_hz: f64,
    /// The seed of the cycle draws and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A generator parameter, e.g. --param pause_max_s=2.5 (repeatable): period_s,
    /// period_jitter, amplitude_mm, amplitude_jitter, shape_n, pause_max_s,
    /// inhale_fraction, drift_mm_per_min, cardiac_mm, noise_mm.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    param: Vec<String>,
}

/// Runs `medrob trace`.
pub fn main(a: Args) -> std::process::ExitCode {
    use super::answer::{bad_input, say};
    let preset = match a.preset.as_str() {
        "R0" | "r0" => Preset::R0,
        "R1" | "r1" => Preset::R1,
        "H1" | "h1" => Preset::H1,
        other => {
            return bad_input(format!(
                "--preset {}: one of R0, R1, H1",
                crate::text::escape_capped(other)
            ));
        }
    };
    match run(preset, a.duration_s, a.rate_hz, a.seed, &a.param) {
        Ok(csv) => {
            say(&csv);
            std::process::ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

/// The parameter names `--param` takes, as its error lists them.
fn names() -> String {
    RANGES.iter().map(|r| r.0).collect::<Vec<_>>().join(", ")
}

/// Each parameter's range: (name, low, high, low open, high open, unit). Lengths stay within
/// what a trace may hold ([`crate::motion::trace::MAX_MAGNITUDE`]), so that a generated
/// trace is one `predict` and `breathing.trace` read.
const RANGES: &[(&str, f64, f64, bool, bool, &str)] = &[
    ("period_s", 0.0, 600.0, true, false, " s"),
    ("period_jitter", 0.0, 1.0, false, true, ""),
    ("amplitude_mm", 0.0, 1e4, false, false, " mm"),
    ("amplitude_jitter", 0.0, 1.0, false, false, ""),
    ("shape_n", 0.0, 100.0, true, false, ""),
    ("pause_max_s", 0.0, 600.0, false, false, " s"),
    ("inhale_fraction", 0.0, 1.0, true, true, ""),
    ("drift_mm_per_min", -100.0, 100.0, false, false, " mm/min"),
    ("cardiac_mm", 0.0, 1e3, false, false, " mm"),
    ("noise_mm", 0.0, 1e3, false, false, " mm"),
];

/// Generates `duration_s` of `preset` at `rate_hz` with `params` (`key=value`) changed, drawn
/// from `seed`. Errors name the flag.
pub fn run(
    preset: Preset,
    duration_s: f64,
    rate_hz: f64,
    seed: u64,
    params: &[String],
) -> Result<String, String> {
    if !(duration_s > 0.0 && duration_s <= 86_400.0) {
        return Err(format!(
            "--duration-s {}: must be in (0, 86400] s",
            fmt_num(duration_s)
        ));
    }
    if !(rate_hz > 0.0 && rate_hz <= 10_000.0) || duration_s * rate_hz > 1e7 {
        return Err(format!(
            "--rate-hz {}: must be in (0, 10000] Hz, with at most 1e7 samples",
            fmt_num(rate_hz)
        ));
    }
    let mut g = preset.params(duration_s);
    g.rate_hz = rate_hz;
    for a in params {
        let (key, v) = super::param_assignment(a)?;
        let Some(&(_, lo, hi, lo_open, hi_open, unit)) = RANGES.iter().find(|r| r.0 == key) else {
            return Err(format!(
                "--param {}: not a parameter ({})",
                crate::text::escape_capped(key),
                names()
            ));
        };
        let above = if lo_open { v > lo } else { v >= lo };
        let below = if hi_open { v < hi } else { v <= hi };
        if !(above && below) {
            return Err(format!(
                "--param {key}={}: must be in {}{}, {}{}{unit}",
                fmt_num(v),
                if lo_open { "(" } else { "[" },
                fmt_num(lo),
                fmt_num(hi),
                if hi_open { ")" } else { "]" },
            ));
        }
        let slot = match key {
            "period_s" => &mut g.period_s,
            "period_jitter" => &mut g.period_jitter,
            "amplitude_mm" => &mut g.amplitude,
            "amplitude_jitter" => &mut g.amplitude_jitter,
            "shape_n" => &mut g.shape_n,
            "pause_max_s" => &mut g.pause_max_s,
            "inhale_fraction" => &mut g.inhale_fraction,
            "drift_mm_per_min" => &mut g.drift_per_min,
            "cardiac_mm" => &mut g.cardiac_amplitude,
            _ => &mut g.noise_sigma,
        };
        *slot = v;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let signal = if preset == Preset::R0 {
        Breathing::sine(g.clone())
    } else {
        Breathing::generate(g.clone(), &mut rng)
    }
    .map_err(|e| format!("--param: {e}"))?;
    let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let n = (duration_s * rate_hz).floor() as usize + 1;
    let mut csv = format!(
        "# Breathing trace from generator G (spec motion.md §2.2): preset {preset:?}, seed {seed}, {} s at {} Hz{}\nt_s, y_mm\n",
        fmt_num(duration_s),
        fmt_num(rate_hz),
        if params.is_empty() {
            String::new()
        } else {
            format!(", {}", params.join(", "))
        }
    );
    for k in 0..n {
        let t = k as f64 / rate_hz;
        let y = signal.sample(t, &mut noise);
        // Drift over a long trace can still carry it out of range: say so, never write it.
        if !crate::bounds::within(y, crate::motion::trace::MAX_MAGNITUDE) {
            return Err(format!(
                "the trace reaches {} mm at {} s: beyond the ±{} mm a trace may hold (lower amplitude_mm, drift_mm_per_min or --duration-s)",
                fmt_num(y),
                fmt_num(t),
                fmt_num(crate::motion::trace::MAX_MAGNITUDE)
            ));
        }
        csv.push_str(&format!("{:.4}, {:.4}\n", t, y));
    }
    Ok(csv)
}
