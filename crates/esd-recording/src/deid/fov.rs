//! The endoscope's field of view in a frame (docs/design.md#de-identified-clips): its geometry (a
//! circle or a rounded rectangle), the per-pixel mask that keeps it, found from a recording's own
//! frames (the region bright in most of them, fitted) or read from a PNG (`--mask`).
//!
//! Found: every sampled frame marks its pixels brighter than [`BRIGHT_LEVEL`]; the pixels bright
//! in at least half the samples ("often bright") form regions, the largest of which, its holes
//! filled, is the field of view as the lens showed it (text written in the black border is bright
//! too, but apart from it). It is fitted with both models — a circle by least squares on its edge
//! pixels, a rounded rectangle from its bounding box and its area — and the model that differs
//! from it in fewer pixels is the mask: a fitted shape, not the noisy region itself.

use std::collections::VecDeque;
use std::path::Path;

use image::RgbImage;

use crate::error::{Error, Result};

/// A pixel is bright when its largest channel is at least this (the border of an endoscope
/// image is black, 0 to a few levels after compression).
pub const BRIGHT_LEVEL: u8 = 20;

/// The found field of view must cover at least this share of the frame (else: no field of view
/// was found; `--mask` gives it).
pub const MIN_SHARE: f64 = 0.05;

/// The field of view's shape, in pixels (x right, y down, a pixel's centre at i + 0.5).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum FieldOfView {
    Circle {
        cx_px: f64,
        cy_px: f64,
        radius_px: f64,
    },
    RoundedRect {
        left_px: f64,
        top_px: f64,
        right_px: f64,
        bottom_px: f64,
        corner_radius_px: f64,
    },
}

