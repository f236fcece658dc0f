//! Tests of esd-corrupt: formulas, kernels, statistics, severity order, determinism and
//! robustness to degenerate image sizes.

use esd_corrupt::{
    Corruption, ElasticParams, Error, Group, Severity, corrupt, disk_kernel, elastic_with_params,
    jpeg_with_quality, motion_kernel, numpy_arange, parse_list, parse_severities, plasma_fractal,
    zoom_factors,
};
use image::{Rgb, RgbImage};
use rand::SeedableRng;
use strum::VariantArray as _;

fn sev(level: u8) -> Severity {
    Severity::new(level).unwrap()
}

fn flat(w: u32, h: u32, v: u8) -> RgbImage {
    RgbImage::from_pixel(w, h, Rgb([v, v, v]))
}

/// A horizontal ramp in red, a vertical ramp plus per-pixel hash noise in green, and a mix of
/// incommensurate sinusoids in blue: structure at every scale and no grid for a blur or pixelate
/// block to line up with. Values stay away from 0 and 255.
fn textured(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let mut k = x.wrapping_mul(374_761_393) ^ y.wrapping_mul(668_265_263);
        k = (k ^ (k >> 13)).wrapping_mul(1_274_126_177);
        let noise = ((k >> 16) % 61) as i32 - 30;
        let (fx, fy) = (f64::from(x), f64::from(y));
        let blue = 120.0
            + 45.0 * (0.37 * fx + 0.23 * fy).sin()
            + 35.0 * (0.13 * fx - 0.31 * fy + 1.0).sin();
        let green = 60 + (y * 120 / h) as i32 + noise;
        Rgb([(40 + x * 150 / w) as u8, green as u8, blue as u8])
    })
}

fn mean_abs_diff(a: &RgbImage, b: &RgbImage) -> f64 {
    let sum: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&p, &q)| u64::from(p.abs_diff(q)))
        .sum();
    sum as f64 / a.as_raw().len() as f64
}

fn mean_std(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut n, mut s, mut s2) = (0.0, 0.0, 0.0);
    for v in values {
        n += 1.0;
        s += v;
        s2 += v * v;
    }
    let mean = s / n;
    (mean, (s2 / n - mean * mean).sqrt())
}

/// `np.uint8(np.clip(v, 0, 1) * 255)` in f64.
fn trunc255(v: f64) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0) as u8
}

// ---------------------------------------------------------------- names, parsing

#[test]
fn names_order_and_groups_follow_the_paper() {
    let names: Vec<&str> = Corruption::VARIANTS.iter().map(|c| c.name()).collect();
    assert_eq!(
        names,
        [
            "gaussian_noise",
            "shot_noise",
            "impulse_noise",
            "speckle_noise",
            "defocus_blur",
            "motion_blur",
            "zoom_blur",
            "fog",
            "brightness",
            "contrast",
            "elastic_transform",
            "pixelate",
            "jpeg_compression"
        ]
    );
    let groups: Vec<Group> = Corruption::VARIANTS.iter().map(|c| c.group()).collect();
    use Group::*;
    assert_eq!(
        groups,
        [
            Noise, Noise, Noise, Blur, Blur, Blur, Blur, Weather, Weather, Digital, Digital,
            Digital, Digital
        ]
    );
    for &c in Corruption::VARIANTS {
        assert_eq!(c.name().parse::<Corruption>().unwrap(), c);
        assert_eq!(c.to_string(), c.name());
        assert_eq!(
            serde_json::to_string(&c).unwrap(),
            format!("\"{}\"", c.name())
        );
    }
    assert_eq!(" Fog ".parse::<Corruption>().unwrap(), Corruption::Fog);
}

#[test]
fn parse_list_accepts_all_and_names() {
    assert_eq!(parse_list("all").unwrap(), Corruption::VARIANTS.to_vec());
    assert_eq!(
        parse_list("fog, gaussian_noise,fog").unwrap(),
        vec![Corruption::Fog, Corruption::GaussianNoise]
    );
    assert_eq!(
        parse_list("").unwrap_err(),
        Error::EmptyList { what: "corruption" }
    );
}

