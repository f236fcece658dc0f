//! The digital corruptions: contrast, elastic transform, pixelate (PIL box down, nearest up) and
//! JPEG compression.

use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::Severity;
use super::buf::Buf;
use super::filter::{Border, correlate_cols, correlate_rows, gaussian_kernel_scipy};

const CONTRAST: [f32; 5] = [0.4, 0.3, 0.2, 0.1, 0.05];
const ELASTIC_ALPHA: [f32; 5] = [12.5, 16.25, 21.25, 25.0, 30.0];
const PIXELATE: [f64; 5] = [0.6, 0.5, 0.4, 0.3, 0.25];
const JPEG_QUALITY: [u8; 5] = [25, 18, 15, 10, 7];

/// `(x - m) * c + m` with `m` the per-channel mean.
pub(crate) fn contrast(x: &mut Buf, s: Severity) {
    let c = CONTRAST[s.index()];
    let mut sum = [0.0f64; 3];
    for px in x.data.chunks_exact(3) {
        for (a, &v) in sum.iter_mut().zip(px) {
            *a += f64::from(v);
        }
    }
    let n = (x.w * x.h).max(1) as f64;
    let mean = sum.map(|a| (a / n) as f32);
    for px in x.data.chunks_exact_mut(3) {
        for (v, &m) in px.iter_mut().zip(&mean) {
            *v = (*v - m) * c + m;
        }
    }
}

/// Parameters of the elastic transform: displacement fields
/// `d = gaussian_filter(U(-amplitude, amplitude), (sigma_rows, sigma_cols), truncate=3,
/// mode='reflect') * alpha` for rows and columns, then a bilinear remap with reflect border.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticParams {
    /// Scale applied to the smoothed fields (pixels per unit of field).
    pub alpha: f32,
    /// Gaussian sigma along rows (axis 0), in pixels.
    pub sigma_rows: f64,
    /// Gaussian sigma along columns (axis 1), in pixels.
    pub sigma_cols: f64,
    /// Half-width of the uniform noise the fields start from.
    pub amplitude: f64,
}

impl ElasticParams {
    /// The reference's size-independent parameters for an `h x w` image: `sigma = 0.01 * (h, w)`,
    /// `alpha = 250 * (.05, .065, .085, .1, .12)`, and the noise half-width `0.005 * h` for both
    /// fields (bethgelab's `max_dx = max_dy = shape[0] * 0.005`).
    pub fn reference(s: Severity, h: u32, w: u32) -> Self {
        ElasticParams {
            alpha: ELASTIC_ALPHA[s.index()],
            sigma_rows: 0.01 * f64::from(h),
            sigma_cols: 0.01 * f64::from(w),
            amplitude: 0.005 * f64::from(h),
        }
    }
}