impl FieldOfView {
    /// How far `(x, y)` lies outside the shape's edge (negative inside; inside a rounded
    /// rectangle, the distance to its nearest side or corner arc).
    pub fn outside_px(&self, x: f64, y: f64) -> f64 {
        match *self {
            FieldOfView::Circle {
                cx_px,
                cy_px,
                radius_px,
            } => (x - cx_px).hypot(y - cy_px) - radius_px,
            FieldOfView::RoundedRect {
                left_px,
                top_px,
                right_px,
                bottom_px,
                corner_radius_px: r,
            } => {
                // (the signed distance of a box shrunk by r, less r)
                let (cx, cy) = ((left_px + right_px) / 2.0, (top_px + bottom_px) / 2.0);
                let (hx, hy) = (
                    (right_px - left_px) / 2.0 - r,
                    (bottom_px - top_px) / 2.0 - r,
                );
                let (qx, qy) = ((x - cx).abs() - hx, (y - cy).abs() - hy);
                qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0) - r
            }
        }
    }

    /// Whether the pixel `(x, y)` (its centre) is inside.
    pub fn contains_pixel(&self, x: u32, y: u32) -> bool {
        self.outside_px(f64::from(x) + 0.5, f64::from(y) + 0.5) <= 0.0
    }

    /// The largest distance between this shape's edge and `other`'s, sampled along both edges
    /// (pixels): how far a found field of view is from the one drawn.
    pub fn edge_distance_px(&self, other: &FieldOfView) -> f64 {
        let mut worst: f64 = 0.0;
        for (a, b) in [(self, other), (other, self)] {
            for p in a.edge_points(720) {
                worst = worst.max(b.outside_px(p.0, p.1).abs());
            }
        }
        worst
    }

    /// `n` points along the edge.
    fn edge_points(&self, n: usize) -> Vec<(f64, f64)> {
        match *self {
            FieldOfView::Circle {
                cx_px,
                cy_px,
                radius_px,
            } => (0..n)
                .map(|i| {
                    let a = i as f64 / n as f64 * std::f64::consts::TAU;
                    (cx_px + radius_px * a.cos(), cy_px + radius_px * a.sin())
                })
                .collect(),
            FieldOfView::RoundedRect {
                left_px,
                top_px,
                right_px,
                bottom_px,
                ..
            } => {
                // Rays from the centre, each to the point where the shape's distance is 0.
                let (cx, cy) = ((left_px + right_px) / 2.0, (top_px + bottom_px) / 2.0);
                let reach = (right_px - left_px).hypot(bottom_px - top_px);
                (0..n)
                    .map(|i| {
                        let a = i as f64 / n as f64 * std::f64::consts::TAU;
                        let (dx, dy) = (a.cos(), a.sin());
                        let (mut lo, mut hi) = (0.0, reach);
                        for _ in 0..40 {
                            let mid = (lo + hi) / 2.0;
                            if self.outside_px(cx + mid * dx, cy + mid * dy) <= 0.0 {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        (cx + lo * dx, cy + lo * dy)
                    })
                    .collect()
            }
        }
    }
}

/// Which pixels of a frame are kept.
#[derive(Debug, Clone, PartialEq)]
pub struct FovMask {
    pub width: u32,
    pub height: u32,
    /// Row-major, `true`: kept.
    keep: Vec<bool>,
}

impl FovMask {
    /// The pixels inside `fov` of a `width` x `height` frame.
    pub fn of(fov: &FieldOfView, width: u32, height: u32) -> FovMask {
        let keep = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| fov.contains_pixel(x, y))
            .collect();
        FovMask {
            width,
            height,
            keep,
        }
    }

    /// A mask image (`--mask FILE.png`): white (luminance >= 128) is kept.
    pub fn load(path: &Path) -> Result<FovMask> {
        let image = image::open(path)
            .map_err(|e| Error::invalid(format!("--mask {}: {e}", path.display())))?
            .into_luma8();
        let (width, height) = image.dimensions();
        let keep: Vec<bool> = image.pixels().map(|p| p.0[0] >= 128).collect();
        if !keep.contains(&true) {
            return Err(Error::invalid(format!(
                "--mask {}: no white pixel (white is the field of view kept)",
                path.display()
            )));
        }
        Ok(FovMask {
            width,
            height,
            keep,
        })
    }

    pub fn keeps(&self, x: u32, y: u32) -> bool {
        self.keep[(y * self.width + x) as usize]
    }

    /// Pixels kept.
    pub fn kept_px(&self) -> u64 {
        self.keep.iter().filter(|k| **k).count() as u64
    }

    /// The smallest box holding every kept pixel: `[left, top, right, bottom]` (right and bottom
    /// exclusive).
    pub fn bounding_box_px(&self) -> [u32; 4] {
        let mut b = [self.width, self.height, 0, 0];
        for (i, _) in self.keep.iter().enumerate().filter(|(_, k)| **k) {
            let (x, y) = (i as u32 % self.width, i as u32 / self.width);
            b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
        }
        b
    }

    /// Whether a `width` x `height` frame fits this mask; the error names both sizes.
    pub fn check_size(&self, width: u32, height: u32) -> Result<()> {
        if (width, height) == (self.width, self.height) {
            Ok(())
        } else {
            Err(Error::invalid(format!(
                "a {width}x{height} frame, but the field-of-view mask is {}x{} (--mask must be \
                 the frames' size)",
                self.width, self.height
            )))
        }
    }

    /// Blacks out every pixel of `rgb` the mask does not keep.
    pub fn apply(&self, rgb: &mut RgbImage) -> Result<()> {
        self.check_size(rgb.width(), rgb.height())?;
        for (px, keep) in rgb.pixels_mut().zip(&self.keep) {
            if !keep {
                px.0 = [0, 0, 0];
            }
        }
        Ok(())
    }

    /// Blacks out every pixel of rows of `bytes_per_pixel` bytes, `step` apart, the mask does not
    /// keep (a raw image's own layout).
    pub fn apply_raw(&self, data: &mut [u8], step: usize, bytes_per_pixel: usize) {
        for (y, row) in data.chunks_mut(step).take(self.height as usize).enumerate() {
            for (x, px) in row
                .chunks_exact_mut(bytes_per_pixel)
                .take(self.width as usize)
                .enumerate()
            {
                if !self.keep[y * self.width as usize + x] {
                    px.fill(0);
                }
            }
        }
    }

    /// The shape fitted to the kept pixels ([`fit`]).
    pub fn fitted(&self) -> Option<FieldOfView> {
        fit(&self.keep, self.width, self.height)
    }
}

/// Counts, over sampled frames, how often each pixel is bright.
#[derive(Debug, Default)]
pub struct FovFinder {
    size: (u32, u32),
    bright: Vec<u32>,
    pub frames: u32,
}

