//! The weather corruptions: fog (diamond-square plasma fractal) and brightness (HSV value shift).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Severity;
use super::buf::Buf;

/// (strength s, wibble decay d) per severity.
const FOG: [(f32, f64); 5] = [(1.5, 2.0), (2.0, 2.0), (2.5, 1.7), (2.5, 1.5), (3.0, 1.4)];
const BRIGHTNESS: [f32; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

/// The reference's `plasma_fractal(mapsize, wibbledecay)`: a `mapsize x mapsize` (power of two)
/// height map by diamond-square on a torus, row-major, min-max normalised to [0, 1].
///
/// Each new point is the mean of its four neighbours plus `wibble * U(-wibble, wibble)`;
/// `wibble` starts at 100 and is divided by `wibble_decay` after every level. A map that comes
/// out constant (only for `mapsize == 1`) is all zeros.
pub fn plasma_fractal(mapsize: usize, wibble_decay: f64, rng: &mut impl Rng) -> Vec<f64> {
    let n = mapsize.max(1).next_power_of_two();
    let mut m = vec![0.0f64; n * n];
    let mut step = n;
    let mut wibble = 100.0f64;
    while step >= 2 {
        let half = step / 2;
        let cells = n / step;
        let at = |i: usize, j: usize| i * n + j;
        // Squares: centre = mean of the four corners. Grid index arithmetic wraps (torus).
        for i in 0..cells {
            for j in 0..cells {
                let (i1, j1) = ((i + 1) % cells, (j + 1) % cells);
                let sum = m[at(i * step, j * step)]
                    + m[at(i1 * step, j * step)]
                    + m[at(i * step, j1 * step)]
                    + m[at(i1 * step, j1 * step)];
                m[at(i * step + half, j * step + half)] = wibbled_mean(sum, wibble, rng);
            }
        }
        // Diamonds on the corner rows: (i*step, j*step + half) from the centres above and below
        // and the corners left and right.
        for i in 0..cells {
            for j in 0..cells {
                let (iu, j1) = ((i + cells - 1) % cells, (j + 1) % cells);
                let sum = m[at(i * step + half, j * step + half)]
                    + m[at(iu * step + half, j * step + half)]
                    + m[at(i * step, j * step)]
                    + m[at(i * step, j1 * step)];
                m[at(i * step, j * step + half)] = wibbled_mean(sum, wibble, rng);
            }
        }
        // Diamonds on the centre rows: (i*step + half, j*step) from the centres left and right
        // and the corners above and below.
        for i in 0..cells {
            for j in 0..cells {
                let (i1, jl) = ((i + 1) % cells, (j + cells - 1) % cells);
                let sum = m[at(i * step + half, j * step + half)]
                    + m[at(i * step + half, jl * step + half)]
                    + m[at(i * step, j * step)]
                    + m[at(i1 * step, j * step)];
                m[at(i * step + half, j * step)] = wibbled_mean(sum, wibble, rng);
            }
        }
        step /= 2;
        wibble /= wibble_decay;
    }
    let min = m.iter().copied().fold(f64::INFINITY, f64::min);
    let max = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let range = max - min;
    for v in &mut m {
        *v = if range > 0.0 { (*v - min) / range } else { 0.0 };
    }
    m
}

/// `sum / 4 + wibble * U(-wibble, wibble)`.
fn wibbled_mean(sum: f64, wibble: f64, rng: &mut impl Rng) -> f64 {
    sum / 4.0 + wibble * (-wibble + 2.0 * wibble * rng.random::<f64>())
}

/// `clip((x + s * plasma[:h, :w]) * M / (M + s))` with `M = max(x)`; the plasma side is the
/// next power of two of `max(h, w, 3)` (the reference takes the max over the array's shape,
/// channel axis included). Like the reference, the whole `side x side` map is built (as `f64`:
/// 32 MiB for a 1300 x 1024 frame), because its min-max normalisation spans all of it.
pub(crate) fn fog(x: &mut Buf, s: Severity, rng: &mut ChaCha8Rng) {
    let (strength, decay) = FOG[s.index()];
    let side = x.h.max(x.w).max(3).next_power_of_two();
    let plasma = plasma_fractal(side, decay, rng);
    let max = x.data.iter().copied().fold(0.0f32, f32::max);
    let scale = max / (max + strength);
    for y in 0..x.h {
        let prow = &plasma[y * side..y * side + x.w];
        let row = &mut x.data[y * x.w * 3..(y + 1) * x.w * 3];
        for (px, &p) in row.chunks_exact_mut(3).zip(prow) {
            let add = strength * p as f32;
            for v in px {
                *v = (*v + add) * scale;
            }
        }
    }
}

/// HSV `V = clip(V + c, 0, 1)`, i.e. `rgb * min(V + c, 1) / V` with `V = max(r, g, b)`;
/// black (hue and saturation 0) becomes `(c, c, c)`.
pub(crate) fn brightness(x: &mut Buf, s: Severity) {
    let c = BRIGHTNESS[s.index()];
    for px in x.data.chunks_exact_mut(3) {
        let v = px[0].max(px[1]).max(px[2]);
        if v > 0.0 {
            let k = (v + c).min(1.0) / v;
            for e in px {
                *e *= k;
            }
        } else {
            px.fill(c.min(1.0));
        }
    }
}