/// The elastic transform with explicit parameters (`alpha = 0` is the identity).
pub fn elastic_with_params(image: &RgbImage, params: &ElasticParams, seed: u64) -> RgbImage {
    if image.width() == 0 || image.height() == 0 {
        return image.clone();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    elastic(&Buf::from_rgb(image), params, &mut rng).to_rgb()
}

pub(crate) fn elastic_for_severity(x: &Buf, s: Severity, rng: &mut ChaCha8Rng) -> Buf {
    elastic(x, &ElasticParams::reference(s, x.h as u32, x.w as u32), rng)
}

fn displacement_field(x: &Buf, p: &ElasticParams, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let a = p.amplitude;
    let noise: Vec<f32> = (0..x.w * x.h)
        .map(|_| (-a + 2.0 * a * rng.random::<f64>()) as f32)
        .collect();
    let kr = gaussian_kernel_scipy(p.sigma_rows, 3.0);
    let kc = gaussian_kernel_scipy(p.sigma_cols, 3.0);
    let smooth = correlate_cols(&noise, x.w, x.h, &kr, Border::Reflect);
    let mut field = correlate_rows(&smooth, x.w, x.h, &kc, Border::Reflect);
    for v in &mut field {
        *v *= p.alpha;
    }
    field
}

fn elastic(x: &Buf, p: &ElasticParams, rng: &mut ChaCha8Rng) -> Buf {
    // Same draw order as the reference: the column field (dx), then the row field (dy).
    let dx = displacement_field(x, p, rng);
    let dy = displacement_field(x, p, rng);
    let (w, h) = (x.w, x.h);
    let mut out = Buf {
        w,
        h,
        data: vec![0.0; x.data.len()],
    };
    // Linear interpolation on the half-sample-symmetric extension (map_coordinates, order=1,
    // mode='reflect').
    let tap = |c: f64, n: usize| {
        let f = c.floor();
        let t = (c - f) as f32;
        let i = f as isize;
        (
            Border::Reflect.index(i, n),
            Border::Reflect.index(i + 1, n),
            t,
        )
    };
    for y in 0..h {
        for xx in 0..w {
            let i = y * w + xx;
            let (r0, r1, ty) = tap(y as f64 + f64::from(dy[i]), h);
            let (c0, c1, tx) = tap(xx as f64 + f64::from(dx[i]), w);
            let (a, b) = (x.row(r0), x.row(r1));
            for ch in 0..3 {
                let top = a[c0 * 3 + ch] * (1.0 - tx) + a[c1 * 3 + ch] * tx;
                let bot = b[c0 * 3 + ch] * (1.0 - tx) + b[c1 * 3 + ch] * tx;
                out.data[i * 3 + ch] = top * (1.0 - ty) + bot * ty;
            }
        }
    }
    out
}

/// PIL `BOX` resampling coefficients for one axis: per output index, the first input index and
/// the normalised weights (Pillow's `precompute_coeffs` with the box filter `-0.5 < x <= 0.5`).
fn box_coeffs(n_in: usize, n_out: usize) -> Vec<(usize, Vec<f64>)> {
    let scale = n_in as f64 / n_out as f64;
    let filterscale = scale.max(1.0);
    let support = 0.5 * filterscale;
    (0..n_out)
        .map(|o| {
            let center = (o as f64 + 0.5) * scale;
            let lo = ((center - support + 0.5) as isize).max(0) as usize;
            let hi = ((center + support + 0.5) as usize).min(n_in);
            let mut k: Vec<f64> = (lo..hi)
                .map(|i| {
                    let t = (i as f64 - center + 0.5) / filterscale;
                    if t > -0.5 && t <= 0.5 { 1.0 } else { 0.0 }
                })
                .collect();
            let total: f64 = k.iter().sum();
            if total > 0.0 {
                k.iter_mut().for_each(|v| *v /= total);
            }
            (lo, k)
        })
        .collect()
}

/// PIL `NEAREST` resize source index: `floor((o + 0.5) * n_in / n_out)`.
fn nearest_index(o: usize, n_in: usize, n_out: usize) -> usize {
    (((o as f64 + 0.5) * n_in as f64 / n_out as f64) as usize).min(n_in - 1)
}

/// `resize((int(w * c), int(h * c)), BOX)` (at least 1 x 1), then `resize((w, h), NEAREST)`.
/// Like PIL, the box pass runs horizontally then vertically, rounding to `u8` after each.
pub(crate) fn pixelate(image: &RgbImage, s: Severity) -> RgbImage {
    let c = PIXELATE[s.index()];
    let (w, h) = (image.width() as usize, image.height() as usize);
    let sw = ((w as f64 * c) as usize).max(1);
    let sh = ((h as f64 * c) as usize).max(1);
    let src = image.as_raw();
    let round = |v: f64| (v + 0.5).floor().clamp(0.0, 255.0) as u8;

    let cx = box_coeffs(w, sw);
    let mut horiz = vec![0u8; sw * h * 3];
    for y in 0..h {
        for (o, (lo, k)) in cx.iter().enumerate() {
            for ch in 0..3 {
                let acc: f64 = k
                    .iter()
                    .enumerate()
                    .map(|(j, &wt)| wt * f64::from(src[(y * w + lo + j) * 3 + ch]))
                    .sum();
                horiz[(y * sw + o) * 3 + ch] = round(acc);
            }
        }
    }
    let cy = box_coeffs(h, sh);
    let mut small = vec![0u8; sw * sh * 3];
    for (o, (lo, k)) in cy.iter().enumerate() {
        for xx in 0..sw * 3 {
            let acc: f64 = k
                .iter()
                .enumerate()
                .map(|(j, &wt)| wt * f64::from(horiz[(lo + j) * sw * 3 + xx]))
                .sum();
            small[o * sw * 3 + xx] = round(acc);
        }
    }

    let cols: Vec<usize> = (0..w).map(|o| nearest_index(o, sw, w)).collect();
    let mut out = RgbImage::new(w as u32, h as u32);
    for (y, row) in out.as_mut().chunks_exact_mut(w * 3).enumerate() {
        let sy = nearest_index(y, sh, h);
        for (px, &sx) in row.chunks_exact_mut(3).zip(&cols) {
            px.copy_from_slice(&small[(sy * sw + sx) * 3..(sy * sw + sx) * 3 + 3]);
        }
    }
    out
}

/// The largest tile side the JPEG format allows, rounded down to a whole 4:2:0 MCU (16 px).
const JPEG_MAX_TILE: u32 = 65_520;

/// Encodes at the severity's quality (libjpeg quality scaling of the Annex K tables, 4:2:0
/// chroma subsampling by 2x2 averaging, as PIL's default `save(..., 'JPEG', quality=c)`), then
/// decodes. Images over JPEG's 65535 px limit are coded in MCU-aligned tiles.
pub(crate) fn jpeg(image: &RgbImage, s: Severity) -> RgbImage {
    jpeg_with_quality(image, JPEG_QUALITY[s.index()])
}

/// JPEG round trip at an explicit quality (1..=100).
pub fn jpeg_with_quality(image: &RgbImage, quality: u8) -> RgbImage {
    let (w, h) = image.dimensions();
    if w <= JPEG_MAX_TILE && h <= JPEG_MAX_TILE {
        return jpeg_tile(image, quality).unwrap_or_else(|| image.clone());
    }
    let mut out = image.clone();
    for y0 in (0..h).step_by(JPEG_MAX_TILE as usize) {
        for x0 in (0..w).step_by(JPEG_MAX_TILE as usize) {
            let tw = JPEG_MAX_TILE.min(w - x0);
            let th = JPEG_MAX_TILE.min(h - y0);
            let tile = image::imageops::crop_imm(image, x0, y0, tw, th).to_image();
            if let Some(coded) = jpeg_tile(&tile, quality) {
                image::imageops::replace(&mut out, &coded, i64::from(x0), i64::from(y0));
            }
        }
    }
    out
}

/// One encode/decode; `None` only if the codec refuses (it does not for 1..=65535 px sides).
fn jpeg_tile(image: &RgbImage, quality: u8) -> Option<RgbImage> {
    let (w, h) = image.dimensions();
    let mut bytes = Vec::new();
    let mut encoder = jpeg_encoder::Encoder::new(&mut bytes, quality.clamp(1, 100));
    encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    encoder.set_chroma_subsampling_method(jpeg_encoder::ChromaSubsamplingMethod::Average);
    encoder
        .encode(
            image.as_raw(),
            u16::try_from(w).ok()?,
            u16::try_from(h).ok()?,
            jpeg_encoder::ColorType::Rgb,
        )
        .ok()?;
    let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg).ok()?;
    let rgb = decoded.into_rgb8();
    (rgb.dimensions() == (w, h)).then_some(rgb)
}
