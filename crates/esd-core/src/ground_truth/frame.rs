//! A frame's ground-truth map: rendered from its annotation (on the calling thread, or split over
//! all cores), else taken from a map recorded beside the image (e.g. the ETSM dataset's PNGs).

use super::{ConfidenceGenerator, ConfidenceMap, GtOptions, confidence_map};
use crate::annotation::DissectionAnnotation;
use image::RgbImage;

/// Where a frame's ground-truth map came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GtSource {
    /// Rendered from the expert annotation's polygons (the paper's algorithm).
    Annotation,
    /// A recorded map (e.g. imported from the ETSM dataset), resized bilinearly if needed.
    Recorded,
}

/// Where a ground-truth map is rendered: split over all cores (one frame at a time, as `gt`
/// does), or on the calling thread (a worker of the replay pool, which is already parallel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RenderOn {
    AllCores,
    ThisThread,
}

/// A frame's ground-truth confidence map at `width` x `height`: from its annotation when it has
/// one, else from its recorded map (`recorded` decodes it, called only when needed); `None` when
/// it has neither (or the recorded map is unusable).
pub fn frame_ground_truth(
    annotation: Option<&DissectionAnnotation>,
    recorded: impl FnOnce() -> Option<RgbImage>,
    width: u32,
    height: u32,
    opts: &GtOptions,
    on: RenderOn,
) -> Option<(ConfidenceMap, GtSource)> {
    if let Some(ann) = annotation {
        let map = match on {
            RenderOn::AllCores => render_parallel(ann, width, height, opts),
            RenderOn::ThisThread => confidence_map(ann, width, height, opts),
        };
        return Some((map, GtSource::Annotation));
    }
    let recorded = recorded()?;
    let gray = image::DynamicImage::ImageRgb8(recorded).to_luma8();
    let gray = if gray.dimensions() == (width, height) {
        gray
    } else {
        image::imageops::resize(&gray, width, height, image::imageops::FilterType::Triangle)
    };
    let values = gray
        .as_raw()
        .iter()
        .map(|v| f32::from(*v) / 255.0)
        .collect();
    Some((
        ConfidenceMap {
            width,
            height,
            values,
        },
        GtSource::Recorded,
    ))
}

/// The confidence map of `ann` at `width` x `height`, rows split over all cores.
pub fn render_parallel(
    ann: &DissectionAnnotation,
    width: u32,
    height: u32,
    opts: &GtOptions,
) -> ConfidenceMap {
    let generator = ConfidenceGenerator::new(ann, width, height, opts);
    let mut map = ConfidenceMap::zeros(width, height);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u32;
    let rows_per = height.div_ceil(threads.max(1)).max(1);
    std::thread::scope(|s| {
        for (i, band) in map
            .values
            .chunks_mut((rows_per * width).max(1) as usize)
            .enumerate()
        {
            let generator = &generator;
            s.spawn(move || {
                let start = i as u32 * rows_per;
                let rows = start..start + (band.len() as u32 / width.max(1));
                generator
                    .render_rows(rows, band)
                    .expect("bands are whole rows of the map");
            });
        }
    });
    map
}
