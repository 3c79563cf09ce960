//! 2-D images (spec registration.md §0: `img[row][col]`, pixel (col = x, row = y)) and
//! their PNG export: 8-bit grey, windowed linearly, so a DRR or an x-ray opens in any
//! viewer.

use std::path::Path;

/// A row-major image of f32 values.
#[derive(Clone, PartialEq)]
pub struct Image {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `data[row * width + col]`.
    pub data: Vec<f32>,
}

/// The pixels as the hash of their bits (an image has ~10⁵): enough for a run's digest,
/// which is taken over the state's `Debug` form (an x-ray in flight or in the inbox).
impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut h = crate::math::Fnv1a::new();
        for v in &self.data {
            h.update(&v.to_bits().to_le_bytes());
        }
        f.debug_struct("Image")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("data_fnv1a", &h.finish())
            .finish()
    }
}

/// Why an image cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be written.
    #[error("{path}: {}", crate::files::io_text(source))]
    Io {
        /// The file.
        path: String,
        /// What failed.
        source: std::io::Error,
    },
    /// The encoder refused the image.
    #[error("{path}: {why}")]
    Encode {
        /// The file.
        path: String,
        /// What failed.
        why: String,
    },
}

impl Image {
    /// A `width` × `height` image of zeros.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    /// The value at (col, row).
    pub fn at(&self, col: usize, row: usize) -> f32 {
        self.data[row * self.width + col]
    }