#[test]
fn parse_list_error_names_the_unknown_one_and_lists_valid_ones() {
    let err = parse_list("fog,smoke").unwrap_err();
    assert!(matches!(&err, Error::UnknownCorruption { name, .. } if name == "smoke"));
    let msg = err.to_string();
    assert!(msg.contains("`smoke`"), "{msg}");
    for &c in Corruption::VARIANTS {
        assert!(msg.contains(c.name()), "{msg} lacks {}", c.name());
    }
}

#[test]
fn parse_severities_accepts_ranges_singles_and_lists() {
    let levels = |s: &str| -> Vec<u8> {
        parse_severities(s)
            .unwrap()
            .iter()
            .map(|s| s.get())
            .collect()
    };
    assert_eq!(levels("1-5"), [1, 2, 3, 4, 5]);
    assert_eq!(levels("3"), [3]);
    assert_eq!(levels("1,3,5"), [1, 3, 5]);
    assert_eq!(levels("5, 1-2,2"), [1, 2, 5]);
    for bad in ["0", "6", "5-1", "1-6", "x", "1;2", "-3", ""] {
        assert!(parse_severities(bad).is_err(), "{bad:?} accepted");
    }
    let msg = parse_severities("7").unwrap_err().to_string();
    assert!(msg.contains("`7`") && msg.contains("1..=5"), "{msg}");
}

#[test]
fn severity_is_validated() {
    assert!(Severity::new(0).is_err());
    assert!(Severity::new(6).is_err());
    for level in 1..=5 {
        assert_eq!(Severity::new(level).unwrap().get(), level);
    }
    assert_eq!(serde_json::to_string(&sev(4)).unwrap(), "4");
    assert!(serde_json::from_str::<Severity>("9").is_err());
    assert_eq!(serde_json::from_str::<Severity>("2").unwrap(), sev(2));
}

// ---------------------------------------------------------------- exact formulas

#[test]
fn contrast_scales_deviation_from_the_per_channel_mean() {
    let img = textured(64, 48);
    let c = [0.4, 0.3, 0.2, 0.1, 0.05];
    let n = (64 * 48) as f64;
    let mut means = [0.0f64; 3];
    for p in img.pixels() {
        for ch in 0..3 {
            means[ch] += f64::from(p[ch]) / 255.0 / n;
        }
    }
    for level in 1..=5u8 {
        let out = corrupt(&img, Corruption::Contrast, sev(level), 0);
        let k = c[usize::from(level - 1)];
        for (p, q) in img.pixels().zip(out.pixels()) {
            for ch in 0..3 {
                let x = f64::from(p[ch]) / 255.0;
                let want = trunc255((x - means[ch]) * k + means[ch]);
                assert!(
                    q[ch].abs_diff(want) <= 1,
                    "sev {level}: got {} want {want}",
                    q[ch]
                );
            }
        }
        // Channel means are preserved (up to truncation).
        for ch in 0..3 {
            let m: f64 = out.pixels().map(|p| f64::from(p[ch])).sum::<f64>() / n;
            assert!(
                (m - means[ch] * 255.0).abs() < 1.0,
                "sev {level} ch {ch}: {m}"
            );
        }
    }
}

