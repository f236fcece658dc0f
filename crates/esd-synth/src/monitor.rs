//! The lens's image framed as an endoscopy monitor shows it (`synth --monitor`): a circular or
//! rounded-rectangle field of view at the right, black around it, and in the black bar at its
//! left a patient's name, ID, birth date and the exam's date and time burned in at places drawn
//! from the seed, in block glyphs (bright pixels in the bar: what de-identification must remove).
//! Also the frames from outside the body (`synth --out-of-body`): a grey room with skin-coloured
//! blobs (faces) instead of tissue.

use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use esd_recording::deid::fov::FieldOfView;

use crate::error::{Error, Result};

/// The field of view's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MonitorShape {
    Circle,
    RoundedRect,
}

/// Glyphs of 3x5 cells, one row a byte (bit 2: the left cell).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '-' => [0, 0, 7, 0, 0],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        '.' => [0, 0, 0, 0, 2],
        _ => [0; 5],
    }
}

/// One line of burned-in text.
#[derive(Debug, Clone)]
struct TextLine {
    x_px: u32,
    y_px: u32,
    text: String,
    colour: [u8; 3],
}

/// How a monitor frames every frame of one recording.
#[derive(Debug, Clone)]
pub struct Monitor {
    pub fov: FieldOfView,
    /// Pixels a glyph cell is wide and high.
    cell_px: u32,
    lines: Vec<TextLine>,
}

/// Pixels kept black between the text and the field of view.
const GAP_CELLS: u32 = 6;

