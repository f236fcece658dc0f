//! The working image: interleaved RGB in [0, 1] as `f32`, and the uint8 conversions in and out.

use image::RgbImage;

/// Added (in grey levels) before truncating to `u8`.
///
/// The reference works in `float64` and truncates (`np.uint8`); in `f32` a value that is exactly
/// a grey level `k` in exact arithmetic can come out as `k - 1e-5` and truncate to `k - 1`.
/// A thousandth of a level absorbs that rounding without changing truncation anywhere else.
const TRUNCATION_SLACK: f32 = 1e-3;

/// An RGB image, row-major, channels interleaved, values nominally in [0, 1].
#[derive(Clone, Debug)]
pub(crate) struct Buf {
    pub w: usize,
    pub h: usize,
    pub data: Vec<f32>,
}

impl Buf {
    /// `x / 255` for every element.
    pub fn from_rgb(image: &RgbImage) -> Self {
        let lut: [f32; 256] = std::array::from_fn(|k| k as f32 / 255.0);
        Buf {
            w: image.width() as usize,
            h: image.height() as usize,
            data: image.as_raw().iter().map(|&v| lut[v as usize]).collect(),
        }
    }

    /// `np.uint8(np.clip(x, 0, 1) * 255)`: clip, scale, truncate (NaN becomes 0).
    pub fn to_rgb(&self) -> RgbImage {
        let raw = self.data.iter().map(|&v| to_u8(v)).collect();
        RgbImage::from_raw(self.w as u32, self.h as u32, raw)
            .expect("buffer length is w * h * 3 by construction")
    }

    /// Row `y` as `3 * w` interleaved values.
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.w * 3..(y + 1) * self.w * 3]
    }

    /// One channel as a row-major plane.
    pub fn plane(&self, c: usize) -> Vec<f32> {
        self.data.iter().skip(c).step_by(3).copied().collect()
    }

    /// Writes a row-major plane into channel `c`.
    pub fn set_plane(&mut self, c: usize, plane: &[f32]) {
        for (d, &p) in self.data.iter_mut().skip(c).step_by(3).zip(plane) {
            *d = p;
        }
    }
}

/// Clip to [0, 1], scale to [0, 255], truncate.
#[inline]
pub(crate) fn to_u8(v: f32) -> u8 {
    // `as` saturates and maps NaN to 0.
    (v.clamp(0.0, 1.0) * 255.0 + TRUNCATION_SLACK) as u8
}
