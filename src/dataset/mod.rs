//! Datasets on disk: ground-truth map export, the mmseg layout the paper's code trains on, and
//! import of the published ETSM layout into a recording.

mod export;
mod import;

pub use export::{ExportOptions, ExportSummary, GtExportSummary, SplitBy, export_gt, export_mmseg};
pub use import::{ImportOptions, ImportSummary, import_etsm};

use crate::ground_truth::{ConfidenceGenerator, ConfidenceMap, GtOptions};
use crate::recording::annotation::DissectionAnnotation;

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

/// A file-system-safe name for a clip id (`video_050744/clip_0012` → `video_050744-clip_0012`).
pub fn clip_slug(clip: &str) -> String {
    clip.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect()
}
