//! Precomputed noise fields (fBm and ridged Perlin from the `noise` crate) sampled bilinearly.

use noise::{Fbm, MultiFractal, NoiseFn, Perlin, RidgedMulti};

/// A scalar field on a grid covering a rectangle of tissue space, sampled with bilinear filtering.
pub struct Field {
    width: usize,
    height: usize,
    /// Grid cells per tissue pixel (one over the cell size: a product per sample, not a quotient).
    per_px: f64,
    origin_px: [f64; 2],
    values: Vec<f32>,
}

/// What a field looks like.
#[derive(Clone, Copy)]
pub enum Pattern {
    /// Smooth fractal noise in about [-1, 1].
    Fbm { octaves: usize },
    /// Ridged noise: thin bright ridges (vessel-like networks), in about [-1, 1].
    Ridged { octaves: usize },
    /// fBm stretched along x by `anisotropy` (fibre-like streaks).
    Streaks { anisotropy: f64 },
}

impl Field {
    /// Fills a field over `[origin, origin + size]` tissue pixels, `cell_px` pixels per sample, with
    /// features of about `feature_px` pixels.
    pub fn new(
        pattern: Pattern,
        seed: u32,
        origin_px: [f64; 2],
        size_px: [f64; 2],
        cell_px: f64,
        feature_px: f64,
    ) -> Field {
        let width = (size_px[0] / cell_px).ceil() as usize + 2;
        let height = (size_px[1] / cell_px).ceil() as usize + 2;
        let freq = cell_px / feature_px;
        let mut values = vec![0.0f32; width * height];
        // Bands of rows filled on every core (each value depends on its place only).
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let band_rows = height.div_ceil(threads).max(1);
        let mut fill = |f: &(dyn Fn(f64, f64) -> f64 + Sync)| {
            std::thread::scope(|scope| {
                for (b, band) in values.chunks_mut(band_rows * width).enumerate() {
                    scope.spawn(move || {
                        for (r, row) in band.chunks_mut(width).enumerate() {
                            let j = b * band_rows + r;
                            for (i, v) in row.iter_mut().enumerate() {
                                *v = f(i as f64 * freq, j as f64 * freq) as f32;
                            }
                        }
                    });
                }
            });
        };
        match pattern {
            Pattern::Fbm { octaves } => {
                let n = Fbm::<Perlin>::new(seed).set_octaves(octaves);
                fill(&|x, y| n.get([x, y]));
            }
            Pattern::Ridged { octaves } => {
                let n = RidgedMulti::<Perlin>::new(seed).set_octaves(octaves);
                fill(&|x, y| n.get([x, y]));
            }
            Pattern::Streaks { anisotropy } => {
                let n = Fbm::<Perlin>::new(seed).set_octaves(3);
                fill(&|x, y| n.get([x / anisotropy, y]));
            }
        }
        Field {
            width,
            height,
            per_px: 1.0 / cell_px,
            origin_px,
            values,
        }
    }

    /// The value at a tissue point (clamped to the grid).
    #[inline]
    pub fn sample(&self, p: [f64; 2]) -> f32 {
        let gx = ((p[0] - self.origin_px[0]) * self.per_px).clamp(0.0, (self.width - 2) as f64);
        let gy = ((p[1] - self.origin_px[1]) * self.per_px).clamp(0.0, (self.height - 2) as f64);
        let (i, j) = (gx as usize, gy as usize);
        let (fx, fy) = ((gx - i as f64) as f32, (gy - j as f64) as f32);
        // The 2x2 cells around the point: one bounds check per row.
        let k = j * self.width + i;
        let (t, b) = (
            &self.values[k..k + 2],
            &self.values[k + self.width..k + self.width + 2],
        );
        let top = t[0] + (t[1] - t[0]) * fx;
        let bottom = b[0] + (b[1] - b[0]) * fx;
        top + (bottom - top) * fy
    }
}
