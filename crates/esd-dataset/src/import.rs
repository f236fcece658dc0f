//! `import etsm`: the published ETSM dataset layout (images + confidence PNGs, optional
//! `trajectories.json`) into a recording with a GT confidence channel and annotations.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use esd_core::annotation::DissectionAnnotation;
use esd_recording::messages::{ImageMsg, ImagePayload, Message};
use esd_recording::profile::{WireEncoding, topics};
use esd_recording::writer::{RecordingWriter, WriterOptions};
use esd_synth::START_TIME_NS;

/// Options of the import.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    pub encoding: WireEncoding,
    /// Frame rate for timestamps when `trajectories.json` gives none (the dataset is sampled at 1 fps).
    pub fps: f64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            encoding: WireEncoding::Protobuf,
            fps: 1.0,
        }
    }
}

/// What the import wrote.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ImportSummary {
    pub frames: u64,
    pub confidence_maps: u64,
    pub annotations: u64,
    /// Images without a confidence map, maps without an image, unreadable files.
    pub skipped: Vec<String>,
}

#[derive(serde::Deserialize)]
struct Entry {
    #[serde(flatten)]
    geometry: DissectionAnnotation,
}

fn list(dir: &Path) -> Result<BTreeMap<String, PathBuf>> {
    let mut out = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(out);
    };
    for e in entries {
        let path = e.map_err(|e| Error::io(dir, e))?.path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if matches!(ext.as_deref(), Some("jpg" | "jpeg" | "png"))
            && let Some(stem) = path.file_stem().and_then(|s| s.to_str())
        {
            out.insert(stem.to_owned(), path);
        }
    }
    Ok(out)
}

/// Reads `dir` (`images/<split>/NAME.*`, `annotations/<split>/NAME.png`, or flat `images/` and
/// `annotations/`) and writes the recording to `sink`.
pub fn import_etsm<W: Write + Seek>(
    dir: &Path,
    sink: W,
    options: &ImportOptions,
) -> Result<(W, ImportSummary)> {
    if !dir.join("images").is_dir() {
        return Err(Error::invalid(format!(
            "{} has no images/ folder",
            dir.display()
        )));
    }
    let mut pairs: Vec<(String, PathBuf, Option<PathBuf>)> = Vec::new();
    let mut summary = ImportSummary::default();
    let splits: Vec<PathBuf> = {
        let mut s: Vec<PathBuf> = ["training", "validation", "test"]
            .iter()
            .map(PathBuf::from)
            .filter(|s| dir.join("images").join(s).is_dir())
            .collect();
        if s.is_empty() {
            s.push(PathBuf::new());
        }
        s
    };
    for split in &splits {
        let images = list(&dir.join("images").join(split))?;
        let mut maps = list(&dir.join("annotations").join(split))?;
        for (name, path) in images {
            let map = maps.remove(&name);
            if map.is_none() {
                summary
                    .skipped
                    .push(format!("{}: no confidence map", path.display()));
            }
            pairs.push((name, path, map));
        }
        summary
            .skipped
            .extend(maps.values().map(|p| format!("{}: no image", p.display())));
    }
    let geometry: BTreeMap<String, Entry> = match std::fs::read(dir.join("trajectories.json")) {
        Ok(bytes) => serde_json::from_slice(&bytes).map_err(|e| {
            Error::invalid(format!("{}: {e}", dir.join("trajectories.json").display()))
        })?,
        Err(_) => BTreeMap::new(),
    };
    // Recording order: by timestamp where trajectories.json gives one, else by name at `fps`.
    let period_ns = (1e9 / options.fps.max(1e-6)).round() as u64;
    let mut timed: Vec<(u64, String, PathBuf, Option<PathBuf>)> = pairs
        .into_iter()
        .enumerate()
        .map(|(i, (name, image, map))| {
            let t = geometry
                .get(&name)
                .map_or(START_TIME_NS + i as u64 * period_ns, |e| {
                    e.geometry.image_timestamp_ns
                });
            (t, name, image, map)
        })
        .collect();
    timed.sort();
    let mut writer = RecordingWriter::new(sink, &WriterOptions::new(options.encoding))?;
    let mut previous = None;
    for (t, name, image_path, map_path) in timed {
        if previous == Some(t) {
            summary
                .skipped
                .push(format!("{name}: same timestamp {t} as the previous image"));
            continue;
        }
        previous = Some(t);
        let data = std::fs::read(&image_path).map_err(|e| Error::io(&image_path, e))?;
        let format = match image::guess_format(&data) {
            Ok(image::ImageFormat::Png) => "png",
            Ok(image::ImageFormat::Jpeg) => "jpeg",
            _ => {
                summary
                    .skipped
                    .push(format!("{}: neither JPEG nor PNG", image_path.display()));
                continue;
            }
        };
        let img = ImageMsg {
            stamp_ns: t,
            frame_id: "endoscope_optical".into(),
            payload: ImagePayload::Compressed {
                format: format.into(),
                data,
            },
        };
        writer.write(topics::IMAGE_COMPRESSED, t, &Message::Image(img))?;
        summary.frames += 1;
        if let Some(map_path) = map_path {
            match image::open(&map_path) {
                Ok(map) => {
                    let map = map.to_luma8();
                    let (w, h) = map.dimensions();
                    let msg = ImageMsg {
                        stamp_ns: t,
                        frame_id: "endoscope_optical".into(),
                        payload: ImagePayload::Raw {
                            width: w,
                            height: h,
                            encoding: "mono8".into(),
                            step: w,
                            data: map.into_raw(),
                        },
                    };
                    writer.write(topics::GT_CONFIDENCE, t, &Message::Image(msg))?;
                    summary.confidence_maps += 1;
                }
                Err(e) => summary.skipped.push(format!("{}: {e}", map_path.display())),
            }
        }
        if let Some(entry) = geometry.get(&name) {
            let mut ann = entry.geometry.clone();
            ann.image_timestamp_ns = t;
            writer.write(topics::ANNOTATION, t, &Message::Annotation(ann))?;
            summary.annotations += 1;
        }
    }
    Ok((writer.finish()?, summary))
}
