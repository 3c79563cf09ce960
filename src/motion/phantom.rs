//! The 3-D phantom's motion model (spec motion.md §2.2 "3-D phantom"): one breathing driver
//! moves every structure, each with its own amplitude per anatomical axis, its own lag per
//! axis (the hysteresis between skin and tumour), a factor falling towards the spine (§6.3),
//! and a heartbeat component.
//!
//! Axes are anatomical: LR (patient's left), AP (anterior) and SI (superior), the spec's
//! order. The patient frame maps them to x = LR, y = SI, z = AP, so a supine patient whose
//! frame is the world has AP pointing up.

use nalgebra::Vector3;

/// Three values in the spec's anatomical order (LR, AP, SI).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct AxisTriple {
    /// Left–right.
    pub lr: f64,
    /// Anterior–posterior.
    pub ap: f64,
    /// Superior–inferior.
    pub si: f64,
}

impl AxisTriple {
    /// From `[lr, ap, si]`.
    pub fn new(v: [f64; 3]) -> Self {
        Self {
            lr: v[0],
            ap: v[1],
            si: v[2],
        }
    }

    /// The triple as a vector of the patient frame (x = LR, y = SI, z = AP).
    pub fn in_patient_frame(&self) -> Vector3<f64> {
        Vector3::new(self.lr, self.si, self.ap)
    }
}

/// How one structure moves. The spec's defaults for an internal target are amplitudes
/// (1, 2, 10) mm and lags (0.1, 0.2, 0.4) s; a skin marker moves 2 mm AP (book: 1–2 mm).
#[derive(Clone, Debug, PartialEq)]
pub struct StructureMotion {
    /// Peak-to-peak excursion per axis for a driver of nominal excursion 1.
    pub amplitude: AxisTriple,
    /// Lag per axis (s) behind the driver.
    pub lag_s: AxisTriple,
    /// k ∈ [0, 1], scaling the breathing excursion: falls towards the spine (spec default
    /// 0.3 for critical structures near it, 1 far from it).
    pub spine_factor: f64,
    /// Peak-to-peak excursion per axis of the heartbeat.
    pub cardiac: AxisTriple,
}

impl StructureMotion {
    /// A structure that does not move (couch, spine when fixed).
    pub fn fixed() -> Self {
        Self {
            amplitude: AxisTriple::default(),
            lag_s: AxisTriple::default(),
            spine_factor: 0.0,
            cardiac: AxisTriple::default(),
        }
    }

    /// The displacement in the patient frame at time t: `k · a ⊙ u(t − τ_axis)` plus the
    /// heartbeat `c ⊙ ½ sin(2π f t)`, where `u(axis, t)` is the breathing driver of an axis
    /// (0 LR, 1 AP, 2 SI) normalised to a nominal excursion of 1 and `f` the heart rate (Hz).
    pub fn displacement(
        &self,
        mut u: impl FnMut(usize, f64) -> f64,
        heart_hz: f64,
        t: f64,
    ) -> Vector3<f64> {
        let k = self.spine_factor;
        let beat = if heart_hz > 0.0 {
            0.5 * (std::f64::consts::TAU * heart_hz * t).sin()
        } else {
            0.0
        };
        let a = &self.amplitude;
        let l = &self.lag_s;
        let c = &self.cardiac;
        // Axes that do not breathe skip the driver (it is evaluated per axis and lag).
        let mut axis = |i: usize, amp: f64, lag: f64| {
            if amp == 0.0 || k == 0.0 {
                0.0
            } else {
                k * amp * u(i, t - lag)
            }
        };
        AxisTriple {
            lr: axis(0, a.lr, l.lr) + c.lr * beat,
            ap: axis(1, a.ap, l.ap) + c.ap * beat,
            si: axis(2, a.si, l.si) + c.si * beat,
        }
        .in_patient_frame()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tumour() -> StructureMotion {
        StructureMotion {
            amplitude: AxisTriple::new([1.0, 2.0, 10.0]),
            lag_s: AxisTriple::new([0.1, 0.2, 0.4]),
            spine_factor: 1.0,
            cardiac: AxisTriple::default(),
        }
    }

    #[test]
    fn each_axis_follows_the_driver_with_its_own_lag_and_amplitude() {
        let u = |_: usize, t: f64| if t >= 1.0 { 1.0 } else { 0.0 };
        let m = tumour();
        // At t = 1.15 only LR (lag 0.1) has seen the step; at 1.25 AP too; at 1.45 SI too.
        assert_eq!(m.displacement(u, 0.0, 1.15), Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(m.displacement(u, 0.0, 1.25), Vector3::new(1.0, 0.0, 2.0));
        assert_eq!(m.displacement(u, 0.0, 1.45), Vector3::new(1.0, 10.0, 2.0));
    }

    #[test]
    fn the_spine_factor_damps_breathing_but_not_the_heartbeat() {
        let mut m = tumour();
        m.spine_factor = 0.3;
        m.cardiac = AxisTriple::new([0.0, 0.0, 1.0]);
        let d = m.displacement(|_, _| 1.0, 1.0, 0.25);
        assert!((d.y - 3.0 - 0.5).abs() < 1e-12, "{d}");
        assert!((d.x - 0.3).abs() < 1e-12);
        assert_eq!(
            StructureMotion::fixed().displacement(|_, _| 1.0, 1.0, 0.3),
            Vector3::zeros()
        );
    }
}
