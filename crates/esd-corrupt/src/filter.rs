//! Linear filtering on single-channel planes: border modes, 1-D Gaussian kernels (OpenCV and
//! SciPy conventions), separable correlation and dense 2-D correlation.

/// How a filter reads outside the plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Border {
    /// OpenCV `BORDER_REFLECT_101`: `gfedcb|abcdefgh|gfedcba` (edge sample not repeated).
    Reflect101,
    /// SciPy `mode='reflect'`: `dcba|abcd|dcba` (half-sample symmetric, edge sample repeated).
    Reflect,
}

impl Border {
    /// Maps any (possibly far out of range) index into `0..n`; `n` must be at least 1.
    #[inline]
    pub fn index(self, i: isize, n: usize) -> usize {
        let n = n as isize;
        if (0..n).contains(&i) {
            return i as usize;
        }
        let (period, last) = match self {
            Border::Reflect101 if n == 1 => return 0,
            Border::Reflect101 => (2 * n - 2, 2 * n - 2),
            Border::Reflect => (2 * n, 2 * n - 1),
        };
        let m = i.rem_euclid(period);
        (if m < n { m } else { last - m }) as usize
    }
}

/// `cv2.getGaussianKernel(n, sigma)` for `sigma > 0`: `exp(-(i - (n-1)/2)^2 / (2 sigma^2))`,
/// normalised (computed in `f64`, stored as `f32` like OpenCV's `CV_32F` kernels).
pub(crate) fn gaussian_kernel_cv(n: usize, sigma: f64) -> Vec<f32> {
    let scale = -0.5 / (sigma * sigma);
    let c = (n as f64 - 1.0) * 0.5;
    let raw: Vec<f64> = (0..n)
        .map(|i| (scale * (i as f64 - c).powi(2)).exp())
        .collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|v| (v / sum) as f32).collect()
}

/// `scipy.ndimage.gaussian_filter`'s 1-D kernel: radius `int(truncate * sigma + 0.5)`,
/// `exp(-x^2 / (2 sigma^2))` normalised. A non-positive sigma gives the identity `[1]`.
pub(crate) fn gaussian_kernel_scipy(sigma: f64, truncate: f64) -> Vec<f32> {
    if sigma <= 1e-15 {
        return vec![1.0];
    }
    let radius = (truncate * sigma + 0.5) as isize;
    let raw: Vec<f64> = (-radius..=radius)
        .map(|x| (-0.5 / (sigma * sigma) * (x * x) as f64).exp())
        .collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|v| (v / sum) as f32).collect()
}

/// Correlates every row of a `w x h` plane with an odd-length kernel (centre at `len / 2`).
pub(crate) fn correlate_rows(
    plane: &[f32],
    w: usize,
    h: usize,
    k: &[f32],
    border: Border,
) -> Vec<f32> {
    let r = k.len() / 2;
    let mut out = vec![0.0f32; w * h];
    let mut padded = vec![0.0f32; w + 2 * r];
    for y in 0..h {
        let row = &plane[y * w..(y + 1) * w];
        for (j, p) in padded.iter_mut().enumerate() {
            *p = row[border.index(j as isize - r as isize, w)];
        }
        let dst = &mut out[y * w..(y + 1) * w];
        for (t, &kt) in k.iter().enumerate() {
            for (d, &s) in dst.iter_mut().zip(&padded[t..t + w]) {
                *d += kt * s;
            }
        }
    }
    out
}

/// Correlates every column of a `w x h` plane with an odd-length kernel (centre at `len / 2`).
pub(crate) fn correlate_cols(
    plane: &[f32],
    w: usize,
    h: usize,
    k: &[f32],
    border: Border,
) -> Vec<f32> {
    let r = k.len() as isize / 2;
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        for (t, &kt) in k.iter().enumerate() {
            let sy = border.index(y as isize + t as isize - r, h);
            for (d, &s) in dst.iter_mut().zip(&plane[sy * w..(sy + 1) * w]) {
                *d += kt * s;
            }
        }
    }
    out
}

/// Kernel weights below this are left out of [`correlate_2d`].
const NEGLIGIBLE_TAP: f32 = 1e-12;