#[test]
fn brightness_raises_hsv_value() {
    let c = [0.1, 0.2, 0.3, 0.4, 0.5];
    let colours = [[100u8, 50, 25], [200, 100, 50], [10, 200, 120], [0, 0, 0]];
    let img = RgbImage::from_fn(4, 1, |x, _| Rgb(colours[x as usize]));
    for level in 1..=5u8 {
        let k = c[usize::from(level - 1)];
        let out = corrupt(&img, Corruption::Brightness, sev(level), 0);
        for (i, colour) in colours.iter().enumerate() {
            let v = f64::from(*colour.iter().max().unwrap()) / 255.0;
            let want: Vec<u8> = if v == 0.0 {
                vec![trunc255(k); 3]
            } else {
                colour
                    .iter()
                    .map(|&e| trunc255(f64::from(e) / 255.0 * (v + k).min(1.0) / v))
                    .collect()
            };
            let got = out.get_pixel(i as u32, 0).0;
            for ch in 0..3 {
                assert!(
                    got[ch].abs_diff(want[ch]) <= 1,
                    "sev {level} {colour:?}: {got:?} vs {want:?}"
                );
            }
        }
        // Black becomes grey (c, c, c), truncated: 25, 51, 76, 102, 127.
        let black = out.get_pixel(3, 0).0;
        assert_eq!(
            black,
            [[25u8; 3], [51; 3], [76; 3], [102; 3], [127; 3]][usize::from(level - 1)]
        );
    }
    // Hue is kept: the ratios of the channels do not change below saturation.
    let out = corrupt(&img, Corruption::Brightness, sev(1), 0)
        .get_pixel(0, 0)
        .0;
    assert_eq!(out, [125, 62, 31]);
}

#[test]
fn pixelate_makes_constant_blocks_of_rounded_box_means() {
    let img = RgbImage::from_fn(64, 48, |x, y| {
        Rgb([(x * 7 + y * 13) as u8, (x * y) as u8, ((x ^ y) * 9) as u8])
    });
    // Severity 2: factor 0.5, exact 2x2 blocks; PIL averages horizontally then vertically,
    // rounding to uint8 after each pass.
    let out = corrupt(&img, Corruption::Pixelate, sev(2), 0);
    assert_eq!(out.dimensions(), (64, 48));
    let half_up = |a: u32, b: u32| (a + b).div_ceil(2);
    for by in 0..24 {
        for bx in 0..32 {
            let (x, y) = (2 * bx, 2 * by);
            for ch in 0..3 {
                let p = |dx: u32, dy: u32| u32::from(img.get_pixel(x + dx, y + dy)[ch]);
                let want = half_up(half_up(p(0, 0), p(1, 0)), half_up(p(0, 1), p(1, 1))) as u8;
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    assert_eq!(
                        out.get_pixel(x + dx, y + dy)[ch],
                        want,
                        "block ({bx},{by}) ch {ch}"
                    );
                }
            }
        }
    }
    // Severity 5: factor 0.25, 4x4 blocks.
    let out = corrupt(&img, Corruption::Pixelate, sev(5), 0);
    assert_eq!(out.dimensions(), (64, 48));
    for y in 0..48 {
        for x in 0..64 {
            assert_eq!(out.get_pixel(x, y), out.get_pixel(x / 4 * 4, y / 4 * 4));
        }
    }
    assert_ne!(out.get_pixel(0, 0), out.get_pixel(4, 0));
}

// ---------------------------------------------------------------- noise statistics

const BIG: u32 = 512;

#[test]
fn gaussian_noise_has_mean_x_and_std_c() {
    let img = flat(BIG, BIG, 128);
    for (level, c) in [(1u8, 0.08), (2, 0.12)] {
        let out = corrupt(&img, Corruption::GaussianNoise, sev(level), 7);
        let (mean, std) = mean_std(out.as_raw().iter().map(|&v| f64::from(v)));
        // Truncation lowers the mean by half a level on average.
        assert!(
            (mean - (128.0 - 0.5)).abs() < 0.2,
            "sev {level}: mean {mean}"
        );
        let want = c * 255.0;
        assert!(
            (std / want - 1.0).abs() < 0.01,
            "sev {level}: std {std} want {want}"
        );
    }
}

#[test]
fn speckle_noise_has_mean_x_and_std_c_times_x() {
    let img = flat(BIG, BIG, 128);
    let x = 128.0 / 255.0;
    for (level, c) in [(1u8, 0.15), (2, 0.20)] {
        let out = corrupt(&img, Corruption::SpeckleNoise, sev(level), 7);
        let (mean, std) = mean_std(out.as_raw().iter().map(|&v| f64::from(v)));
        assert!(
            (mean - (128.0 - 0.5)).abs() < 0.2,
            "sev {level}: mean {mean}"
        );
        let want = c * x * 255.0;
        assert!(
            (std / want - 1.0).abs() < 0.01,
            "sev {level}: std {std} want {want}"
        );
    }
}

