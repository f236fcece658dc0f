//! The blur corruptions: defocus (anti-aliased disk kernel), motion (one-sided line kernel at a
//! random angle) and zoom (average of centre zooms), with their kernels.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Severity;
use super::buf::Buf;
use super::filter::{Border, correlate_2d, correlate_cols, correlate_rows, gaussian_kernel_cv};

/// (radius, alias_blur) per severity.
const DEFOCUS: [(u32, f64); 5] = [(3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5)];
/// (radius, sigma) per severity.
const MOTION: [(f64, f64); 5] = [
    (10.0, 3.0),
    (15.0, 5.0),
    (15.0, 8.0),
    (15.0, 12.0),
    (20.0, 15.0),
];
/// `np.arange(start, stop, step)` per severity.
const ZOOM: [(f64, f64, f64); 5] = [
    (1.0, 1.11, 0.01),
    (1.0, 1.16, 0.01),
    (1.0, 1.21, 0.02),
    (1.0, 1.26, 0.02),
    (1.0, 1.31, 0.03),
];

/// A square, odd-sized 2-D kernel, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Kernel {
    size: usize,
    weights: Vec<f32>,
}

impl Kernel {
    /// Side length (rows = columns).
    pub fn size(&self) -> usize {
        self.size
    }

    /// Weight at `row`, `col` (both `0..size`).
    pub fn at(&self, row: usize, col: usize) -> f32 {
        self.weights[row * self.size + col]
    }

    /// All weights, row-major.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Sum of all weights.
    pub fn sum(&self) -> f64 {
        self.weights.iter().map(|&v| f64::from(v)).sum()
    }
}

/// The reference's `disk(radius, alias_blur)`: the indicator of `X^2 + Y^2 <= radius^2` on the
/// grid `-8..=8` (radius <= 8) or `-radius..=radius`, normalised to sum 1, then smoothed like
/// `cv2.GaussianBlur(disk, (3, 3) or (5, 5), sigmaX=alias_blur)` (border reflect-101).
///
/// Because that blur reflects at the grid edge, a disk that touches the edge (radius >= 8) comes
/// out summing slightly above 1, exactly as in the reference.
pub fn disk_kernel(radius: u32, alias_blur: f64) -> Kernel {
    let (half, ksize) = if radius <= 8 {
        (8i64, 3)
    } else {
        (i64::from(radius), 5)
    };
    let size = (2 * half + 1) as usize;
    let r2 = i64::from(radius).pow(2);
    let mut disk: Vec<f32> = (-half..=half)
        .flat_map(|y| (-half..=half).map(move |x| if x * x + y * y <= r2 { 1.0 } else { 0.0 }))
        .collect();
    let total: f32 = disk.iter().sum();
    for v in &mut disk {
        *v /= total;
    }
    let g = gaussian_kernel_cv(ksize, alias_blur);
    let rows = correlate_rows(&disk, size, size, &g, Border::Reflect101);
    let weights = correlate_cols(&rows, size, size, &g, Border::Reflect101);
    Kernel { size, weights }
}

/// Per channel `cv2.filter2D(x, -1, disk)` with border reflect-101.
pub(crate) fn defocus(x: &Buf, s: Severity) -> Buf {
    let (radius, alias) = DEFOCUS[s.index()];
    let k = disk_kernel(radius, alias);
    let mut out = x.clone();
    for c in 0..3 {
        let p = correlate_2d(
            &x.plane(c),
            x.w,
            x.h,
            k.weights(),
            k.size(),
            Border::Reflect101,
        );
        out.set_plane(c, &p);
    }
    out
}

/// One tap of a motion kernel: the output at `(x, y)` takes `weight * input(x - dx, y - dy)`
/// (coordinates clamped to the image: edge replication).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionTap {
    pub dx: i64,
    pub dy: i64,
    pub weight: f32,
}

/// The reference's `_motion_blur` kernel: `2 * ceil(radius) + 1` taps `i = 0, 1, ...` with
/// weights `exp(-i^2 / (2 sigma^2))` normalised to sum 1, at offsets
/// `dx = -ceil(i cos(angle) - 0.5)`, `dy = -ceil(i sin(angle) - 0.5)`.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionKernel {
    pub taps: Vec<MotionTap>,
}

impl MotionKernel {
    /// Number of taps (the reference's kernel width).
    pub fn width(&self) -> usize {
        self.taps.len()
    }

    /// Sum of the tap weights.
    pub fn sum(&self) -> f64 {
        self.taps.iter().map(|t| f64::from(t.weight)).sum()
    }
}

/// See [`MotionKernel`]. `angle_deg` is in degrees; a non-positive sigma is treated as a
/// single-tap identity.
pub fn motion_kernel(radius: f64, sigma: f64, angle_deg: f64) -> MotionKernel {
    let width = 2 * radius.max(0.0).ceil() as usize + 1;
    if sigma <= 0.0 || !sigma.is_finite() {
        return MotionKernel {
            taps: vec![MotionTap {
                dx: 0,
                dy: 0,
                weight: 1.0,
            }],
        };
    }
    let raw: Vec<f64> = (0..width)
        .map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp())
        .collect();
    let z: f64 = raw.iter().sum();
    let rad = angle_deg.to_radians();
    let (py, px) = (width as f64 * rad.sin(), width as f64 * rad.cos());
    let hypot = py.hypot(px);
    let taps = raw
        .iter()
        .enumerate()
        .map(|(i, &k)| MotionTap {
            dx: -((i as f64 * px) / hypot - 0.5).ceil() as i64,
            dy: -((i as f64 * py) / hypot - 0.5).ceil() as i64,
            weight: (k / z) as f32,
        })
        .collect();
    MotionKernel { taps }
}

