//! 2-D images (spec registration.md §0: `img[row][col]`, pixel (col = x, row = y)) and
//! their PNG export: 8-bit grey, windowed linearly, so a DRR or an x-ray opens in any
//! viewer.

use std::path::Path;

/// A row-major image of f32 values.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `data[row * width + col]`.
    pub data: Vec<f32>,
}

/// Why an image cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be written.
    #[error("{path}: {source}")]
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
        let file = std::fs::File::create(path).map_err(|source| ImageError::Io {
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
        w.finish().map_err(encode)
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
}
