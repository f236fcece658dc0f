//! Ground-truth confidence maps from expert annotations: the paper's angular-difference algorithm
//! (docs/design.md#ground-truth) and its 8-bit export.
//!
//! For a pixel centre `a` inside a safety margin (even-odd rule, union over the margins):
//! `t` is the nearest point of any trajectory segment, `d_t = |a - t|`, `u = (a - t) / d_t`;
//! `d_min` is the distance from `a` to the margins' edges B; among the points `e` of B with
//! `|e - a| <= κ·d_min`, `e*` is the one whose direction `e - a` makes the smallest angle with
//! `u` (the nearest one on a tie); the confidence is `d_e / (d_t + d_e)` with `d_e = |a - e*|`.
//! Pixels outside every margin are 0, pixels on a trajectory (`d_t <= 1e-9` px) are 1, pixels on
//! a margin edge are 0. Where two trajectory segments are exactly as near, the first (in
//! annotation order) gives `t`. The candidate set is handled exactly, segment by segment, with no
//! sampling of B: on each edge the candidates form the sub-segment inside the disc, whose best
//! point is where the ray `a + s·u` meets it or one of its ends.
//!
//! Bad annotations never panic and never give NaN: shapes with a non-finite or out-of-range
//! coordinate, and degenerate polygons, are left out; a one-point trajectory counts as a point;
//! without a usable trajectory or margin the map is all zero. [`crate::annotation::validate`]
//! reports all of it.
//!
//! [`ConfidenceGenerator`] prepares an annotation once; its [`ConfidenceGenerator::render_rows`]
//! takes `&self`, so a caller's pool can split one frame over threads. Inside, the work is
//! single-threaded.

mod frame;
mod geometry;
#[doc(hidden)]
pub mod oracle;
mod render;
mod scene;

use std::ops::Range;

use serde::{Deserialize, Serialize};

pub use frame::{GtSource, RenderOn, frame_ground_truth, render_parallel};

use crate::annotation::DissectionAnnotation;
use crate::error::{Error, Result};
use scene::Scene;

/// The paper's distance threshold κ: candidates lie within `κ · d_min` of the area point.
pub const DEFAULT_KAPPA: f64 = 2.0;

/// A confidence map: row-major, `width * height` values in [0, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfidenceMap {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
}

impl ConfidenceMap {
    /// An all-zero map.
    pub fn zeros(width: u32, height: u32) -> ConfidenceMap {
        ConfidenceMap {
            width,
            height,
            values: vec![0.0; width as usize * height as usize],
        }
    }

    /// The 8-bit export: `round(255 · C)` per pixel (values are clamped to [0, 1]; NaN gives 0).
    pub fn to_u8(&self) -> Vec<u8> {
        self.values.iter().map(|&v| to_level(v)).collect()
    }

    /// The value at pixel (`x`, `y`); 0 outside the map.
    pub fn get(&self, x: u32, y: u32) -> f32 {
        if x >= self.width || y >= self.height {
            return 0.0;
        }
        self.values
            .get(y as usize * self.width as usize + x as usize)
            .copied()
            .unwrap_or(0.0)
    }
}

/// `round(255 · v)` for a confidence `v` in [0, 1].
pub fn to_level(v: f32) -> u8 {
    if v.is_nan() {
        return 0;
    }
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Options of the generator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtOptions {
    /// Distance threshold κ (>= 1; see [`GtOptions::effective_kappa`]).
    pub kappa: f64,
}

impl Default for GtOptions {
    fn default() -> Self {
        GtOptions {
            kappa: DEFAULT_KAPPA,
        }
    }
}

impl GtOptions {
    /// The same options with another κ.
    pub fn with_kappa(self, kappa: f64) -> Self {
        GtOptions { kappa }
    }

    /// The κ the generators use: below 1 the disc would exclude the nearest margin point itself,
    /// so values below 1 act as 1; NaN acts as [`DEFAULT_KAPPA`]; +∞ (no threshold) is allowed.
    pub fn effective_kappa(&self) -> f64 {
        if self.kappa.is_nan() {
            DEFAULT_KAPPA
        } else {
            self.kappa.max(1.0)
        }
    }
}

/// An annotation prepared for rendering at one resolution. `Sync`: share it between threads and
/// give each a band of rows.
#[derive(Debug, Clone)]
pub struct ConfidenceGenerator {
    scene: Scene,
    kappa: f64,
}

impl ConfidenceGenerator {
    /// Scales `ann` to `width` x `height` and keeps its usable shapes.
    pub fn new(
        ann: &DissectionAnnotation,
        width: u32,
        height: u32,
        opts: &GtOptions,
    ) -> ConfidenceGenerator {
        ConfidenceGenerator {
            scene: Scene::new(ann, width, height),
            kappa: opts.effective_kappa(),
        }
    }

    pub fn width(&self) -> u32 {
        self.scene.width
    }

    pub fn height(&self) -> u32 {
        self.scene.height
    }

    /// The whole map.
    pub fn render(&self) -> ConfidenceMap {
        let mut map = ConfidenceMap::zeros(self.scene.width, self.scene.height);
        render::fill_rows(
            &self.scene,
            self.kappa,
            0..self.scene.height,
            &mut map.values,
        );
        map
    }

    /// Rows `rows` of the map into `out` (row-major, `width` values a row, `out.len()` must be
    /// `rows.len() * width`). The result is the same as the rows of [`Self::render`].
    pub fn render_rows(&self, rows: Range<u32>, out: &mut [f32]) -> Result<()> {
        let (w, h) = (self.scene.width, self.scene.height);
        if rows.start > rows.end || rows.end > h {
            return Err(Error::Internal(format!(
                "rows {}..{} outside a map of {h} rows",
                rows.start, rows.end
            )));
        }
        let need = rows.len() * w as usize;
        if out.len() != need {
            return Err(Error::Internal(format!(
                "output buffer holds {} values, rows {}..{} of width {w} need {need}",
                out.len(),
                rows.start,
                rows.end
            )));
        }
        render::fill_rows(&self.scene, self.kappa, rows, out);
        Ok(())
    }
}

/// The confidence map of `ann` at `width` x `height` (the annotation is scaled to that frame
/// first).
pub fn confidence_map(
    ann: &DissectionAnnotation,
    width: u32,
    height: u32,
    opts: &GtOptions,
) -> ConfidenceMap {
    ConfidenceGenerator::new(ann, width, height, opts).render()
}

/// Rows `rows` of [`confidence_map`] into `out` (`rows.len() * width` values). Preparing the
/// annotation is repeated on each call; to split one frame over threads, prefer one
/// [`ConfidenceGenerator`] shared by all of them.
pub fn confidence_map_rows(
    ann: &DissectionAnnotation,
    width: u32,
    height: u32,
    opts: &GtOptions,
    rows: Range<u32>,
    out: &mut [f32],
) -> Result<()> {
    ConfidenceGenerator::new(ann, width, height, opts).render_rows(rows, out)
}