/// `Σ_i k_i * shift(x, dx_i, dy_i)` with edge replication; like the reference, accumulation
/// stops (without renormalising) at the first tap whose shift reaches the image size.
pub(crate) fn apply_motion(x: &Buf, kernel: &MotionKernel) -> Buf {
    let (w, h) = (x.w as i64, x.h as i64);
    let mut out = Buf {
        w: x.w,
        h: x.h,
        data: vec![0.0; x.data.len()],
    };
    for tap in &kernel.taps {
        if tap.dy.abs() >= h || tap.dx.abs() >= w {
            break;
        }
        let k = tap.weight;
        // Output columns whose source column x - dx lies inside the image.
        let lo = tap.dx.max(0) as usize;
        let hi = (w + tap.dx.min(0)) as usize;
        let shift = tap.dx.unsigned_abs() as usize * 3;
        for y in 0..x.h {
            let sy = (y as i64 - tap.dy).clamp(0, h - 1) as usize;
            let src = x.row(sy);
            let dst = &mut out.data[y * x.w * 3..(y + 1) * x.w * 3];
            let (first, last) = (&src[..3], &src[src.len() - 3..]);
            for px in dst[..lo * 3].chunks_exact_mut(3) {
                for (d, s) in px.iter_mut().zip(first) {
                    *d += k * s;
                }
            }
            for px in dst[hi * 3..].chunks_exact_mut(3) {
                for (d, s) in px.iter_mut().zip(last) {
                    *d += k * s;
                }
            }
            let mid = &mut dst[lo * 3..hi * 3];
            let src_mid = if tap.dx >= 0 {
                &src[..mid.len()]
            } else {
                &src[shift..shift + mid.len()]
            };
            for (d, s) in mid.iter_mut().zip(src_mid) {
                *d += k * s;
            }
        }
    }
    out
}

/// Motion blur at an angle drawn from U(-45°, 45°).
pub(crate) fn motion(x: &Buf, s: Severity, rng: &mut ChaCha8Rng) -> Buf {
    let (radius, sigma) = MOTION[s.index()];
    let angle = -45.0 + 90.0 * rng.random::<f64>();
    apply_motion(x, &motion_kernel(radius, sigma, angle))
}

/// `np.arange(start, stop, step)` for floats: `ceil((stop - start) / step)` values
/// `start + i * ((start + step) - start)`, floating-point quirks included (so
/// `arange(1, 1.11, 0.01)` has 12 values, the last 1.11).
pub fn numpy_arange(start: f64, stop: f64, step: f64) -> Vec<f64> {
    let n = ((stop - start) / step).ceil();
    if n.is_nan() || n <= 0.0 {
        return Vec::new();
    }
    let delta = (start + step) - start;
    (0..n as usize).map(|i| start + i as f64 * delta).collect()
}

/// The zoom factors used at a severity.
pub fn zoom_factors(s: Severity) -> Vec<f64> {
    let (a, b, step) = ZOOM[s.index()];
    numpy_arange(a, b, step)
}

/// Input coordinate lookup for one axis of `scipy.ndimage.zoom(order=1)` on a centre crop:
/// for each of the first `n_out` output positions, `(source index 0, source index 1, weight 1)`.
fn zoom_axis(n: usize, z: f64) -> Vec<(usize, usize, f32)> {
    // clipped_zoom: crop ceil(n / z) centred, scipy output size round(crop * z).
    let crop = ((n as f64 / z).ceil() as usize).clamp(1, n);
    let start = (n - crop) / 2;
    let out = (crop as f64 * z).round_ties_even().max(1.0) as usize;
    // scipy (grid_mode=False) maps output o to input o * (in - 1) / (out - 1).
    let factor = if out > 1 {
        (crop - 1) as f64 / (out - 1) as f64
    } else {
        1.0
    };
    (0..n)
        .map(|o| {
            let c = (o as f64 * factor).clamp(0.0, (crop - 1) as f64);
            let i0 = c.floor() as usize;
            let i1 = (i0 + 1).min(crop - 1);
            (start + i0, start + i1, (c - i0 as f64) as f32)
        })
        .collect()
}

/// `(x + Σ_z clipped_zoom(x, z)[:h, :w]) / (n + 1)`.
pub(crate) fn zoom(x: &Buf, s: Severity) -> Buf {
    let zs = zoom_factors(s);
    let mut acc = x.data.clone();
    for &z in &zs {
        let cols = zoom_axis(x.w, z);
        let rows = zoom_axis(x.h, z);
        for (y, &(r0, r1, wy)) in rows.iter().enumerate() {
            let (a, b) = (x.row(r0), x.row(r1));
            let dst = &mut acc[y * x.w * 3..(y + 1) * x.w * 3];
            for (px, &(c0, c1, wx)) in dst.chunks_exact_mut(3).zip(&cols) {
                for (ch, d) in px.iter_mut().enumerate() {
                    let top = a[c0 * 3 + ch] * (1.0 - wx) + a[c1 * 3 + ch] * wx;
                    let bot = b[c0 * 3 + ch] * (1.0 - wx) + b[c1 * 3 + ch] * wx;
                    *d += top * (1.0 - wy) + bot * wy;
                }
            }
        }
    }
    let n = (zs.len() + 1) as f32;
    for v in &mut acc {
        *v /= n;
    }
    Buf {
        w: x.w,
        h: x.h,
        data: acc,
    }
}