#[test]
fn impulse_noise_replaces_a_fraction_c_with_black_or_white_equally() {
    let img = flat(BIG, BIG, 128);
    let n = img.as_raw().len() as f64;
    for (level, c) in [(1u8, 0.03), (2, 0.06), (3, 0.09), (4, 0.17), (5, 0.27)] {
        let out = corrupt(&img, Corruption::ImpulseNoise, sev(level), 3);
        let white = out.as_raw().iter().filter(|&&v| v == 255).count() as f64;
        let black = out.as_raw().iter().filter(|&&v| v == 0).count() as f64;
        let kept = out.as_raw().iter().filter(|&&v| v == 128).count() as f64;
        assert_eq!(
            white + black + kept,
            n,
            "sev {level}: other values appeared"
        );
        assert!(
            ((white + black) / n - c).abs() < 0.003,
            "sev {level}: {}",
            (white + black) / n
        );
        assert!(
            (white / (white + black) - 0.5).abs() < 0.02,
            "sev {level}: salt share"
        );
    }
}

#[test]
fn shot_noise_is_poisson_of_x_times_c_over_c() {
    let img = flat(BIG, BIG, 128);
    let x = 128.0 / 255.0;
    for (level, c) in [(1u8, 60.0f64), (2, 25.0)] {
        let out = corrupt(&img, Corruption::ShotNoise, sev(level), 11);
        // Values are Poisson counts k scaled by 255 / c (then truncated).
        let allowed: Vec<u8> = (0..=c as u32).map(|k| trunc255(f64::from(k) / c)).collect();
        assert!(
            out.as_raw().iter().all(|v| allowed.contains(v)),
            "sev {level}: non-count value"
        );
        let (mean, std) = mean_std(out.as_raw().iter().map(|&v| f64::from(v) / 255.0));
        assert!((mean - x).abs() < 0.004, "sev {level}: mean {mean}");
        let var = std * std;
        assert!(
            (var / (x / c) - 1.0).abs() < 0.02,
            "sev {level}: var {var} want {}",
            x / c
        );
    }
}

// ---------------------------------------------------------------- kernels

/// The sum of the reference's disk kernel, in closed form.
///
/// The normalised disk sums to 1; `cv2.GaussianBlur` then reads across the grid edge by
/// reflect-101. For a 1-D signal x and taps (g2, g1, g0, g1, g2) that changes the total by
/// g1 (x1 - x0) + g2 (x2 - x0) at each end. In 2-D the rows next to an edge hold n0, n1, n2 disk
/// points (the same on all four edges), each worth 1 / N.
fn disk_sum_after_reflect_101_blur(radius: u32, sigma: f64) -> f64 {
    let half: i64 = if radius <= 8 { 8 } else { i64::from(radius) };
    let r2 = i64::from(radius).pow(2);
    let in_row = |y: i64| (-half..=half).filter(|x| x * x + y * y <= r2).count() as f64;
    let n: f64 = (-half..=half).map(in_row).sum();
    let (n0, n1, n2) = (in_row(-half), in_row(-half + 1), in_row(-half + 2));
    let g = |d: f64| (-d * d / (2.0 * sigma * sigma)).exp();
    let (g1, g2) = if radius <= 8 {
        (g(1.0) / (1.0 + 2.0 * g(1.0)), 0.0)
    } else {
        let z = 1.0 + 2.0 * g(1.0) + 2.0 * g(2.0);
        (g(1.0) / z, g(2.0) / z)
    };
    1.0 + 4.0 * (g1 * (n1 - n0) + g2 * (n2 - n0)) / n
}

