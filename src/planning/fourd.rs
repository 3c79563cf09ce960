//! Four-dimensional planning (book §6.3; spec planning §2.9, motion §2.3): a dose
//! coefficient weighted by the time fraction a tissue element spends in the beam over the
//! breathing cycle, `a_ji = Σ_φ w_φ · a_i(p_j^φ)`, either at the phases of a 4-D CT (about
//! ten) or integrated over the cycle.

/// `n` equally spaced phases of one cycle, `t_k = k/n` of the period, each with weight 1/n.
pub fn equal_phases(n: usize) -> Vec<(f64, f64)> {
    let n = n.max(1);
    (0..n)
        .map(|k| (k as f64 / n as f64, 1.0 / n as f64))
        .collect()
}

/// `Σ_φ w_φ · factor(phase φ)`: the coefficient of a moving tissue element over `phases`
/// (pairs of the cycle's fraction and the phase's weight; the weights sum to 1).
pub fn phase_weighted(phases: &[(f64, f64)], factor: impl Fn(f64) -> f64) -> f64 {
    phases.iter().map(|&(t, w)| w * factor(t)).sum()
}

/// The continuous time fraction, as the mean over `samples` equally spaced instants of the
/// cycle (midpoints): the limit the phase sum approaches.
pub fn time_fraction(samples: usize, factor: impl Fn(f64) -> f64) -> f64 {
    let n = samples.max(1);
    (0..n)
        .map(|k| factor((k as f64 + 0.5) / n as f64))
        .sum::<f64>()
        / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TV-20: x(t) = 10 sin(2πt) mm through a slab |x| ≤ 5: 1/3 of the cycle, but 0.2 at ten
    /// equal phases (only k = 0 and 5 are inside).
    #[test]
    fn tv_20_a_point_crossing_a_slab_spends_a_third_of_the_cycle_there_and_two_of_ten_phases() {
        let inside = |t: f64| {
            f64::from(u8::from(
                (10.0 * (std::f64::consts::TAU * t).sin()).abs() <= 5.0,
            ))
        };
        let phases = phase_weighted(&equal_phases(10), inside);
        assert!((phases - 0.2).abs() < 1e-12, "{phases}");
        let continuous = time_fraction(100_000, inside);
        assert!((continuous - 1.0 / 3.0).abs() < 1e-4, "{continuous}");
        assert!(((2.0 / std::f64::consts::PI) * 0.5f64.asin() - 1.0 / 3.0).abs() < 1e-12);
    }

    /// TV-21: a critical point in the beam for 30 % of the cycle gets the coefficient 0.3; a
    /// weight of 1000 gives it 300 cGy, under its 400, where the end-exhale model says 0.
    #[test]
    fn tv_21_a_critical_point_moving_into_the_beam_for_30_percent_gets_0_3() {
        let in_beam = |t: f64| f64::from(u8::from((0.4..0.7).contains(&t)));
        let a = phase_weighted(&equal_phases(10), in_beam);
        assert!((a - 0.3).abs() < 1e-12);
        assert!(1000.0 * a <= 400.0);
        assert_eq!(in_beam(0.0), 0.0, "end exhale alone misses it");
        assert!((time_fraction(10_000, in_beam) - 0.3).abs() < 1e-3);
    }
}
