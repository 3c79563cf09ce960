//! What a detector adds to the ideal attenuation image (spec registration.md §2.3, "image
//! formation"): quantum noise on the photon counts `N ~ Poisson(I0 exp(−L))`, read back as
//! attenuation `L̂ = −ln(N / I0)`, and a Gaussian detector blur. Both act on the attenuation
//! image L, the form images are kept and compared in.

use rand::Rng;
use rand_distr::{Distribution, Poisson};

use super::image::Image;

/// The most photons per pixel an exposure may have (beyond it the noise is nil anyway).
pub const MAX_PHOTONS_PER_PX: f64 = 1e12;

/// Replaces each pixel's attenuation L by `−ln(N / I0)` with `N ~ Poisson(I0 exp(−L))`; a
/// pixel no photon reached reads as half a photon (finite). `i0` must be positive and at
/// most [`MAX_PHOTONS_PER_PX`]; one draw per pixel, row by row.
pub fn photon_noise(img: &mut Image, i0: f64, rng: &mut impl Rng) -> Result<(), String> {
    if !(i0 > 0.0 && i0 <= MAX_PHOTONS_PER_PX) {
        return Err(format!(
            "photons per pixel {i0}: must be positive and at most {MAX_PHOTONS_PER_PX:e}"
        ));
    }
    for v in &mut img.data {
        let expected = i0 * (-(*v as f64).max(0.0)).exp();
        let n = if expected > 0.0 {
            Poisson::new(expected).map_or(expected, |p| p.sample(rng))
        } else {
            0.0
        };
        *v = (-(n.max(0.5) / i0).ln()) as f32;
    }
    Ok(())
}

/// A separable Gaussian blur of σ `sigma_px` (kernel cut at 3σ, edges clamped); σ ≤ 0 or
/// not finite leaves the image as it is.
pub fn blur(img: &mut Image, sigma_px: f64) {
    if !(sigma_px > 0.0 && sigma_px.is_finite()) || img.data.is_empty() {
        return;
    }
    let r = ((3.0 * sigma_px).ceil() as usize).clamp(1, img.width.max(img.height));
    let kernel: Vec<f64> = (0..=2 * r)
        .map(|k| (-((k as f64 - r as f64).powi(2)) / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let (w, h) = (img.width, img.height);
    let pass = |src: &[f32], len: usize, at: &dyn Fn(usize) -> usize| -> Vec<f32> {
        (0..len)
            .map(|i| {
                let mut s = 0.0;
                for (k, wk) in kernel.iter().enumerate() {
                    let j = (i + k).saturating_sub(r).min(len - 1);
                    s += wk * src[at(j)] as f64;
                }
                (s / total) as f32
            })
            .collect()
    };
    for row in 0..h {
        let line = pass(&img.data, w, &|c| row * w + c);
        img.data[row * w..(row + 1) * w].copy_from_slice(&line);
    }
    for col in 0..w {
        let line = pass(&img.data, h, &|r| r * w + col);
        for (r, v) in line.into_iter().enumerate() {
            img.data[r * w + col] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The noise is unbiased and its spread is the quantum limit: var L̂ ≈ 1 / (I0 e^{−L}).
    #[test]
    fn photon_noise_has_the_poisson_spread() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut img = Image::zeros(200, 100);
        img.data.iter_mut().for_each(|v| *v = 3.0);
        photon_noise(&mut img, 1e5, &mut rng).unwrap();
        let n = img.data.len() as f64;
        let mean = img.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = img
            .data
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        let want = 1.0 / (1e5 * (-3.0f64).exp());
        assert!((mean - 3.0).abs() < 1e-3, "mean {mean}");
        assert!((var / want - 1.0).abs() < 0.05, "var {var} vs {want}");
        // Where no photon arrives the reading stays finite.
        let mut dark = Image::zeros(4, 1);
        dark.data = vec![80.0, 1e30, f32::INFINITY, 0.0];
        photon_noise(&mut dark, 10.0, &mut rng).unwrap();
        assert!(dark.data.iter().all(|v| v.is_finite()), "{:?}", dark.data);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e13] {
            assert!(photon_noise(&mut dark, bad, &mut rng).is_err(), "{bad}");
        }
    }

    /// The blur keeps the total of an interior spot and spreads it with σ.
    #[test]
    fn the_blur_spreads_a_spot_by_sigma_and_keeps_its_total() {
        let mut img = Image::zeros(41, 41);
        img.data[20 * 41 + 20] = 1.0;
        blur(&mut img, 2.0);
        let total: f64 = img.data.iter().map(|&v| v as f64).sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        let var: f64 = (0..41)
            .map(|c| img.at(c, 20) as f64 * (c as f64 - 20.0).powi(2))
            .sum::<f64>()
            / (0..41).map(|c| img.at(c, 20) as f64).sum::<f64>();
        assert!((var.sqrt() - 2.0).abs() < 0.05, "σ {}", var.sqrt());
        let before = img.clone();
        blur(&mut img, 0.0);
        blur(&mut img, f64::NAN);
        assert_eq!(img, before);
        let mut tiny = Image::zeros(1, 1);
        tiny.data[0] = 5.0;
        blur(&mut tiny, 10.0);
        assert!((tiny.data[0] - 5.0).abs() < 1e-5);
    }
}