impl FovFinder {
    /// Adds a frame (every frame must have the first one's size).
    pub fn add(&mut self, rgb: &RgbImage) -> Result<()> {
        if self.frames == 0 {
            self.size = rgb.dimensions();
            self.bright = vec![0; rgb.as_raw().len() / 3];
        } else if rgb.dimensions() != self.size {
            return Err(Error::invalid(format!(
                "the frames change size ({}x{}, then {}x{}): no one field of view; give --mask",
                self.size.0,
                self.size.1,
                rgb.width(),
                rgb.height()
            )));
        }
        for (count, px) in self.bright.iter_mut().zip(rgb.pixels()) {
            if px.0.iter().any(|c| *c >= BRIGHT_LEVEL) {
                *count += 1;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// The field of view fitted to the pixels bright in at least half the frames, and its mask.
    pub fn finish(&self) -> Result<(FieldOfView, FovMask)> {
        let (w, h) = self.size;
        if self.frames == 0 {
            return Err(Error::invalid(
                "no frame of the clip decodes: its field of view cannot be found; give --mask",
            ));
        }
        let often: Vec<bool> = self
            .bright
            .iter()
            .map(|n| 2 * u64::from(*n) >= u64::from(self.frames))
            .collect();
        let region = filled(&largest_region(&often, w, h), w, h);
        let share = region.iter().filter(|k| **k).count() as f64 / f64::from(w * h).max(1.0);
        if share < MIN_SHARE {
            return Err(Error::invalid(format!(
                "no field of view found: the largest region bright in most frames covers {:.1}% \
                 of the frame (at least {:.0}% expected); give it with --mask FILE.png",
                share * 100.0,
                MIN_SHARE * 100.0
            )));
        }
        let fov = fit(&region, w, h).ok_or_else(|| {
            Error::invalid("the field of view could not be fitted; give it with --mask FILE.png")
        })?;
        Ok((fov, FovMask::of(&fov, w, h)))
    }
}

/// The largest 4-connected region of `on` pixels.
fn largest_region(on: &[bool], w: u32, h: u32) -> Vec<bool> {
    let (w, h) = (w as usize, h as usize);
    let mut label = vec![0u32; on.len()];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut queue = VecDeque::new();
    for start in 0..on.len() {
        if !on[start] || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        queue.push_back(start);
        let mut size = 0;
        while let Some(i) = queue.pop_front() {
            size += 1;
            for j in neighbours(i, w, h) {
                if on[j] && label[j] == 0 {
                    label[j] = next;
                    queue.push_back(j);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
    }
    label.iter().map(|l| best != 0 && *l == best).collect()
}

/// The 4-connected neighbours of pixel `i` of a `w` x `h` frame (row-major).
fn neighbours(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (i % w, i / w);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < w).then(|| i + 1),
        (y > 0).then(|| i - w),
        (y + 1 < h).then(|| i + w),
    ]
    .into_iter()
    .flatten()
}

/// `region` with its holes filled: every pixel not reachable from the frame's border through
/// pixels outside it.
fn filled(region: &[bool], w: u32, h: u32) -> Vec<bool> {
    let (w, h) = (w as usize, h as usize);
    let mut outside = vec![false; region.len()];
    let mut queue: VecDeque<usize> = (0..region.len())
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            (x == 0 || y == 0 || x + 1 == w || y + 1 == h) && !region[i]
        })
        .collect();
    for &i in &queue {
        outside[i] = true;
    }
    while let Some(i) = queue.pop_front() {
        for j in neighbours(i, w, h) {
            if !region[j] && !outside[j] {
                outside[j] = true;
                queue.push_back(j);
            }
        }
    }
    outside.iter().map(|o| !o).collect()
}

/// The circle or rounded rectangle that differs from `region` in fewer pixels (`None`: an empty
/// region). A rounded rectangle that is a square within [`CIRCLE_WITHIN_PX`] whose corner radius
/// is half its side within as much is a circle (the two fits then differ by a few edge pixels,
/// either way).
pub fn fit(region: &[bool], w: u32, h: u32) -> Option<FieldOfView> {
    let rect = fit_rounded_rect(region, w, h);
    let circle = fit_circle(region, w, h);
    if let (
        Some(FieldOfView::RoundedRect {
            left_px,
            top_px,
            right_px,
            bottom_px,
            corner_radius_px,
        }),
        Some(circle),
    ) = (rect, circle)
    {
        let (a, b) = (right_px - left_px, bottom_px - top_px);
        if (a - b).abs() <= CIRCLE_WITHIN_PX
            && corner_radius_px >= a.min(b) / 2.0 - CIRCLE_WITHIN_PX
        {
            return Some(circle);
        }
    }
    [rect, circle]
        .into_iter()
        .flatten()
        .map(|fov| {
            let mask = FovMask::of(&fov, w, h);
            let differ = mask.keep.iter().zip(region).filter(|(a, b)| a != b).count();
            (differ, fov)
        })
        .min_by_key(|(differ, _)| *differ)
        .map(|(_, fov)| fov)
}

/// See [`fit`].
const CIRCLE_WITHIN_PX: f64 = 2.0;

/// The region's bounding box, the corner radius from its area (a rounded rectangle of sides
/// `a` x `b` and radius `r` covers `ab - (4 - pi) r^2`).
fn fit_rounded_rect(region: &[bool], w: u32, h: u32) -> Option<FieldOfView> {
    let (mut l, mut t, mut r, mut b, mut area) = (w, h, 0, 0, 0u64);
    for (i, _) in region.iter().enumerate().filter(|(_, k)| **k) {
        let (x, y) = (i as u32 % w, i as u32 / w);
        (l, t, r, b) = (l.min(x), t.min(y), r.max(x + 1), b.max(y + 1));
        area += 1;
    }
    if area == 0 {
        return None;
    }
    let (bw, bh) = (f64::from(r - l), f64::from(b - t));
    let corner = ((bw * bh - area as f64).max(0.0) / (4.0 - std::f64::consts::PI))
        .sqrt()
        .min(bw.min(bh) / 2.0);
    Some(FieldOfView::RoundedRect {
        left_px: f64::from(l),
        top_px: f64::from(t),
        right_px: f64::from(r),
        bottom_px: f64::from(b),
        corner_radius_px: corner,
    })
}

/// The circle through the region's edge pixels (those with a 4-neighbour outside it, not on the
/// frame's border), by algebraic least squares (Kåsa): `x² + y² + Dx + Ey + F = 0`.
fn fit_circle(region: &[bool], w: u32, h: u32) -> Option<FieldOfView> {
    let (wu, hu) = (w as usize, h as usize);
    // sums of the normal equations
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    let mut n = 0u64;
    for (i, _) in region.iter().enumerate().filter(|(_, k)| **k) {
        let (x, y) = (i % wu, i / wu);
        if x == 0 || y == 0 || x + 1 == wu || y + 1 == hu {
            continue;
        }
        if region[i - 1] && region[i + 1] && region[i - wu] && region[i + wu] {
            continue;
        }
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        let row = [px, py, 1.0];
        let rhs = -(px * px + py * py);
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += row[a] * row[b];
            }
            v[a] += row[a] * rhs;
        }
        n += 1;
    }
    if n < 8 {
        return None;
    }
    let [d, e, f] = solve3(m, v)?;
    let (cx, cy) = (-d / 2.0, -e / 2.0);
    let r2 = cx * cx + cy * cy - f;
    // (the edge pixels' centres lie half a pixel inside the edge)
    (r2 > 0.0).then(|| FieldOfView::Circle {
        cx_px: cx,
        cy_px: cy,
        radius_px: r2.sqrt() + 0.5,
    })
}