    /// The finite range of the values, (0, 0) when there is none.
    pub fn range(&self) -> (f32, f32) {
        let mut it = self.data.iter().copied().filter(|v| v.is_finite());
        let Some(first) = it.next() else {
            return (0.0, 0.0);
        };
        it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v)))
    }

    /// The centroid (col, row) of a bright spot near `around` (a fiducial in an attenuation
    /// image): the pixels within `radius_px` weighted by how far they rise above the plane
    /// fitted (least squares) to the ring from `radius_px` to 1.5 `radius_px` (the local
    /// background) by more than twice the ring's residual spread (its noise). None when the
    /// disc leaves the image or nothing rises above the ring.
    pub fn spot_centroid(&self, around: [f64; 2], radius_px: f64) -> Option<[f64; 2]> {
        if !((1.0..=1e4).contains(&radius_px) && around.iter().all(|v| v.is_finite())) {
            return None;
        }
        let outer = 1.5 * radius_px;
        let (lo_c, hi_c) = (around[0] - outer, around[0] + outer);
        let (lo_r, hi_r) = (around[1] - outer, around[1] + outer);
        if lo_c < 0.0 || lo_r < 0.0 || hi_c >= self.width as f64 || hi_r >= self.height as f64 {
            return None;
        }
        let mut ring = Vec::new();
        let mut disc = Vec::new();
        for row in lo_r.floor() as usize..=hi_r.ceil() as usize {
            for col in lo_c.floor() as usize..=hi_c.ceil() as usize {
                let d = (col as f64 - around[0]).hypot(row as f64 - around[1]);
                let v = self.at(col.min(self.width - 1), row.min(self.height - 1));
                if !v.is_finite() {
                    continue;
                }
                if d <= radius_px {
                    disc.push((col as f64, row as f64, v));
                } else if d <= outer {
                    ring.push((col as f64, row as f64, v as f64));
                }
            }
        }
        // The plane a + b·(col − c0) + c·(row − r0) through the ring.
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        for &(c, r, v) in &ring {
            let x = nalgebra::Vector3::new(1.0, c - around[0], r - around[1]);
            ata += x * x.transpose();
            atb += x * v;
        }
        let plane = ata.lu().solve(&atb)?;
        let background =
            |c: f64, r: f64| plane[0] + plane[1] * (c - around[0]) + plane[2] * (r - around[1]);
        let spread = (ring
            .iter()
            .map(|&(c, r, v)| (v - background(c, r)).powi(2))
            .sum::<f64>()
            / ring.len() as f64)
            .sqrt();
        let (mut sw, mut sc, mut sr) = (0.0, 0.0, 0.0);
        for (c, r, v) in disc {
            let w = (v as f64 - background(c, r) - 2.0 * spread).max(0.0);
            sw += w;
            sc += w * c;
            sr += w * r;
        }
        (sw > 0.0).then(|| [sc / sw, sr / sw])
    }

    /// 8-bit grey levels: `window` (low, high) maps to 0–255 (default the image's range),
    /// NaN to 0.
    pub fn to_grey(&self, window: Option<(f32, f32)>) -> Vec<u8> {
        let (lo, hi) = window.unwrap_or_else(|| self.range());
        let span = if hi > lo { hi - lo } else { 1.0 };
        self.data
            .iter()
            .map(|&v| {
                if v.is_finite() {
                    ((v - lo) / span * 255.0).round().clamp(0.0, 255.0) as u8
                } else {
                    0
                }
            })
            .collect()
    }

    /// Writes an 8-bit grey PNG (see [`Image::to_grey`]).
    pub fn write_png(&self, path: &Path, window: Option<(f32, f32)>) -> Result<(), ImageError> {
        let name = path.display().to_string();
        // Written beside its name and renamed when complete: a failed write keeps the old file.
        let pending = crate::files::PendingFile::new(path, ".png");
        let file = std::fs::File::create(pending.path()).map_err(|source| ImageError::Io {
            path: name.clone(),
            source,
        })?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let encode = |e: png::EncodingError| ImageError::Encode {
            path: name.clone(),
            why: e.to_string(),
        };
        let mut w = enc.write_header().map_err(encode)?;
        w.write_image_data(&self.to_grey(window)).map_err(encode)?;
        w.finish().map_err(encode)?;
        pending
            .commit()
            .map_err(|why| ImageError::Encode { path: name, why })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_levels_span_the_window_and_a_png_is_written() {
        let mut img = Image::zeros(3, 2);
        img.data = vec![0.0, 1.0, 2.0, f32::NAN, -5.0, 9.0];
        assert_eq!(img.range(), (-5.0, 9.0));
        assert_eq!(img.to_grey(Some((0.0, 2.0))), vec![0, 128, 255, 0, 0, 255]);
        let dir = std::env::temp_dir().join(format!("medrob_png_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.png");
        img.write_png(&p, None).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(img.write_png(&dir.join("no/such/dir.png"), None).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A spot on a sloping background is found at its centre, whatever the guess within
    /// the disc; off the image or on a flat field there is none.
    #[test]
    fn a_spot_is_found_at_its_centre_over_a_sloping_background() {
        let mut img = Image::zeros(60, 50);
        let centre = [31.3, 22.6];
        for row in 0..50 {
            for col in 0..60 {
                let d2 = (col as f64 - centre[0]).powi(2) + (row as f64 - centre[1]).powi(2);
                img.data[row * 60 + col] =
                    (2.0 + 0.01 * col as f64 + 0.3 * (-d2 / (2.0 * 1.5f64.powi(2))).exp()) as f32;
            }
        }
        for guess in [[31.0, 23.0], [29.5, 21.0], [33.0, 24.0]] {
            let [c, r] = img.spot_centroid(guess, 6.0).unwrap();
            assert!(
                (c - centre[0]).abs() < 0.05 && (r - centre[1]).abs() < 0.05,
                "{c} {r}"
            );
        }
        assert_eq!(img.spot_centroid([2.0, 2.0], 6.0), None);
        assert_eq!(img.spot_centroid([f64::NAN, 2.0], 6.0), None);
        assert_eq!(img.spot_centroid([30.0, 25.0], 0.5), None);
        assert_eq!(Image::zeros(60, 50).spot_centroid([30.0, 25.0], 6.0), None);
    }
}
