//! `gt --export` (8-bit ground-truth maps) and `export` (the mmseg training layout).

use std::collections::{BTreeMap, BTreeSet};
use std::io::Cursor;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use esd_core::annotation::{DissectionAnnotation, PointPx};
use esd_core::ground_truth::GtOptions;
use esd_core::metrics::{PAPER_POINTS, resample_by_arc_length};
use esd_recording::assemble::{AssembleOptions, Frame, Frames};
use esd_recording::messages::ImagePayload;
use esd_recording::source::problems::ProblemLog;
use esd_recording::stream::Recording;

use esd_core::file_name;
use esd_core::ground_truth::render_parallel;

/// What `gt --export` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct GtExportSummary {
    pub maps: u64,
    pub width: u32,
    pub height: u32,
    pub problems: ProblemLog,
}

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

fn write_png_l(path: &Path, width: u32, height: u32, levels: Vec<u8>) -> Result<()> {
    let img = image::GrayImage::from_raw(width, height, levels)
        .ok_or_else(|| Error::invalid(format!("map buffer does not hold {width}x{height}")))?;
    img.save_with_format(path, image::ImageFormat::Png)?;
    Ok(())
}

/// One 8-bit PNG (`round(255·C)`) per annotated frame, named `<image_timestamp_ns>.png`, at
/// `resolution` or the frame's own size. `progress` gets (maps written, annotations in the recording).
pub fn export_gt(
    recording: &Recording,
    assemble: AssembleOptions,
    dir: &Path,
    resolution: Option<(u32, u32)>,
    gt: &GtOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<GtExportSummary> {
    let mut frames = Frames::new(recording, assemble);
    frames.check_selection()?;
    create_dir(dir)?;
    let total = frames.annotation_count() as u64;
    let (mut maps, mut size) = (0u64, (0, 0));
    for frame in frames.by_ref() {
        let Some(ann) = &frame.annotation else {
            continue;
        };
        let (w, h) = resolution.unwrap_or((frame.width, frame.height));
        let map = render_parallel(ann, w, h, gt);
        write_png_l(
            &dir.join(format!("{}.png", ann.image_timestamp_ns)),
            w,
            h,
            map.to_u8(),
        )?;
        maps += 1;
        size = (w, h);
        progress(maps, total);
    }
    Ok(GtExportSummary {
        maps,
        width: size.0,
        height: size.1,
        problems: frames.problems(),
    })
}

/// How frames are split between training and validation.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantArray,
    strum::EnumMessage,
    strum::EnumProperty,
)]
#[strum(serialize_all = "lowercase")]
#[serde(rename_all = "lowercase")]
pub enum SplitBy {
    /// Whole clips: the last `val_fraction` of the clips (in name order) are validation.
    Clip,
    /// Frames: every `1 / val_fraction`-th annotated frame is validation.
    Ratio,
}

/// Options of `export`.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    pub split_by: SplitBy,
    pub val_fraction: f64,
    pub gt: GtOptions,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            split_by: SplitBy::Clip,
            val_fraction: 0.2,
            gt: GtOptions::default(),
        }
    }
}

/// What `export` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ExportSummary {
    pub training: u64,
    pub validation: u64,
    pub validation_clips: Vec<String>,
    pub problems: ProblemLog,
}

/// One entry of `trajectories.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct TrajectoryEntry {
    pub split: String,
    pub image: String,
    pub annotation: String,
    #[serde(flatten)]
    pub geometry: DissectionAnnotation,
    /// Each trajectory resampled to the paper's 6 points by arc length (image pixels).
    pub resampled: Vec<Vec<PointPx>>,
}

/// The recorded image as a file: JPEG and PNG bytes unchanged, raw pixels and decoded video
/// frames as PNG.
fn image_file(frame: &Frame) -> Result<(&'static str, Vec<u8>)> {
    match &frame.image.payload {
        ImagePayload::Compressed { format, data } => {
            let ext = match image::guess_format(data) {
                Ok(image::ImageFormat::Png) => "png",
                Ok(image::ImageFormat::Jpeg) => "jpg",
                _ => {
                    return Err(Error::invalid(format!(
                        "{format:?} image at {} is neither JPEG nor PNG",
                        frame.log_time_ns
                    )));
                }
            };
            Ok((ext, data.clone()))
        }
        ImagePayload::Raw { .. } | ImagePayload::Video { .. } => {
            let rgb = match &frame.pixels {
                Some(p) => (**p).clone(),
                None => frame.image.to_rgb()?,
            };
            let mut png = Vec::new();
            rgb.write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)?;
            Ok(("png", png))
        }
    }
}