#[test]
fn disk_kernel_shape_sum_and_symmetry() {
    for (radius, alias) in [(3u32, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5)] {
        let k = disk_kernel(radius, alias);
        let size = if radius <= 8 {
            17
        } else {
            2 * radius as usize + 1
        };
        assert_eq!(k.size(), size);
        assert_eq!(k.weights().len(), size * size);
        for i in 0..size {
            for j in 0..size {
                let v = k.at(i, j);
                assert!(v >= 0.0);
                for w in [k.at(j, i), k.at(size - 1 - i, j), k.at(i, size - 1 - j)] {
                    assert!((v - w).abs() <= 1e-7, "r {radius}: asymmetric at ({i},{j})");
                }
            }
        }
        assert!(
            (k.sum() - disk_sum_after_reflect_101_blur(radius, alias)).abs() < 1e-5,
            "r {radius}: sum {}",
            k.sum()
        );
        if radius < 8 {
            assert!((k.sum() - 1.0).abs() < 1e-5, "r {radius}: sum {}", k.sum());
        }
    }
    // Radius 3 has 29 grid points in the disk; alias blur 0.1 leaves them almost untouched.
    let k = disk_kernel(3, 0.1);
    assert!((k.at(8, 8) - 1.0 / 29.0).abs() < 1e-6);
    assert!((k.at(8, 11) - 1.0 / 29.0).abs() < 1e-6);
    // (8, 12) and (11, 11) lie outside the disk, and so do all their 3x3 neighbours.
    assert!(k.at(8, 12) < 1e-12 && k.at(11, 11) < 1e-12);
}

#[test]
fn defocus_blur_applies_the_disk_kernel() {
    // A single white pixel: the response is the kernel itself (scaled by 255, truncated).
    let (n, c) = (41u32, 20u32);
    let mut img = flat(n, n, 0);
    img.put_pixel(c, c, Rgb([255, 255, 255]));
    for (level, radius, alias) in [(1u8, 3u32, 0.1), (4, 8, 0.5), (5, 10, 0.5)] {
        let k = disk_kernel(radius, alias);
        let r = k.size() / 2;
        let out = corrupt(&img, Corruption::DefocusBlur, sev(level), 0);
        for y in 0..n as usize {
            for x in 0..n as usize {
                let (dy, dx) = (y as isize - c as isize, x as isize - c as isize);
                let want = if dy.unsigned_abs() <= r && dx.unsigned_abs() <= r {
                    trunc255(f64::from(
                        k.at((dy + r as isize) as usize, (dx + r as isize) as usize),
                    ))
                } else {
                    0
                };
                let got = out.get_pixel(x as u32, y as u32)[1];
                assert!(
                    got.abs_diff(want) <= 1,
                    "sev {level} ({x},{y}): {got} vs {want}"
                );
            }
        }
    }
    // A flat image is scaled by the kernel's sum (reflect-101 borders everywhere): 100 at
    // radius 3, 101.3 at radius 10.
    let img = flat(30, 20, 100);
    for (level, radius, alias) in [(1u8, 3u32, 0.1), (5, 10, 0.5)] {
        let exact = 100.0 * disk_kernel(radius, alias).sum();
        let out = corrupt(&img, Corruption::DefocusBlur, sev(level), 0);
        assert!(
            out.as_raw()
                .iter()
                .all(|&v| (f64::from(v) - exact).abs() < 1.0),
            "sev {level}: want {exact} truncated"
        );
    }
    assert!(
        corrupt(&img, Corruption::DefocusBlur, sev(5), 0)
            .as_raw()
            .iter()
            .all(|&v| v == 101)
    );
}

