//! Frames decoded for the models: a JPEG at the smallest DCT scale (1/8, 1/4, 1/2 or 1, through
//! `jpeg-decoder`'s reduced IDCTs) whose both sides still cover the largest model input; other
//! images in full.

use image::RgbImage;
use jpeg_decoder::{Decoder, PixelFormat};

use super::messages::{ImageMsg, ImagePayload, PixelError};

/// The DCT scales tried, smallest first.
const SCALE_DENOMINATORS: [usize; 4] = [8, 4, 2, 1];

/// The smallest `1/d` of `width` x `height` (rounded up, as libjpeg does) whose both sides are at
/// least `min_width` x `min_height`; `1` when none is smaller than the full size.
pub fn scale_denominator(width: usize, height: usize, min_width: u32, min_height: u32) -> usize {
    let fits = |d: usize| {
        width.div_ceil(d) >= min_width as usize && height.div_ceil(d) >= min_height as usize
    };
    SCALE_DENOMINATORS
        .into_iter()
        .find(|&d| fits(d))
        .unwrap_or(1)
}

/// `image` decoded with both sides at least `min_width` x `min_height` where that is cheaper than
/// the full frame (a JPEG, scaled while decoding), else in full ([`ImageMsg::to_rgb`]). A JPEG the
/// scaled decoder refuses is decoded in full, so its error (or its pixels) are the usual ones.
pub fn decode_at_least(
    image: &ImageMsg,
    min_width: u32,
    min_height: u32,
) -> Result<RgbImage, PixelError> {
    if let ImagePayload::Compressed { data, .. } = &image.payload
        && data.starts_with(&[0xFF, 0xD8, 0xFF])
        && let Some(rgb) = decode_jpeg_scaled(data, min_width, min_height)
    {
        return Ok(rgb);
    }
    image.to_rgb()
}

/// A JPEG decoded at the smallest scale covering `min_width` x `min_height`; `None` when it is
/// not a colour or grey JPEG this decoder reads (CMYK, 16-bit, broken).
fn decode_jpeg_scaled(data: &[u8], min_width: u32, min_height: u32) -> Option<RgbImage> {
    let mut decoder = Decoder::new(data);
    decoder.read_info().ok()?;
    let info = decoder.info()?;
    let (width, height) = (usize::from(info.width), usize::from(info.height));
    let d = scale_denominator(width, height, min_width, min_height);
    // `scale` takes the first scale meeting either side: ask for this scale's size exactly, and
    // check both sides (rounding could pick a smaller one).
    let wanted = (
        u16::try_from(width.div_ceil(d)).ok()?,
        u16::try_from(height.div_ceil(d)).ok()?,
    );
    let (mut w, mut h) = decoder.scale(wanted.0, wanted.1).ok()?;
    if u32::from(w) < min_width.min(u32::from(info.width))
        || u32::from(h) < min_height.min(u32::from(info.height))
    {
        (w, h) = decoder.scale(info.width, info.height).ok()?;
    }
    let pixels = decoder.decode().ok()?;
    let rgb = match decoder.info()?.pixel_format {
        PixelFormat::RGB24 => pixels,
        PixelFormat::L8 => pixels.iter().flat_map(|&l| [l, l, l]).collect(),
        PixelFormat::L16 | PixelFormat::CMYK32 => return None,
    };
    RgbImage::from_raw(u32::from(w), u32::from(h), rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_covers_both_sides() {
        // 1300x1024 for 224x224 and 128x128 inputs: 1/4 (325x256); 1/8 (163x128) is too short.
        assert_eq!(scale_denominator(1300, 1024, 224, 224), 4);
        // A wide frame: the height decides (a scale meeting the width alone would be 1/8).
        assert_eq!(scale_denominator(2600, 520, 224, 224), 2);
        // The demo's 650x512: 1/2 (325x256).
        assert_eq!(scale_denominator(650, 512, 224, 224), 2);
        // RCMNet at 532: 1300x1024 at 1/2 is 650x512, short of 532: full size.
        assert_eq!(scale_denominator(1300, 1024, 532, 532), 1);
        // Rounded up as libjpeg does: 900/8 = 112.5 → 113.
        assert_eq!(scale_denominator(900, 900, 113, 113), 8);
        // Smaller than the input: full size.
        assert_eq!(scale_denominator(100, 100, 224, 224), 1);
    }

    fn jpeg_of(width: u16, height: u16) -> ImageMsg {
        // A smooth scene, encoded by `jpeg-encoder` at quality 90.
        let mut rgb = Vec::with_capacity(3 * usize::from(width) * usize::from(height));
        for y in 0..height {
            for x in 0..width {
                let (fx, fy) = (
                    f32::from(x) / f32::from(width),
                    f32::from(y) / f32::from(height),
                );
                rgb.extend([
                    (255.0 * fx) as u8,
                    (255.0 * fy) as u8,
                    (128.0 + 100.0 * (6.0 * fx).sin() * (4.0 * fy).cos()) as u8,
                ]);
            }
        }
        let mut data = Vec::new();
        jpeg_encoder::Encoder::new(&mut data, 90)
            .encode(&rgb, width, height, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        ImageMsg {
            stamp_ns: 0,
            frame_id: String::new(),
            payload: ImagePayload::Compressed {
                format: "jpeg".into(),
                data,
            },
        }
    }

    /// Catches a scaled decode of the wrong size (a scale meeting one side only) or of the wrong
    /// pixels (channels swapped, rows misaligned): it must look like the full decode shrunk.
    #[test]
    fn a_jpeg_is_decoded_at_a_quarter_like_the_full_frame_shrunk() {
        let msg = jpeg_of(1300, 1024);
        let scaled = decode_at_least(&msg, 224, 224).unwrap();
        assert_eq!(scaled.dimensions(), (325, 256));
        let full = msg.to_rgb().unwrap();
        let shrunk = crate::model::preprocess::resize_bilinear(&full, 325, 256);
        let diffs: Vec<i32> = scaled
            .as_raw()
            .iter()
            .zip(shrunk.as_raw())
            .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
            .collect();
        let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
        assert!(mean < 1.5, "mean difference {mean} levels");
        // Tall enough for a 532 input: full size, the same pixels as the full decode's size.
        assert_eq!(
            decode_at_least(&msg, 532, 532).unwrap().dimensions(),
            (1300, 1024)
        );
    }

    /// Catches bad data made into a panic or a silent empty frame: it is the usual decode error.
    #[test]
    fn a_broken_jpeg_is_the_usual_error() {
        let mut msg = jpeg_of(64, 64);
        if let ImagePayload::Compressed { data, .. } = &mut msg.payload {
            data.truncate(20);
        }
        let err = decode_at_least(&msg, 32, 32).unwrap_err();
        assert!(matches!(err, PixelError::Compressed { .. }), "{err}");
    }
}