impl Monitor {
    /// The monitor of a `width` x `height` recording: the field of view `0.92 height` across,
    /// `0.04 height` from the top, bottom and right; the text in the bar left of it.
    pub fn new(shape: MonitorShape, width: u32, height: u32, seed: u64) -> Result<Monitor> {
        let (w, h) = (f64::from(width), f64::from(height));
        let side = 0.92 * h;
        let (right, top) = (w - 0.04 * h, 0.04 * h);
        let fov = match shape {
            MonitorShape::Circle => FieldOfView::Circle {
                cx_px: right - side / 2.0,
                cy_px: h / 2.0,
                radius_px: side / 2.0,
            },
            MonitorShape::RoundedRect => FieldOfView::RoundedRect {
                left_px: right - side,
                top_px: top,
                right_px: right,
                bottom_px: top + side,
                corner_radius_px: 0.12 * h,
            },
        };
        let cell_px = (height / 256).max(1);
        let advance = 4 * cell_px;
        let margin = 2 * cell_px;
        let bar_px = (right - side) as u32;
        let room = bar_px.saturating_sub(margin + GAP_CELLS * cell_px);
        let max_chars = (room / advance) as usize;
        if max_chars < 8 {
            return Err(Error::invalid(format!(
                "--monitor: a {width}x{height} frame leaves a bar of {bar_px} px left of the field \
                 of view, too narrow for text (8 characters of {advance} px); use a wider frame"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x006d_6f6e_6974_6f72);
        let pick =
            |rng: &mut ChaCha8Rng, from: &[&'static str]| from[rng.random_range(0..from.len())];
        let family = pick(
            &mut rng,
            &["DOE", "SMITH", "TANAKA", "MULLER", "ROSSI", "NOVAK"],
        );
        let given = pick(
            &mut rng,
            &["JANE", "JOHN", "KEIKO", "ANNA", "MARCO", "PETRA"],
        );
        let texts = [
            format!("{family} {given}"),
            format!("ID {:07}", rng.random_range(0..10_000_000u32)),
            format!(
                "DOB {}-{:02}-{:02}",
                rng.random_range(1930..2006u32),
                rng.random_range(1..13u32),
                rng.random_range(1..29u32)
            ),
            format!(
                "2025-{:02}-{:02}",
                rng.random_range(1..13u32),
                rng.random_range(1..29u32)
            ),
            format!(
                "{:02}:{:02}:{:02}",
                rng.random_range(0..24u32),
                rng.random_range(0..60u32),
                rng.random_range(0..60u32)
            ),
        ];
        // Rows of the bar, each line in a different one, at a random place along it.
        let line_px = 7 * cell_px;
        let slots = ((height - 2 * margin) / line_px) as usize;
        let mut free: Vec<usize> = (0..slots).collect();
        let mut lines = Vec::new();
        for (i, text) in texts.into_iter().enumerate() {
            if free.is_empty() {
                break;
            }
            let slot = free.remove(rng.random_range(0..free.len()));
            let text: String = text.chars().take(max_chars).collect();
            let text_px = text.chars().count() as u32 * advance;
            let x_px = margin + rng.random_range(0..=room - text_px.min(room));
            let colour = if i % 2 == 0 {
                [235, 235, 235]
            } else {
                [230, 220, 90]
            };
            lines.push(TextLine {
                x_px,
                y_px: margin + slot as u32 * line_px,
                text,
                colour,
            });
        }
        Ok(Monitor {
            fov,
            cell_px,
            lines,
        })
    }

    /// The lens's image in `image` framed: black outside the field of view (its edge
    /// anti-aliased over a pixel), the text drawn in the bar.
    pub fn frame(&self, image: &mut RgbImage) {
        black_outside(&self.fov, image);
        let c = self.cell_px;
        for line in &self.lines {
            for (k, ch) in line.text.chars().enumerate() {
                let x0 = line.x_px + k as u32 * 4 * c;
                for (row, bits) in glyph(ch).iter().enumerate() {
                    for col in 0..3u32 {
                        if bits & (4 >> col) == 0 {
                            continue;
                        }
                        for dy in 0..c {
                            for dx in 0..c {
                                let (x, y) = (x0 + col * c + dx, line.y_px + row as u32 * c + dy);
                                if x < image.width() && y < image.height() {
                                    image.put_pixel(x, y, image::Rgb(line.colour));
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Scales every pixel of `image` by how much of it lies inside `fov` (1 inside, 0 a pixel out).
fn black_outside(fov: &FieldOfView, image: &mut RgbImage) {
    for (x, y, px) in image.enumerate_pixels_mut() {
        let outside = fov.outside_px(f64::from(x) + 0.5, f64::from(y) + 0.5);
        let weight = (0.5 - outside).clamp(0.0, 1.0);
        if weight < 1.0 {
            for c in &mut px.0 {
                *c = (f64::from(*c) * weight).round() as u8;
            }
        }
    }
}

/// A frame from outside the body at `t_s`: a grey room (walls lighter above, a darker floor,
/// grey equipment) with three skin-coloured blobs (faces) drifting slowly, seen through the
/// lens's rounded-rectangle edge (as the tissue frames are).
pub fn room(image: &mut RgbImage, seed: u64, t_s: f64) {
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x726f_6f6d);
    let faces: Vec<([f64; 2], [f64; 2], [f64; 3])> = (0..3)
        .map(|_| {
            let centre = [
                rng.random_range(0.2..0.8) * w,
                rng.random_range(0.25..0.7) * h,
            ];
            let radii = [
                rng.random_range(0.06..0.09) * w,
                rng.random_range(0.09..0.12) * h,
            ];
            let skin = [
                rng.random_range(200.0..235.0),
                rng.random_range(150.0..180.0),
                rng.random_range(120.0..150.0),
            ];
            (centre, radii, skin)
        })
        .collect();
    let equipment = [
        [0.05 * w, 0.55 * h, 0.3 * w, 0.95 * h],
        [0.7 * w, 0.4 * h, 0.95 * w, 0.9 * h],
    ];
    for (x, y, px) in image.enumerate_pixels_mut() {
        let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
        let mut v = if fy < 0.75 * h {
            165.0 - 30.0 * fy / h
        } else {
            110.0
        };
        if equipment
            .iter()
            .any(|[l, t, r, b]| (*l..*r).contains(&fx) && (*t..*b).contains(&fy))
        {
            v = 85.0;
        }
        let mut colour = [v, v, v + 3.0];
        for (i, (centre, radii, skin)) in faces.iter().enumerate() {
            let drift = 0.03 * w * (0.4 * t_s + i as f64).sin();
            let (dx, dy) = (
                (fx - centre[0] - drift) / radii[0],
                (fy - centre[1]) / radii[1],
            );
            let d2 = dx * dx + dy * dy;
            if d2 <= 1.0 {
                let shade = 1.0 - 0.25 * d2;
                colour = [skin[0] * shade, skin[1] * shade, skin[2] * shade];
            }
        }
        px.0 = colour.map(|c| c.clamp(0.0, 255.0) as u8);
    }
    black_outside(
        &FieldOfView::RoundedRect {
            left_px: 0.0,
            top_px: 0.0,
            right_px: w,
            bottom_px: h,
            corner_radius_px: 0.2 * h,
        },
        image,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_is_bright_in_the_bar_and_clear_of_the_field_of_view() {
        // The bug: text drawn over the field of view (de-identification would cut tissue), or no
        // text at all (nothing for the tests to find).
        for shape in [MonitorShape::Circle, MonitorShape::RoundedRect] {
            let monitor = Monitor::new(shape, 320, 256, 3).unwrap();
            let mut image = RgbImage::from_pixel(320, 256, image::Rgb([200, 100, 90]));
            monitor.frame(&mut image);
            let mut text_px = 0;
            for (x, y, px) in image.enumerate_pixels() {
                let outside = monitor
                    .fov
                    .outside_px(f64::from(x) + 0.5, f64::from(y) + 0.5);
                if outside > 1.0 && px.0 != [0, 0, 0] {
                    text_px += 1;
                    assert!(outside >= GAP_CELLS as f64 - 1.0, "text at ({x}, {y})");
                }
                if outside < -1.0 {
                    assert_eq!(px.0, [200, 100, 90], "({x}, {y}) inside");
                }
            }
            assert!(text_px > 200, "{text_px} text pixels");
        }
        assert!(Monitor::new(MonitorShape::Circle, 128, 128, 1).is_err());
    }
}