#[test]
fn motion_kernel_shape_weights_and_offsets() {
    for (radius, sigma, width) in [
        (10.0, 3.0, 21),
        (15.0, 5.0, 31),
        (20.0, 15.0, 41),
        (2.5, 1.0, 7),
    ] {
        for angle in [-45.0, -10.0, 0.0, 30.0, 45.0] {
            let k = motion_kernel(radius, sigma, angle);
            assert_eq!(k.width(), width);
            assert!((k.sum() - 1.0).abs() < 1e-6);
            assert_eq!((k.taps[0].dx, k.taps[0].dy), (0, 0));
            let ratio = f64::from(k.taps[1].weight / k.taps[0].weight);
            assert!((ratio - (-1.0 / (2.0 * sigma * sigma)).exp()).abs() < 1e-6);
            assert!(k.taps.windows(2).all(|t| t[1].weight < t[0].weight));
        }
    }
    let k = motion_kernel(10.0, 3.0, 0.0);
    for (i, t) in k.taps.iter().enumerate() {
        assert_eq!((t.dx, t.dy), (-(i as i64), 0));
    }
    let k = motion_kernel(10.0, 3.0, 90.0);
    for (i, t) in k.taps.iter().enumerate() {
        assert_eq!((t.dx, t.dy), (0, -(i as i64)));
    }
    // 45 degrees: -ceil(i / sqrt(2) - 0.5).
    let k = motion_kernel(10.0, 3.0, 45.0);
    let got: Vec<(i64, i64)> = k.taps[..5].iter().map(|t| (t.dx, t.dy)).collect();
    assert_eq!(got, [(0, 0), (-1, -1), (-1, -1), (-2, -2), (-3, -3)]);
}

#[test]
fn motion_blur_smears_one_sided_within_45_degrees() {
    let (n, c) = (101u32, 50i64);
    let mut img = flat(n, n, 0);
    img.put_pixel(c as u32, c as u32, Rgb([255, 255, 255]));
    for seed in 0..8 {
        let out = corrupt(&img, Corruption::MotionBlur, sev(1), seed);
        let mut total = 0u32;
        for (x, y, p) in out.enumerate_pixels() {
            if p[0] > 0 {
                let (dx, dy) = (i64::from(x) - c, i64::from(y) - c);
                // Output(x) gathers input(x - dx_i): the bright pixel appears at centre + offset.
                assert!(
                    dx <= 0 && dy.abs() <= -dx + 1,
                    "seed {seed}: lit at ({dx},{dy})"
                );
                total += u32::from(p[0]);
            }
        }
        // All the energy stays (up to truncation of 21 taps).
        assert!((234..=255).contains(&total), "seed {seed}: total {total}");
    }
    // Constant images stay constant (weights sum to 1, edges replicate).
    let img = flat(64, 48, 90);
    let out = corrupt(&img, Corruption::MotionBlur, sev(5), 1);
    assert!(out.as_raw().iter().all(|&v| v == 90));
}

// ---------------------------------------------------------------- zoom, fog, elastic, jpeg

#[test]
fn zoom_factors_follow_numpy_arange() {
    let counts: Vec<usize> = Severity::ALL
        .iter()
        .map(|&s| zoom_factors(s).len())
        .collect();
    // np.arange(1, 1.11, 0.01) has 12 values (1.11 included by rounding), and so on.
    assert_eq!(counts, [12, 16, 11, 13, 11]);
    let last: Vec<f64> = Severity::ALL
        .iter()
        .map(|&s| *zoom_factors(s).last().unwrap())
        .collect();
    for (got, want) in last.iter().zip([1.11, 1.15, 1.20, 1.24, 1.30]) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
    assert_eq!(numpy_arange(0.0, 1.0, 0.25), [0.0, 0.25, 0.5, 0.75]);
    assert!(numpy_arange(1.0, 0.0, 0.1).is_empty());
}

#[test]
fn zoom_blur_of_a_constant_image_is_constant() {
    for (w, h) in [(64, 48), (37, 23), (5, 3)] {
        let img = flat(w, h, 77);
        for s in Severity::ALL {
            let out = corrupt(&img, Corruption::ZoomBlur, s, 0);
            assert!(out.as_raw().iter().all(|&v| v == 77), "{w}x{h} sev {s}");
        }
    }
    // The centre is a fixed point of every zoom; the corners move most.
    let img = textured(129, 97);
    let out = corrupt(&img, Corruption::ZoomBlur, sev(3), 0);
    // Red is a horizontal ramp: zooming about the centre keeps the centre value, and pulls the
    // borders' values towards it.
    let red = |im: &RgbImage, x: u32, y: u32| i32::from(im.get_pixel(x, y)[0]);
    assert!((red(&img, 64, 48) - red(&out, 64, 48)).abs() <= 1);
    assert!(red(&out, 0, 48) - red(&img, 0, 48) > 3);
    assert!(red(&img, 128, 48) - red(&out, 128, 48) > 3);
}

