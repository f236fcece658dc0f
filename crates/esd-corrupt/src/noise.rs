//! The per-element noise corruptions: gaussian, shot (Poisson), impulse (salt & pepper), speckle.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};

use super::Severity;
use super::buf::Buf;

const GAUSSIAN: [f32; 5] = [0.08, 0.12, 0.18, 0.26, 0.38];
const SHOT: [f64; 5] = [60.0, 25.0, 12.0, 5.0, 3.0];
const IMPULSE: [f64; 5] = [0.03, 0.06, 0.09, 0.17, 0.27];
const SPECKLE: [f32; 5] = [0.15, 0.20, 0.35, 0.45, 0.60];

/// `x + N(0, c)`.
pub(crate) fn gaussian(x: &mut Buf, s: Severity, rng: &mut ChaCha8Rng) {
    let c = GAUSSIAN[s.index()];
    for v in &mut x.data {
        let n: f32 = rng.sample(StandardNormal);
        *v += c * n;
    }
}

/// `Poisson(x * c) / c`.
pub(crate) fn shot(image: &image::RgbImage, s: Severity, rng: &mut ChaCha8Rng) -> Buf {
    let c = SHOT[s.index()];
    // Only 256 distinct rates occur; build each distribution once. Rate 0 always yields 0.
    let dists: Vec<Option<Poisson<f64>>> = (0..256)
        .map(|k| Poisson::new(k as f64 / 255.0 * c).ok())
        .collect();
    let data = image
        .as_raw()
        .iter()
        .map(|&k| match &dists[k as usize] {
            Some(d) => (d.sample(rng) / c) as f32,
            None => 0.0,
        })
        .collect();
    Buf {
        w: image.width() as usize,
        h: image.height() as usize,
        data,
    }
}

/// Salt and pepper (`skimage.util.random_noise(mode='s&p', amount=c)`): each element is
/// replaced with probability `c`, by 1 or 0 with equal probability.
pub(crate) fn impulse(x: &mut Buf, s: Severity, rng: &mut ChaCha8Rng) {
    let c = IMPULSE[s.index()];
    for v in &mut x.data {
        if rng.random_bool(c) {
            *v = if rng.random_bool(0.5) { 1.0 } else { 0.0 };
        }
    }
}

/// `x + x * N(0, c)`.
pub(crate) fn speckle(x: &mut Buf, s: Severity, rng: &mut ChaCha8Rng) {
    let c = SPECKLE[s.index()];
    for v in &mut x.data {
        let n: f32 = rng.sample(StandardNormal);
        *v += *v * c * n;
    }
}
