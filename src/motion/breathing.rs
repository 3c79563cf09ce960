//! The synthetic breathing generator G of spec motion.md §2.2, exactly: cycles with jittered
//! period, amplitude and end-exhale pause, a warped sin^(2n) pulse with inhale fraction r,
//! drift, a cardiac component at 4× the breathing rate, and white noise.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Every parameter of generator G (spec motion §2.2). Lengths are in the unit of
/// `amplitude` (mm in the presets), times in s.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratorParams {
    /// D: the cycles cover at least D + 10 s.
    pub duration_s: f64,
    /// fs: the rate at which the reference signal is sampled (the simulation may evaluate
    /// the signal at any time; fs only matters to callers that sample at it).
    pub rate_hz: f64,
    /// T0: nominal period.
    pub period_s: f64,
    /// σ_T: relative period jitter, T_k = T0 (1 + σ_T u_k).
    pub period_jitter: f64,
    /// A0: nominal peak-to-peak amplitude.
    pub amplitude: f64,
    /// σ_A: relative amplitude jitter, A_k = A0 (1 + σ_A v_k).
    pub amplitude_jitter: f64,
    /// n: shape exponent of sin(πψ)^(2n).
    pub shape_n: f64,
    /// P_max: longest end-exhale pause, P_k = P_max w_k.
    pub pause_max_s: f64,
    /// r: fraction of T_k spent inhaling.
    pub inhale_fraction: f64,
    /// Baseline drift per minute.
    pub drift_per_min: f64,
    /// a_c: cardiac amplitude.
    pub cardiac_amplitude: f64,
    /// Cardiac frequency as a multiple of 1/T0 (4 in the spec).
    pub cardiac_ratio: f64,
    /// σ: white measurement noise.
    pub noise_sigma: f64,
    /// τ: lag of the driver, y(t) uses b(t − τ).
    pub lag_s: f64,
}

/// The named presets of spec motion §2.2.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub enum Preset {
    /// "sine": y = A sin(2πt/T), A = 10 mm, T = 4 s, fs = 20 Hz (analytic tests).
    R0,
    /// "realistic": jittered cycles with pauses, drift, heartbeat and noise.
    R1,
    /// "hysteresis pair": a unit driver at 50 Hz, no pause, drift or heartbeat.
    H1,
}

impl Preset {
    /// Every preset, for messages.
    pub const ALL: [Preset; 3] = [Preset::R0, Preset::R1, Preset::H1];

    /// The preset's parameters with the cycles covering `duration_s` (the spec's D is
    /// 300 s for R1 and H1; a run sets its own).
    pub fn params(self, duration_s: f64) -> GeneratorParams {
        match self {
            // R0 is a pure sine; these parameters describe it for the fields callers read
            // (period, peak-to-peak amplitude 2A, rate); `Breathing` evaluates it as a sine.
            Preset::R0 => GeneratorParams {
                duration_s,
                rate_hz: 20.0,
                period_s: 4.0,
                period_jitter: 0.0,
                amplitude: 20.0,
                amplitude_jitter: 0.0,
                shape_n: 1.0,
                pause_max_s: 0.0,
                inhale_fraction: 0.5,
                drift_per_min: 0.0,
                cardiac_amplitude: 0.0,
                cardiac_ratio: 4.0,
                noise_sigma: 0.0,
                lag_s: 0.0,
            },
            Preset::R1 => GeneratorParams {
                duration_s,
                rate_hz: 20.0,
                period_s: 4.0,
                period_jitter: 0.15,
                amplitude: 10.0,
                amplitude_jitter: 0.15,
                shape_n: 2.0,
                pause_max_s: 1.0,
                inhale_fraction: 0.4,
                drift_per_min: 1.0,
                cardiac_amplitude: 0.5,
                cardiac_ratio: 4.0,
                noise_sigma: 0.1,
                lag_s: 0.0,
            },
            Preset::H1 => GeneratorParams {
                duration_s,
                rate_hz: 50.0,
                period_s: 4.0,
                period_jitter: 0.1,
                amplitude: 1.0,
                amplitude_jitter: 0.1,
                shape_n: 2.0,
                pause_max_s: 0.0,
                inhale_fraction: 0.4,
                drift_per_min: 0.0,
                cardiac_amplitude: 0.0,
                cardiac_ratio: 4.0,
                noise_sigma: 0.0,
                lag_s: 0.0,
            },
        }
    }
}