#[test]
fn fog_stays_in_the_reference_range_and_is_low_frequency() {
    let (n, v) = (256u32, 128u8);
    let m = f64::from(v) / 255.0;
    let img = flat(n, n, v);
    for (level, s) in [(1u8, 1.5), (3, 2.5), (5, 3.0)] {
        let out = corrupt(&img, Corruption::Fog, sev(level), 5);
        // Output = M (M + s p) / (M + s) with p min-max normalised over the whole map (here the
        // map is exactly the image): from M^2 / (M + s) up to M.
        let lo = trunc255(m * m / (m + s));
        let (min, max) = (
            *out.as_raw().iter().min().unwrap(),
            *out.as_raw().iter().max().unwrap(),
        );
        assert!(min.abs_diff(lo) <= 1, "sev {level}: min {min} want {lo}");
        assert!(max.abs_diff(v) <= 1, "sev {level}: max {max} want {v}");
        // Same on every channel.
        assert!(out.pixels().all(|p| p[0] == p[1] && p[1] == p[2]));
        // Most of the variance survives averaging over 16x16 blocks.
        let px = |x: u32, y: u32| f64::from(out.get_pixel(x, y)[0]);
        let (_, std) = mean_std((0..n * n).map(|i| px(i % n, i / n)));
        let blocks = (0..(n / 16) * (n / 16)).map(|b| {
            let (bx, by) = (b % (n / 16) * 16, b / (n / 16) * 16);
            (0..256).map(|i| px(bx + i % 16, by + i / 16)).sum::<f64>() / 256.0
        });
        let (_, block_std) = mean_std(blocks);
        let share = (block_std / std).powi(2);
        assert!(
            share > 0.7,
            "sev {level}: block-mean variance share {share}"
        );
    }
}

#[test]
fn plasma_fractal_is_normalised_and_smooth() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let map = plasma_fractal(64, 2.0, &mut rng);
    assert_eq!(map.len(), 64 * 64);
    let min = map.iter().copied().fold(f64::INFINITY, f64::min);
    let max = map.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!((min, max), (0.0, 1.0));
    // Neighbours differ far less than random pairs would (about 1/3 for uniform values),
    // including across the wrap-around (torus).
    let step: f64 = (0..64 * 64)
        .map(|i| (map[i] - map[(i / 64) * 64 + (i % 64 + 1) % 64]).abs())
        .sum::<f64>()
        / 4096.0;
    assert!(step < 0.08, "mean neighbour step {step}");
}

#[test]
fn elastic_with_zero_alpha_is_the_identity() {
    let img = textured(128, 96);
    let mut p = ElasticParams::reference(sev(5), 96, 128);
    assert_eq!(p.alpha, 30.0);
    assert!((p.sigma_rows - 0.96).abs() < 1e-12 && (p.sigma_cols - 1.28).abs() < 1e-12);
    assert!((p.amplitude - 0.48).abs() < 1e-12);
    p.alpha = 0.0;
    assert_eq!(elastic_with_params(&img, &p, 9), img);
    p.alpha = 30.0;
    let moved = elastic_with_params(&img, &p, 9);
    assert_eq!(
        moved,
        corrupt(&img, Corruption::ElasticTransform, sev(5), 9)
    );
    assert!(mean_abs_diff(&moved, &img) > 1.0);
    // A flat image cannot change (bilinear weights sum to 1, reflect border).
    let f = flat(40, 30, 200);
    assert_eq!(corrupt(&f, Corruption::ElasticTransform, sev(5), 2), f);
}

