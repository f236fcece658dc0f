//! Model inputs and outputs: normalisation, frame stacking (frames resized by
//! `esd_image::resize_bilinear`),
//! and the mapping of predictions back to image pixels.

use esd_image::resize_bilinear;
use image::RgbImage;

use super::card::Normalization;
use esd_core::annotation::PointPx;

/// Writes `image` as three normalised planes (R, G, B) into `out` (`3 · W · H` values).
pub fn normalize_into(image: &RgbImage, norm: &Normalization, out: &mut [f32]) {
    let plane = (image.width() * image.height()) as usize;
    assert_eq!(
        out.len(),
        3 * plane,
        "output holds three planes of the image"
    );
    let (r, rest) = out.split_at_mut(plane);
    let (g, b) = rest.split_at_mut(plane);
    let k: [f32; 3] = std::array::from_fn(|c| norm.scale / norm.std[c]);
    let o: [f32; 3] = std::array::from_fn(|c| norm.mean[c] / norm.std[c]);
    for (i, px) in image.pixels().enumerate() {
        r[i] = f32::from(px.0[0]) * k[0] - o[0];
        g[i] = f32::from(px.0[1]) * k[1] - o[1];
        b[i] = f32::from(px.0[2]) * k[2] - o[2];
    }
}

/// The `[1, 3·N, H, W]` input of `frames` already at the model's size (oldest first).
pub fn planes_of<'a>(
    frames: impl ExactSizeIterator<Item = &'a RgbImage>,
    width: u32,
    height: u32,
    norm: &Normalization,
) -> Vec<f32> {
    let plane = 3 * (width * height) as usize;
    let mut out = vec![0.0; plane * frames.len()];
    for (frame, chunk) in frames.zip(out.chunks_mut(plane)) {
        normalize_into(frame, norm, chunk);
    }
    out
}

/// A `[1, 3·N, H, W]` input from `frames` (oldest first), each resized to `width` x `height`.
pub fn stacked_input(
    frames: &[&RgbImage],
    width: u32,
    height: u32,
    norm: &Normalization,
) -> Vec<f32> {
    let resized: Vec<RgbImage> = frames
        .iter()
        .map(|f| resize_bilinear(f, width, height))
        .collect();
    planes_of(resized.iter(), width, height, norm)
}

/// Points in model-input pixels (`model_w` x `model_h`) mapped to an `image_w` x `image_h` frame.
pub fn to_image_px(
    points: &[PointPx],
    model_w: u32,
    model_h: u32,
    image_w: u32,
    image_h: u32,
) -> Vec<PointPx> {
    let sx = f64::from(image_w) / f64::from(model_w);
    let sy = f64::from(image_h) / f64::from(model_h);
    points.iter().map(|p| [p[0] * sx, p[1] * sy]).collect()
}
