//! Datasets on disk: ground-truth map export, the mmseg layout the paper's code trains on, and
//! import of the published ETSM layout into a recording.

mod export;
mod import;

pub use export::{ExportOptions, ExportSummary, GtExportSummary, SplitBy, export_gt, export_mmseg};
pub use import::{ImportOptions, ImportSummary, import_etsm};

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
