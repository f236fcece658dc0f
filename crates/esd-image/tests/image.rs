//! Tests of esd-image: the bilinear resize and the JPEG of a logged frame.

use esd_image::{Jpeg, resize_bilinear};
use image::{Rgb, RgbImage};

/// Catches a resize that shifts colours (a flat image must stay flat) or that samples instead of
/// averaging on a downscale (a 2x2 checker to 1x1 must be its mean).
#[test]
fn bilinear_resize_keeps_flat_images_and_averages_on_downscale() {
    let flat = RgbImage::from_pixel(37, 23, Rgb([10, 200, 77]));
    assert!(
        resize_bilinear(&flat, 16, 9)
            .pixels()
            .all(|p| p.0 == [10, 200, 77])
    );
    // A 2x2 checker down to 1x1 is the mean.
    let checker = RgbImage::from_fn(2, 2, |x, y| {
        if (x + y) % 2 == 0 {
            Rgb([0, 0, 0])
        } else {
            Rgb([200, 100, 50])
        }
    });
    let one = resize_bilinear(&checker, 1, 1);
    assert_eq!(one.get_pixel(0, 0).0, [100, 50, 25]);
}

/// Catches a logged frame whose JPEG is not at the scaled size it claims (`size_px`), or that
/// does not decode: the viewer draws it at the frame's size from `size_px`.
#[test]
fn a_scaled_jpeg_decodes_at_its_stated_size() {
    let frame = RgbImage::from_fn(64, 48, |x, y| Rgb([(x * 4) as u8, (y * 5) as u8, 90]));
    let jpeg = Jpeg::encode(&frame, 0.5).unwrap();
    assert_eq!(jpeg.size_px, [32, 24]);
    let decoded = image::load_from_memory_with_format(&jpeg.bytes, image::ImageFormat::Jpeg)
        .unwrap()
        .to_rgb8();
    assert_eq!(decoded.dimensions(), (32, 24));
    // Scale 1 keeps the frame's size.
    assert_eq!(Jpeg::encode(&frame, 1.0).unwrap().size_px, [64, 48]);
}