/// Dense 2-D correlation of a `w x h` plane with a square odd `ks x ks` kernel (row-major),
/// anchored at its centre, like `cv2.filter2D(plane, -1, kernel, borderType=...)`.
///
/// Taps below [`NEGLIGIBLE_TAP`] at the ends of each kernel row are skipped: together they move
/// an output by less than 1e-7 of a grey level, and they are often subnormal (the defocus disk blurred with sigma 0.1 has
/// corner weights near e^-100), which would make the loop several times slower.
pub(crate) fn correlate_2d(
    plane: &[f32],
    w: usize,
    h: usize,
    kernel: &[f32],
    ks: usize,
    border: Border,
) -> Vec<f32> {
    let r = ks / 2;
    let pw = w + 2 * r;
    // Rows padded horizontally once; vertical borders are resolved per output row.
    let mut padded = vec![0.0f32; pw * h];
    for y in 0..h {
        let row = &plane[y * w..(y + 1) * w];
        for (j, p) in padded[y * pw..(y + 1) * pw].iter_mut().enumerate() {
            *p = row[border.index(j as isize - r as isize, w)];
        }
    }
    // Per kernel row, the run of columns holding non-zero taps.
    let runs: Vec<(usize, usize, usize)> = (0..ks)
        .filter_map(|ky| {
            let krow = &kernel[ky * ks..(ky + 1) * ks];
            let first = krow.iter().position(|&v| v.abs() >= NEGLIGIBLE_TAP)?;
            let last = krow.iter().rposition(|&v| v.abs() >= NEGLIGIBLE_TAP)?;
            Some((ky, first, last))
        })
        .collect();
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        for &(ky, first, last) in &runs {
            let sy = border.index(y as isize + ky as isize - r as isize, h);
            let src = &padded[sy * pw..(sy + 1) * pw];
            let k = &kernel[ky * ks..(ky + 1) * ks];
            // Four taps per pass over the row, then the remainder one at a time.
            let mut kx = first;
            while kx + 3 <= last {
                let (a, b, c, d) = (k[kx], k[kx + 1], k[kx + 2], k[kx + 3]);
                let s0 = &src[kx..kx + w];
                let s1 = &src[kx + 1..kx + 1 + w];
                let s2 = &src[kx + 2..kx + 2 + w];
                let s3 = &src[kx + 3..kx + 3 + w];
                for ((((o, &p), &q), &u), &v) in dst.iter_mut().zip(s0).zip(s1).zip(s2).zip(s3) {
                    *o += a * p + b * q + c * u + d * v;
                }
                kx += 4;
            }
            for (t, &kv) in k.iter().enumerate().take(last + 1).skip(kx) {
                for (o, &p) in dst.iter_mut().zip(&src[t..t + w]) {
                    *o += kv * p;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_101_matches_opencv() {
        let n = 4;
        let got: Vec<usize> = (-5..9).map(|i| Border::Reflect101.index(i, n)).collect();
        // ... 3 2 1 | 0 1 2 3 | 2 1 0 1 2 ...
        assert_eq!(got, vec![1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1, 0, 1, 2]);
        assert_eq!(Border::Reflect101.index(-7, 1), 0);
    }

    #[test]
    fn reflect_matches_scipy() {
        let n = 3;
        let got: Vec<usize> = (-4..7).map(|i| Border::Reflect.index(i, n)).collect();
        // ... 2 1 0 | 0 1 2 | 2 1 0 | 0 ...
        assert_eq!(got, vec![2, 2, 1, 0, 0, 1, 2, 2, 1, 0, 0]);
        assert_eq!(Border::Reflect.index(5, 1), 0);
    }

    #[test]
    fn gaussian_kernels_are_normalised() {
        let k = gaussian_kernel_scipy(1.28, 3.0);
        assert_eq!(k.len(), 9);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(gaussian_kernel_scipy(0.01, 3.0), vec![1.0]);
        let c = gaussian_kernel_cv(3, 0.5);
        assert!((c[0] - 0.106_507).abs() < 1e-5 && (c[1] - 0.786_986).abs() < 1e-5);
    }
}