/// One breathing cycle of G: it starts at `start_s`, breathes for `period_s` with
/// peak-to-peak `amplitude`, then rests for `pause_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cycle {
    /// e_k.
    pub start_s: f64,
    /// T_k.
    pub period_s: f64,
    /// A_k.
    pub amplitude: f64,
    /// P_k.
    pub pause_s: f64,
}

/// Parameters G cannot work with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SignalError {
    /// A parameter is outside its range.
    #[error("`{name}` = {value} {why}")]
    Parameter {
        /// The parameter's field name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The range it must lie in.
        why: &'static str,
    },
    /// The cycles covering the duration would be too many to keep.
    #[error(
        "{cycles} breathing cycles (duration {duration_s} s / period {period_s} s) is more than {max}"
    )]
    TooManyCycles {
        /// Cycles needed.
        cycles: f64,
        /// D.
        duration_s: f64,
        /// T0.
        period_s: f64,
        /// The limit.
        max: usize,
    },
}

/// At most this many cycles are drawn (4·10⁶ s of breathing at 4 s).
pub const MAX_CYCLES: usize = 1_000_000;

/// A breathing signal: the cycle draws of G (or the R0 sine) for one seed, immutable once
/// drawn. The per-sample noise is drawn by the caller's stream ([`Breathing::sample`]), so
/// the deterministic part can be evaluated anywhere, at any lag, in any order.
#[derive(Clone, Debug, PartialEq)]
pub struct Breathing {
    params: GeneratorParams,
    sine: bool,
    cycles: Vec<Cycle>,
}

fn check(name: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), SignalError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SignalError::Parameter { name, value, why })
    }
}

impl Breathing {
    /// The R0 sine y = (A0/2) sin(2πt/T0) of `params` (A0 is peak-to-peak).
    pub fn sine(params: GeneratorParams) -> Result<Self, SignalError> {
        check(
            "period_s",
            params.period_s,
            params.period_s > 0.0,
            "must be > 0",
        )?;
        check(
            "amplitude",
            params.amplitude,
            params.amplitude >= 0.0,
            "must be ≥ 0",
        )?;
        Ok(Self {
            params,
            sine: true,
            cycles: Vec::new(),
        })
    }

    /// The preset's signal: R0 as a sine, R1 and H1 as cycles drawn from `rng`.
    pub fn preset(p: Preset, duration_s: f64, rng: &mut ChaCha8Rng) -> Result<Self, SignalError> {
        match p {
            Preset::R0 => Self::sine(p.params(duration_s)),
            _ => Self::generate(p.params(duration_s), rng),
        }
    }