/// The mmseg layout: `images/{training,validation}/NAME.jpg|png`, `annotations/{...}/NAME.png`
/// (grayscale, same NAME), and `trajectories.json`.
pub fn export_mmseg(
    recording: &Recording,
    assemble: AssembleOptions,
    dir: &Path,
    options: &ExportOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<ExportSummary> {
    if !(options.val_fraction >= 0.0 && options.val_fraction < 1.0) {
        return Err(Error::invalid(format!(
            "validation fraction must be in [0, 1), got {}",
            options.val_fraction
        )));
    }
    // Clip split: which clips are validation needs the list of clips first (annotations only).
    let scan = Frames::new(recording, assemble.clone());
    scan.check_selection()?;
    let clips: BTreeSet<String> = scan
        .filter_map(|f| f.annotation.as_ref().and_then(|a| a.clip.clone()))
        .collect();
    let n_val = (clips.len() as f64 * options.val_fraction).ceil() as usize;
    let validation_clips: BTreeSet<String> = if options.split_by == SplitBy::Clip && clips.len() > 1
    {
        clips
            .iter()
            .rev()
            .take(n_val.min(clips.len() - 1))
            .cloned()
            .collect()
    } else {
        BTreeSet::new()
    };
    let every = if options.val_fraction > 0.0 {
        (1.0 / options.val_fraction).round().max(2.0) as u64
    } else {
        u64::MAX
    };
    for split in ["training", "validation"] {
        create_dir(&dir.join("images").join(split))?;
        create_dir(&dir.join("annotations").join(split))?;
    }
    let mut entries: BTreeMap<String, TrajectoryEntry> = BTreeMap::new();
    let (mut training, mut validation, mut k) = (0u64, 0u64, 0u64);
    let mut frames = Frames::new(recording, assemble);
    let total = frames.annotation_count() as u64;
    for frame in frames.by_ref() {
        let Some(ann) = frame.annotation.clone() else {
            continue;
        };
        let is_val = match options.split_by {
            SplitBy::Clip => ann
                .clip
                .as_ref()
                .is_some_and(|c| validation_clips.contains(c)),
            SplitBy::Ratio => (k + 1) % every == 0,
        };
        k += 1;
        let split = if is_val { "validation" } else { "training" };
        let name = match &ann.clip {
            Some(c) => format!("{}_{}", file_name::slug(c), ann.image_timestamp_ns),
            None => ann.image_timestamp_ns.to_string(),
        };
        let (ext, bytes) = image_file(&frame)?;
        let image_rel = PathBuf::from("images")
            .join(split)
            .join(format!("{name}.{ext}"));
        let ann_rel = PathBuf::from("annotations")
            .join(split)
            .join(format!("{name}.png"));
        std::fs::write(dir.join(&image_rel), bytes)
            .map_err(|e| Error::io(dir.join(&image_rel), e))?;
        let map = render_parallel(&ann, frame.width, frame.height, &options.gt);
        write_png_l(&dir.join(&ann_rel), frame.width, frame.height, map.to_u8())?;
        // The geometry in the exported image's pixel frame.
        let geometry = ann.scaled_to(frame.width, frame.height);
        entries.insert(
            name,
            TrajectoryEntry {
                split: split.into(),
                image: image_rel.display().to_string(),
                annotation: ann_rel.display().to_string(),
                resampled: geometry
                    .trajectories
                    .iter()
                    .map(|t| resample_by_arc_length(t, PAPER_POINTS))
                    .collect(),
                geometry,
            },
        );
        if is_val {
            validation += 1;
        } else {
            training += 1;
        }
        progress(training + validation, total);
    }
    let json_path = dir.join("trajectories.json");
    let json = serde_json::to_vec_pretty(&entries).map_err(|e| {
        Error::Core(esd_core::Error::Encode {
            what: "trajectories.json".into(),
            message: e.to_string(),
        })
    })?;
    std::fs::write(&json_path, json).map_err(|e| Error::io(&json_path, e))?;
    Ok(ExportSummary {
        training,
        validation,
        validation_clips: validation_clips.into_iter().collect(),
        problems: frames.problems(),
    })
}
