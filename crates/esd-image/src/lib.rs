//! esd-image: the image utilities shared by every stage — the bilinear resize the models and the
//! logged frames use (`fast_image_resize`), and a frame re-encoded as JPEG. A crate of its own
//! because `fast_image_resize`'s SIMD kernels, instantiated here, were 85% of esd-core's build
//! (docs/design.md#crates).

use fast_image_resize::images::{TypedImage, TypedImageRef};
use fast_image_resize::{FilterType, ResizeAlg, ResizeOptions, Resizer, pixels::U8x3};
use image::RgbImage;

/// `image` resized to `width` x `height` with a bilinear (triangle) convolution, as PIL's
/// `Image.resize(..., BILINEAR)` does.
pub fn resize_bilinear(image: &RgbImage, width: u32, height: u32) -> RgbImage {
    if image.dimensions() == (width, height) {
        return image.clone();
    }
    // `resize_typed` with the one pixel type we resize: `Resizer::resize` matches the pixel type at
    // run time and so instantiates the kernels of all 13 of them here (docs/design.md#crates).
    let src = TypedImageRef::<U8x3>::from_buffer(image.width(), image.height(), image.as_raw())
        .expect("an RgbImage holds width x height RGB pixels");
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    let mut dst = TypedImage::<U8x3>::from_buffer(width, height, &mut pixels)
        .expect("the buffer has width x height RGB pixels");
    let options = ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Bilinear));
    Resizer::new()
        .resize_typed(&src, &mut dst, &options)
        .expect("RGB to RGB with non-zero sizes always resizes");
    RgbImage::from_raw(width, height, pixels).expect("the buffer has width x height pixels")
}

/// Why a frame could not be encoded: a bug (the encoder takes any RGB frame up to 65535 pixels a
/// side), which the crates above classify as internal.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("encoding logged frame: {0}")]
    Jpeg(String),
}

/// A JPEG of a frame at `size_px` (scaled, or corrupted), drawn at the frame's size.
#[derive(Debug, Clone, PartialEq)]
pub struct Jpeg {
    pub bytes: Vec<u8>,
    pub size_px: [u32; 2],
}

impl Jpeg {
    /// `rgb` scaled by `scale` and encoded as JPEG (quality 90).
    pub fn encode(rgb: &RgbImage, scale: f32) -> Result<Jpeg, Error> {
        let w = ((rgb.width() as f32) * scale).round().clamp(1.0, 65535.0) as u32;
        let h = ((rgb.height() as f32) * scale).round().clamp(1.0, 65535.0) as u32;
        let scaled;
        let pixels = if (w, h) == rgb.dimensions() {
            rgb
        } else {
            scaled = resize_bilinear(rgb, w, h);
            &scaled
        };
        let mut bytes = Vec::new();
        jpeg_encoder::Encoder::new(&mut bytes, 90)
            .encode(
                pixels.as_raw(),
                w as u16,
                h as u16,
                jpeg_encoder::ColorType::Rgb,
            )
            .map_err(|err| Error::Jpeg(err.to_string()))?;
        Ok(Jpeg {
            bytes,
            size_px: [w, h],
        })
    }
}