/// `m x = v` by Gaussian elimination with partial pivoting; `None` when singular.
fn solve3(mut m: [[f64; 3]; 3], mut v: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let pivot = (col..3).max_by(|a, b| m[*a][col].abs().total_cmp(&m[*b][col].abs()))?;
        if m[pivot][col].abs() < 1e-9 {
            return None;
        }
        m.swap(col, pivot);
        v.swap(col, pivot);
        for row in col + 1..3 {
            let k = m[row][col] / m[col][col];
            let pivot_row = m[col];
            for (x, p) in m[row].iter_mut().zip(pivot_row).skip(col) {
                *x -= k * p;
            }
            v[row] -= k * v[col];
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let s: f64 = (row + 1..3).map(|c| m[row][c] * x[c]).sum();
        x[row] = (v[row] - s) / m[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_with(fov: &FieldOfView, w: u32, h: u32, text: bool) -> RgbImage {
        let mut img = RgbImage::from_fn(w, h, |x, y| {
            if fov.contains_pixel(x, y) {
                image::Rgb([180, 90 + (x % 50) as u8, 80])
            } else {
                image::Rgb([0, 0, 0])
            }
        });
        if text {
            // bright "text" in the left bar, apart from the field of view
            for y in 20..30 {
                for x in 4..30 {
                    if x % 3 != 0 {
                        img.put_pixel(x, y, image::Rgb([240, 240, 240]));
                    }
                }
            }
        }
        img
    }

    #[test]
    fn a_circle_and_a_rounded_rectangle_are_found_within_a_pixel_despite_text() {
        // The bug: text in the border taken into the field of view (a box around both), or the
        // wrong model chosen, or the fit off by the half pixel of the edge pixels' centres.
        for drawn in [
            FieldOfView::Circle {
                cx_px: 190.0,
                cy_px: 120.0,
                radius_px: 110.3,
            },
            FieldOfView::RoundedRect {
                left_px: 60.0,
                top_px: 10.0,
                right_px: 310.0,
                bottom_px: 230.0,
                corner_radius_px: 24.0,
            },
        ] {
            let mut finder = FovFinder::default();
            for _ in 0..3 {
                finder.add(&frame_with(&drawn, 320, 240, true)).unwrap();
            }
            let (found, mask) = finder.finish().unwrap();
            assert_eq!(
                std::mem::discriminant(&found),
                std::mem::discriminant(&drawn),
                "{found:?}"
            );
            assert!(
                found.edge_distance_px(&drawn) <= 1.0,
                "{found:?} vs {drawn:?}"
            );
            assert!(!mask.keeps(10, 25), "text kept");
        }
    }

    #[test]
    fn a_dark_frame_has_no_field_of_view() {
        let mut finder = FovFinder::default();
        finder.add(&RgbImage::new(64, 48)).unwrap();
        let err = finder.finish().unwrap_err().to_string();
        assert!(err.contains("--mask"), "{err}");
    }
}