    /// Step 1 of G: draws u_k, v_k ~ U(−1, 1) and w_k ~ U(0, 1), in this order, per cycle
    /// until e_k > D + 10 s.
    pub fn generate(params: GeneratorParams, rng: &mut ChaCha8Rng) -> Result<Self, SignalError> {
        let p = &params;
        check(
            "duration_s",
            p.duration_s,
            p.duration_s >= 0.0,
            "must be ≥ 0",
        )?;
        check("period_s", p.period_s, p.period_s > 0.0, "must be > 0")?;
        check(
            "period_jitter",
            p.period_jitter,
            (0.0..1.0).contains(&p.period_jitter),
            "must be in [0, 1)",
        )?;
        check("amplitude", p.amplitude, p.amplitude >= 0.0, "must be ≥ 0")?;
        check(
            "amplitude_jitter",
            p.amplitude_jitter,
            (0.0..=1.0).contains(&p.amplitude_jitter),
            "must be in [0, 1]",
        )?;
        check("shape_n", p.shape_n, p.shape_n > 0.0, "must be > 0")?;
        check(
            "pause_max_s",
            p.pause_max_s,
            p.pause_max_s >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "inhale_fraction",
            p.inhale_fraction,
            p.inhale_fraction > 0.0 && p.inhale_fraction < 1.0,
            "must be in (0, 1)",
        )?;
        check("drift_per_min", p.drift_per_min, true, "must be finite")?;
        check(
            "cardiac_amplitude",
            p.cardiac_amplitude,
            p.cardiac_amplitude >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "cardiac_ratio",
            p.cardiac_ratio,
            p.cardiac_ratio > 0.0,
            "must be > 0",
        )?;
        check(
            "noise_sigma",
            p.noise_sigma,
            p.noise_sigma >= 0.0,
            "must be ≥ 0",
        )?;
        check("lag_s", p.lag_s, p.lag_s >= 0.0, "must be ≥ 0")?;
        let span = p.duration_s + 10.0;
        // The shortest cycle is T0 (1 − σ_T); bound the count before drawing.
        let cycles_needed = span / (p.period_s * (1.0 - p.period_jitter));
        if !(cycles_needed <= MAX_CYCLES as f64) {
            return Err(SignalError::TooManyCycles {
                cycles: cycles_needed.ceil(),
                duration_s: p.duration_s,
                period_s: p.period_s,
                max: MAX_CYCLES,
            });
        }
        let mut cycles = Vec::with_capacity(cycles_needed as usize + 2);
        let mut e = 0.0;
        // The spec's loop: cycle k is drawn while e_k ≤ D + 10 s.
        while e <= span {
            let u = 2.0 * rng.random::<f64>() - 1.0;
            let v = 2.0 * rng.random::<f64>() - 1.0;
            let w = rng.random::<f64>();
            let c = Cycle {
                start_s: e,
                period_s: p.period_s * (1.0 + p.period_jitter * u),
                amplitude: p.amplitude * (1.0 + p.amplitude_jitter * v),
                pause_s: p.pause_max_s * w,
            };
            e += c.period_s + c.pause_s;
            cycles.push(c);
        }
        Ok(Self {
            params,
            sine: false,
            cycles,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &GeneratorParams {
        &self.params
    }

    /// The drawn cycles (empty for the R0 sine).
    pub fn cycles(&self) -> &[Cycle] {
        &self.cycles
    }

    /// The nominal peak-to-peak amplitude A0 (2A for the R0 sine): the unit the phantom
    /// divides by to get a driver of nominal excursion 1.
    pub fn nominal_peak_to_peak(&self) -> f64 {
        self.params.amplitude
    }

    /// Step 2 of G: the driver b(τ), 0 at end-exhale and A_k at end-inhale, 0 before τ = 0
    /// and after the last drawn cycle. For R0, the sine (A0/2) sin(2πτ/T0) for every τ.
    pub fn driver(&self, tau: f64) -> f64 {
        if self.sine {
            return 0.5
                * self.params.amplitude
                * (std::f64::consts::TAU * tau / self.params.period_s).sin();
        }
        if !(tau >= 0.0) {
            return 0.0;
        }
        // Cycles start in increasing order; k is the last with e_k ≤ τ.
        let k = self.cycles.partition_point(|c| c.start_s <= tau);
        let Some(c) = k.checked_sub(1).map(|k| &self.cycles[k]) else {
            return 0.0;
        };
        if tau >= c.start_s + c.period_s + c.pause_s {
            return 0.0;
        }
        let phi = ((tau - c.start_s) / c.period_s).clamp(0.0, 1.0);
        let r = self.params.inhale_fraction;
        let psi = if phi < r {
            phi / (2.0 * r)
        } else {
            0.5 + (phi - r) / (2.0 * (1.0 - r))
        };
        let s = (std::f64::consts::PI * psi).sin();
        let e = 2.0 * self.params.shape_n;
        // The presets' whole exponents take the exact and much cheaper integer power.
        let pulse = if e == e.round() && e.abs() < 64.0 {
            s.powi(e as i32)
        } else {
            s.powf(e)
        };
        c.amplitude * pulse
    }

    /// Whether τ falls in an inhalation: the first `inhale_fraction` of a cycle's period
    /// (the rise of step 2's pulse), not its exhalation or its end-exhale pause; for R0,
    /// the rising half of the sine. A drifting baseline does not make a pause an inhale.
    pub fn inhaling(&self, tau: f64) -> bool {
        if self.sine {
            return (std::f64::consts::TAU * tau / self.params.period_s).cos() > 0.0;
        }
        let k = self.cycles.partition_point(|c| c.start_s <= tau);
        let Some(c) = k.checked_sub(1).map(|k| &self.cycles[k]) else {
            return false;
        };
        tau - c.start_s < self.params.inhale_fraction * c.period_s
    }

    /// Step 3 of G without the noise term: b(t − τ) + drift·t/60 + a_c sin(2π·ratio·t/T0).
    pub fn clean(&self, t: f64) -> f64 {
        let p = &self.params;
        if self.sine {
            return self.driver(t - p.lag_s);
        }
        self.driver(t - p.lag_s)
            + p.drift_per_min * t / 60.0
            + p.cardiac_amplitude * (std::f64::consts::TAU * p.cardiac_ratio * t / p.period_s).sin()
    }

    /// Step 3 of G: `clean(t) + σ·N(0, 1)`, the normal draw taken from `noise` (one draw
    /// per call, also when σ = 0, so a change of σ never shifts later draws).
    pub fn sample(&self, t: f64, noise: &mut ChaCha8Rng) -> f64 {
        let z: f64 = StandardNormal.sample(noise);
        self.clean(t) + self.params.noise_sigma * z
    }

    /// The H1 pair at time t (spec §2.2): surrogate s = 2.0·b(t) + N(0, 0.02²) and target
    /// p = 10·b(t − 0.4 s), in mm, on the same cycle draws.
    pub fn h1_pair(&self, t: f64, noise: &mut ChaCha8Rng) -> (f64, f64) {
        let z: f64 = StandardNormal.sample(noise);
        (2.0 * self.driver(t) + 0.02 * z, 10.0 * self.driver(t - 0.4))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::rng_for;

    fn r1(seed: u64) -> Breathing {
        Breathing::preset(Preset::R1, 300.0, &mut rng_for(seed, "breathing")).unwrap()
    }

    #[test]
    fn g_draws_u_v_w_in_order_and_covers_d_plus_10() {
        let b = r1(3);
        let mut rng = rng_for(3, "breathing");
        let mut e = 0.0f64;
        for c in b.cycles() {
            let u = 2.0 * rng.random::<f64>() - 1.0;
            let v = 2.0 * rng.random::<f64>() - 1.0;
            let w = rng.random::<f64>();
            assert_eq!(c.start_s.to_bits(), e.to_bits());
            assert_eq!(c.period_s, 4.0 * (1.0 + 0.15 * u));
            assert_eq!(c.amplitude, 10.0 * (1.0 + 0.15 * v));
            assert_eq!(c.pause_s, 1.0 * w);
            e += c.period_s + c.pause_s;
        }
        assert!(e > 310.0, "the last cycle ends after D + 10 s");
        let last = b.cycles().last().unwrap();
        assert!(last.start_s <= 310.0);
    }

    #[test]
    fn g_driver_shape_inhale_fraction_pause_and_peak() {
        let b = r1(5);
        for c in &b.cycles()[..20] {
            // End-exhale at the start, end-inhale A_k after the fraction r of T_k.
            assert!(b.driver(c.start_s).abs() < 1e-12);
            let peak = b.driver(c.start_s + 0.4 * c.period_s);
            assert!((peak - c.amplitude).abs() < 1e-9 * c.amplitude);
            // φ stays at 1 through the pause: b = 0 (sin(π)^4).
            let rest = b.driver(c.start_s + c.period_s + 0.5 * c.pause_s);
            assert!(rest.abs() < 1e-12);
            for i in 0..=100 {
                let x = b.driver(c.start_s + c.period_s * i as f64 / 100.0);
                assert!((-1e-12..=c.amplitude + 1e-12).contains(&x));
            }
        }
        assert_eq!(b.driver(-0.1), 0.0);
        assert_eq!(b.driver(f64::NAN), 0.0);
        assert_eq!(b.driver(1e9), 0.0);
    }

    #[test]
    fn r0_is_the_sine_and_r1_adds_drift_cardiac_and_noise() {
        let r0 = Breathing::preset(Preset::R0, 60.0, &mut rng_for(0, "b")).unwrap();
        for i in 0..100 {
            let t = i as f64 * 0.05;
            let want = 10.0 * (std::f64::consts::TAU * t / 4.0).sin();
            assert!((r0.clean(t) - want).abs() < 1e-12);
        }
        let b = r1(1);
        let p = b.params();
        let t = 123.4;
        let want = b.driver(t) + t / 60.0 + 0.5 * (std::f64::consts::TAU * 4.0 * t / 4.0).sin();
        assert!((b.clean(t) - want).abs() < 1e-12);
        let mut n1 = rng_for(1, "noise");
        let mut n2 = rng_for(1, "noise");
        let z: f64 = StandardNormal.sample(&mut n2);
        assert_eq!(b.sample(t, &mut n1), b.clean(t) + p.noise_sigma * z);
        // The noise over many samples has the preset's σ.
        let mut noise = rng_for(9, "noise");
        let d: Vec<f64> = (0..20_000)
            .map(|i| b.sample(i as f64 * 0.01, &mut noise) - b.clean(i as f64 * 0.01))
            .collect();
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        assert!((rms - 0.1).abs() < 0.005, "noise rms {rms}");
    }

    #[test]
    fn same_seed_same_cycles_other_seed_other_cycles() {
        assert_eq!(r1(7), r1(7));
        assert_ne!(r1(7).cycles()[0], r1(8).cycles()[0]);
    }

    #[test]
    fn h1_pair_lags_the_target_by_0_4_s() {
        let b = Breathing::preset(Preset::H1, 300.0, &mut rng_for(2, "b")).unwrap();
        let mut n = rng_for(2, "n");
        for i in 0..500 {
            let t = 10.0 + i as f64 * 0.02;
            let (s, p) = b.h1_pair(t, &mut n);
            assert!((s - 2.0 * b.driver(t)).abs() < 0.12);
            assert_eq!(p, 10.0 * b.driver(t - 0.4));
        }
        assert!(b.cycles().iter().all(|c| c.pause_s == 0.0));
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = Preset::R1.params(10.0);
        p.inhale_fraction = 1.0;
        let e = Breathing::generate(p, &mut rng_for(0, "b")).unwrap_err();
        assert!(e.to_string().contains("inhale_fraction"), "{e}");
        let mut p = Preset::R1.params(f64::INFINITY);
        p.period_s = 4.0;
        assert!(Breathing::generate(p, &mut rng_for(0, "b")).is_err());
        let p = Preset::R1.params(1e9);
        assert!(matches!(
            Breathing::generate(p, &mut rng_for(0, "b")),
            Err(SignalError::TooManyCycles { .. })
        ));
        let mut p = Preset::R1.params(10.0);
        p.noise_sigma = f64::NAN;
        assert!(Breathing::generate(p, &mut rng_for(0, "b")).is_err());
    }
}