#[test]
fn jpeg_at_quality_7_loses_more_than_at_25() {
    let img = textured(128, 96);
    let q25 = jpeg_with_quality(&img, 25);
    let q7 = jpeg_with_quality(&img, 7);
    assert_eq!(q7.dimensions(), img.dimensions());
    let (d25, d7) = (mean_abs_diff(&img, &q25), mean_abs_diff(&img, &q7));
    assert!(d25 > 0.5 && d7 > d25 * 1.2, "q25 {d25}, q7 {d7}");
    assert_eq!(corrupt(&img, Corruption::JpegCompression, sev(1), 0), q25);
    assert_eq!(corrupt(&img, Corruption::JpegCompression, sev(5), 0), q7);
}

// ---------------------------------------------------------------- protocol-wide properties

/// Mean absolute change per severity, averaged over `seeds`.
fn change_by_severity(img: &RgbImage, c: Corruption, seeds: std::ops::Range<u64>) -> Vec<f64> {
    let n = (seeds.end - seeds.start) as f64;
    Severity::ALL
        .iter()
        .map(|&s| {
            seeds
                .clone()
                .map(|seed| mean_abs_diff(img, &corrupt(img, c, s, seed)))
                .sum::<f64>()
                / n
        })
        .collect()
}

#[test]
fn every_corruption_grows_strictly_with_severity() {
    let img = textured(128, 96);
    for &c in Corruption::VARIANTS {
        if c == Corruption::Fog {
            continue;
        }
        let d = change_by_severity(&img, c, 42..43);
        assert!(d[0] > 0.0, "{c}: severity 1 changes nothing");
        assert!(d.windows(2).all(|p| p[1] > p[0]), "{c}: {d:?}");
    }
}

/// Fog's severities 3 and 4 share the strength s = 2.5 and differ only in the plasma's roughness
/// (decay 1.7 vs 1.5), so for one draw severity 4 can change the image less than severity 3
/// (per seed the 3 -> 4 gap is about 0.3 +- 1.7 levels here). The protocol is monotone in
/// expectation, which is what this checks.
#[test]
fn fog_grows_strictly_with_severity_on_average() {
    let img = textured(128, 96);
    let d = change_by_severity(&img, Corruption::Fog, 0..400);
    assert!(d.windows(2).all(|p| p[1] > p[0]), "fog: {d:?}");
    // And a single draw is not always monotone: this is the protocol, not noise in the port.
    let single_draws_monotone = (0..40).all(|seed| {
        change_by_severity(&img, Corruption::Fog, seed..seed + 1)
            .windows(2)
            .all(|p| p[1] > p[0])
    });
    assert!(!single_draws_monotone);
}

#[test]
fn seeds_are_reproducible_and_matter_only_for_random_corruptions() {
    let img = textured(96, 64);
    for &c in Corruption::VARIANTS {
        for s in [sev(1), sev(4)] {
            let a = corrupt(&img, c, s, 1);
            assert_eq!(a, corrupt(&img, c, s, 1), "{c} sev {s}: not reproducible");
            let b = corrupt(&img, c, s, 2);
            if c.is_random() {
                assert_ne!(a, b, "{c} sev {s}: seed ignored");
            } else {
                assert_eq!(a, b, "{c} sev {s}: depends on the seed");
            }
        }
    }
}

#[test]
fn degenerate_sizes_do_not_panic() {
    let sizes = [
        (1, 1),
        (1, 50),
        (50, 1),
        (2, 2),
        (3, 1),
        (1, 17),
        (0, 0),
        (0, 4),
        (4, 0),
    ];
    for (w, h) in sizes {
        let img = RgbImage::from_fn(w, h, |x, y| Rgb([(x * 40) as u8, (y * 5) as u8, 200]));
        for &c in Corruption::VARIANTS {
            for s in Severity::ALL {
                let out = corrupt(&img, c, s, 3);
                assert_eq!(out.dimensions(), (w, h), "{c} sev {s} on {w}x{h}");
            }
        }
    }
}
