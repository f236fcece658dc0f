//! Confidence maps as RGBA overlays: the JET colormap of the paper's figures, alpha from the
//! confidence (Rerun's `Image` has no colormap of its own).

/// JET at `v` in [0, 1] (blue → cyan → yellow → red).
pub fn jet(v: f32) -> [u8; 3] {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let c = |x: f32| ((1.5 - x.abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(4.0 * v - 3.0), c(4.0 * v - 2.0), c(4.0 * v - 1.0)]
}

/// An RGBA overlay of `values` (on 0..`scale`): JET colour, alpha rising with the confidence
/// (`min(1, 1.6·c)`: zero is transparent, so the frame shows through outside the margin),
/// negatives clamped to 0 for display.
pub fn overlay_rgba(values: &[f32], scale: f32) -> Vec<u8> {
    let lut: Vec<[u8; 4]> = (0..=255u32)
        .map(|i| {
            let [r, g, b] = jet(i as f32 / 255.0);
            [r, g, b, (i as f32 * 1.6).min(255.0).round() as u8]
        })
        .collect();
    let k = 255.0 / scale;
    let mut out = Vec::with_capacity(values.len() * 4);
    for v in values {
        let level = if v.is_nan() {
            0.0
        } else {
            (v * k).clamp(0.0, 255.0)
        };
        out.extend_from_slice(&lut[level.round() as usize]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_runs_blue_to_red_and_alpha_follows_confidence() {
        assert_eq!(jet(0.0), [0, 0, 128]);
        assert_eq!(jet(0.5), [128, 255, 128]);
        assert_eq!(jet(1.0), [128, 0, 0]);
        let px = overlay_rgba(&[-10.0, 0.0, 127.5, 255.0, 999.0, f32::NAN], 255.0);
        let alpha: Vec<u8> = px.chunks(4).map(|p| p[3]).collect();
        assert_eq!(alpha, [0, 0, 205, 255, 255, 0]);
        assert_eq!(&px[12..15], &jet(1.0));
    }
}
