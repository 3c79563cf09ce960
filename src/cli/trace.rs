//! `medrob trace`: a breathing trace from generator G (spec motion.md §2.2) as CSV (time in
//! s, the signal in mm), the format `breathing.trace` and `medrob predict` read. The preset's
//! parameters can be changed one by one, so irregular breathing (longer pauses, more period
//! and depth jitter, drift) is one command away; the seed makes it reproducible.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::bounds::fmt_num;
use crate::motion::{Breathing, Preset};

/// The parameter names `--param` takes.
pub const NAMES: &str = "period_s, period_jitter, amplitude_mm, amplitude_jitter, shape_n, pause_max_s, inhale_fraction, drift_mm_per_min, cardiac_mm, noise_mm";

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
            "noise_mm" => &mut g.noise_sigma,
            other => return Err(format!("--param {other}: not a parameter ({NAMES})")),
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
        csv.push_str(&format!("{:.4}, {:.4}\n", t, signal.sample(t, &mut noise)));
    }
    Ok(csv)
}
