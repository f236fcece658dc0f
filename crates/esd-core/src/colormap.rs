//! Confidence maps as overlays: the JET colormap of the paper's figures with alpha from the
//! confidence (Rerun's `Image` has no colormap of its own), stored as an indexed PNG — one byte
//! per pixel, the level of the map, and a palette of 256 JET colours with their alpha.

use crate::error::{Error, Result};

/// JET at `v` in [0, 1] (blue → cyan → yellow → red).
pub fn jet(v: f32) -> [u8; 3] {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let c = |x: f32| ((1.5 - x.abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(4.0 * v - 3.0), c(4.0 * v - 2.0), c(4.0 * v - 1.0)]
}

/// The overlay's colour of each level 0..=255: JET, alpha rising with the confidence
/// (`min(1, 1.6·c)`: zero is transparent, so the frame shows through outside the margin).
pub fn palette_rgba() -> [[u8; 4]; 256] {
    std::array::from_fn(|i| {
        let [r, g, b] = jet(i as f32 / 255.0);
        [r, g, b, (i as f32 * 1.6).min(255.0).round() as u8]
    })
}

/// The level 0..=255 of each value of a map on 0..`scale` (negatives clamped to 0 for display,
/// NaN shown as 0).
pub fn levels(values: &[f32], scale: f32) -> Vec<u8> {
    let k = 255.0 / scale;
    values
        .iter()
        .map(|v| {
            if v.is_nan() {
                0
            } else {
                (v * k).clamp(0.0, 255.0).round() as u8
            }
        })
        .collect()
}

/// The overlay of a map (`values` on 0..`scale`, row-major at `size_px`) as an indexed PNG: its
/// decoded RGBA is [`palette_rgba`] of [`levels`], pixel for pixel.
pub fn overlay_png(values: &[f32], scale: f32, size_px: [u32; 2]) -> Result<Vec<u8>> {
    let err = |e: png::EncodingError| Error::Encode {
        what: "confidence overlay".into(),
        message: e.to_string(),
    };
    let palette = palette_rgba();
    let rgb: Vec<u8> = palette.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
    let alpha: Vec<u8> = palette.iter().map(|p| p[3]).collect();
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, size_px[0], size_px[1]);
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(rgb);
    encoder.set_trns(alpha);
    // zlib level 3 on rows filtered `Up` (a map's rows repeat the row above), not `High` (level 9,
    // adaptive filters): the sink's time per frame at 1300x1024 fell from ~4.3 to ~1.6 ms for
    // about the same bytes (check_overlays.py's fixture: predicted 8.9-9.4 KB -> 9.3-9.7, ground
    // truth 1.7 -> 1.6 KB). fdeflate's Fast made a flat map 10x larger (benches/README.md).
    encoder.set_deflate_compression(png::DeflateCompression::Level(3));
    encoder.set_filter(png::Filter::Up);
    let mut writer = encoder.write_header().map_err(err)?;
    writer
        .write_image_data(&levels(values, scale))
        .map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_runs_blue_to_red_and_alpha_follows_confidence() {
        assert_eq!(jet(0.0), [0, 0, 128]);
        assert_eq!(jet(0.5), [128, 255, 128]);
        assert_eq!(jet(1.0), [128, 0, 0]);
        let levels = levels(&[-10.0, 0.0, 127.5, 255.0, 999.0, f32::NAN], 255.0);
        assert_eq!(levels, [0, 0, 128, 255, 255, 0]);
        let palette = palette_rgba();
        let alpha: Vec<u8> = levels.iter().map(|&l| palette[l as usize][3]).collect();
        assert_eq!(alpha, [0, 0, 205, 255, 255, 0]);
        assert_eq!(&palette[255][..3], &jet(1.0));
    }

    #[test]
    fn the_png_decodes_to_the_palette_of_the_levels_in_a_few_kb() {
        // The bug: a palette or transparency chunk lost or shifted (the overlay drawn in the
        // wrong colours, or opaque where the map is 0), or rows written at the wrong width.
        let (w, h) = (224u32, 200u32);
        let values: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if x < 40 {
                    0.0
                } else {
                    ((x + 3 * y) % 300) as f32 * 0.9
                }
            })
            .collect();
        let bytes = overlay_png(&values, 255.0, [w, h]).unwrap();
        let mut decoder = png::Decoder::new(std::io::Cursor::new(&bytes));
        decoder.set_transformations(png::Transformations::EXPAND);
        let mut reader = decoder.read_info().unwrap();
        let mut rgba = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut rgba).unwrap();
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgba);
        let palette = palette_rgba();
        let want: Vec<u8> = levels(&values, 255.0)
            .iter()
            .flat_map(|&l| palette[l as usize])
            .collect();
        assert_eq!(rgba, want);
        assert_eq!(rgba[3], 0, "transparent where the map is 0");
        assert!(bytes.len() < 20_000, "{} bytes", bytes.len());
    }
}
