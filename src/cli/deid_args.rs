//! `--deidentify`, `--mask` and `--blank`: the de-identification options of `clip` and `replay`
//! (docs/design.md#de-identified-clips), and what is printed of a de-identification record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use strum::VariantArray as _;

use anyhow::Context as _;

use esd_core::atomic::AtomicFile;
use esd_recording::assemble::TimeBound;
use esd_recording::clip::{ClipOptions, ClipSummary, write_deidentified};
use esd_recording::deid::DeidRecord;
use esd_recording::profile::Role;

use super::select::Selection;

#[derive(clap::Args, Debug, Clone, Default)]
pub struct DeidArgs {
    /// Leave out metadata and attachment records, every channel that plays no role and channel
    /// metadata; shift every time so the clip starts at the Unix epoch; re-encode the payloads
    /// with fixed strings (frame ids) and the frames with every pixel outside the endoscope's
    /// field of view black; write what was done to CLIP.deid.json beside the clip (`replay`:
    /// the recordings de-identified whole first, OUT.deid.json beside the .rrd, which then holds
    /// no date, no recorded name or path and no pixel outside the field of view).
    #[arg(long)]
    pub deidentify: bool,
    /// With --deidentify: the endoscope's field of view, a PNG of the frames' size whose white
    /// pixels are kept (default: found from the frames, the region bright in most of them fitted
    /// to a circle or rounded rectangle). Every pixel outside it is blacked out.
    #[arg(long, value_name = "FILE.png", requires = "deidentify")]
    pub mask: Option<PathBuf>,
    /// With --deidentify: frames to replace by black ones, their joint states and tip poses left
    /// out: START-END ranges of seconds from the clip's start (the clip's own times, as its
    /// replay and the out-of-body warnings give them), e.g. 0-1.5,12.2-14.
    #[arg(long, value_name = "S-E[,S-E...]", value_delimiter = ',', value_parser = parse_range_s, requires = "deidentify")]
    pub blank: Vec<(f64, f64)>,
}

/// `replay --deidentify`: the recordings de-identified whole, in a temporary folder removed
/// when this is dropped, replayed in their place.
pub struct Deidentified {
    dir: tempfile::TempDir,
    clips: Vec<ClipSummary>,
}

impl DeidArgs {
    /// With `--deidentify`: writes `select`'s recordings de-identified whole into a temporary
    /// folder in `near` (where the output goes: it has room for a copy of the recordings), else
    /// in the system's, and points `select` at them. Its `--start`/`--end` in absolute
    /// nanoseconds become seconds from the earliest start (the copies' times are shifted);
    /// seconds from the start stay as they are.
    pub fn replace_recordings(
        &self,
        select: &mut Selection,
        near: Option<&Path>,
    ) -> anyhow::Result<Option<Deidentified>> {
        if !self.deidentify {
            return Ok(None);
        }
        let mut builder = tempfile::Builder::new();
        builder.prefix(".esd-replay-deidentified-");
        let dir = match near {
            Some(folder) => builder.tempdir_in(folder),
            None => builder.tempdir(),
        }
        .context("a folder for the de-identified recordings")?;
        let n = select.recordings.len();
        let outputs: Vec<PathBuf> = (1..=n)
            .map(|i| match n {
                1 => dir.path().join("deidentified.mcap"),
                _ => dir.path().join(format!("deidentified-{i}.mcap")),
            })
            .collect();
        // (the window is the whole recording: `write_deidentified` sets it)
        let options = ClipOptions::new(
            TimeBound::SecondsFromStart(0.0),
            TimeBound::SecondsFromStart(0.0),
        )
        .with_topics(select.topics.iter().cloned().collect::<BTreeMap<_, _>>())
        .with_deidentify(true)
        .with_mask(self.mask.clone())
        .with_blank_s(self.blank.clone());
        let clips = write_deidentified(&select.recordings, &outputs, &options)?;
        let origin_ns = clips.iter().map(|c| c.clip_start_ns).min().unwrap_or(0);
        let shifted = |bound: Option<TimeBound>| {
            bound.map(|b| match b {
                TimeBound::AbsoluteNs(ns) => {
                    TimeBound::SecondsFromStart(ns.saturating_sub(origin_ns) as f64 / 1e9)
                }
                seconds => seconds,
            })
        };
        select.start = shifted(select.start);
        select.end = shifted(select.end);
        select.recordings = outputs;
        Ok(Some(Deidentified { dir, clips }))
    }
}

impl Deidentified {
    /// The names the replay gives the recordings (no recorded path: it may name the patient).
    pub fn names(&self) -> Vec<String> {
        self.clips
            .iter()
            .map(|c| {
                c.path
                    .strip_prefix(self.dir.path())
                    .unwrap_or(&c.path)
                    .display()
                    .to_string()
            })
            .collect()
    }

    /// The report's note: what the replayed recordings are.
    pub fn note(&self, record_path: Option<&Path>) -> String {
        let blanked: usize = self
            .clips
            .iter()
            .filter_map(|c| c.deid.as_ref())
            .map(|(_, r)| r.blanked.frames_s.len())
            .sum();
        format!(
            "the recordings de-identified whole before the replay: times from the Unix epoch,              every pixel outside the field of view black, {blanked} frames blanked, recorded              strings left out{}",
            record_path
                .and_then(Path::file_name)
                .map(|p| format!(" (what was done: {})", p.to_string_lossy()))
                .unwrap_or_default()
        )
    }

    /// Writes the recordings' de-identification records beside the replay's `.rrd` as
    /// `OUT.deid.json` (`{"recordings": [record, ...]}`, in the order given) and prints them;
    /// with no `.rrd` (a live viewer) only prints them. Returns the path written.
    pub fn write_record(&self, rrd: Option<&Path>) -> anyhow::Result<Option<PathBuf>> {
        let records: Vec<&DeidRecord> = self
            .clips
            .iter()
            .filter_map(|c| c.deid.as_ref().map(|(_, r)| r))
            .collect();
        let path = rrd.map(DeidRecord::path_for);
        if let Some(path) = &path {
            let file = AtomicFile::create(path)?;
            let mut w = file.writer()?;
            serde_json::to_writer_pretty(&mut w, &serde_json::json!({ "recordings": records }))
                .with_context(|| format!("writing {}", path.display()))?;
            file.commit(w)?;
        }
        for clip in &self.clips {
            super::print_problems(&clip.problems);
            if let Some((_, record)) = &clip.deid {
                print_record(record, &clip.dropped_channels, path.as_deref());
            }
        }
        Ok(path)
    }
}

/// Prints what a de-identification did (`record`, written to `path` if any): the times, strings
/// and records left out, the field of view, the frames blanked and those that look out of the
/// body.
pub fn print_record(record: &DeidRecord, dropped_channels: &[String], path: Option<&Path>) {
    let kept: Vec<&str> = Role::VARIANTS.iter().map(|r| r.name()).collect();
    eprintln!(
        "de-identified: times shifted to start at {} ns (the Unix epoch); payloads \
         re-encoded with frame_id {:?}; no metadata ({}) or attachment ({}) records; \
         channels kept: those playing a role ({}); left out: {}; {} undecodable messages left \
         out{}",
        record.epoch_ns,
        record.frame_id,
        record.left_out.metadata_records,
        record.left_out.attachments,
        kept.join(", "),
        if dropped_channels.is_empty() {
            "none".to_owned()
        } else {
            dropped_channels.join(", ")
        },
        record.left_out.undecodable_messages,
        path.map(|p| format!("; what was done: {}", p.display()))
            .unwrap_or_default()
    );
    let mask = &record.mask;
    eprintln!(
        "field of view: {} ({}x{}, {} pixels kept{}); every pixel outside it blacked out",
        match mask.source {
            esd_recording::deid::frames::MaskSource::Found => format!(
                "found from {} frames",
                mask.frames_sampled.unwrap_or_default()
            ),
            esd_recording::deid::frames::MaskSource::Given => "--mask".to_owned(),
        },
        mask.width_px,
        mask.height_px,
        mask.kept_px,
        mask.geometry
            .map(|g| format!(", {}", describe(&g)))
            .unwrap_or_default()
    );
    if !record.blanked.frames_s.is_empty() || !record.blanked.ranges_s.is_empty() {
        eprintln!(
            "blanked: {} frames, {} joint state and tip pose messages left out",
            record.blanked.frames_s.len(),
            record.blanked.kinematics_messages_left_out
        );
    }
    for (from, to, n) in flagged_runs(&record.out_of_body.frames) {
        eprintln!(
            "warning: {n} frames from {from:.3} s to {to:.3} s (seconds from the clip's start) \
             look out of the body ({}); not blanked: --blank {from:.3}-{to:.3} blanks them",
            esd_recording::deid::frames::OUT_OF_BODY_RULE
        );
    }
}

/// `START-END`, seconds (a `--blank` range).
pub(super) fn parse_range_s(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once('-')
        .ok_or_else(|| format!("{s:?}: a range is START-END, in seconds"))?;
    let seconds = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("{s:?}: {v:?} is not a number of seconds >= 0"))
    };
    let (a, b) = (seconds(a)?, seconds(b)?);
    if a > b {
        return Err(format!("{s:?}: START after END"));
    }
    Ok((a, b))
}

/// The flagged frames in runs of consecutive frames: (first, last time, frames).
fn flagged_runs(frames: &[esd_recording::deid::frames::FlaggedFrame]) -> Vec<(f64, f64, usize)> {
    let mut runs: Vec<(f64, f64, usize, u64)> = Vec::new();
    for f in frames {
        match runs.last_mut() {
            Some(run) if run.3 + 1 == f.frame => {
                run.1 = f.t_s;
                run.2 += 1;
                run.3 = f.frame;
            }
            _ => runs.push((f.t_s, f.t_s, 1, f.frame)),
        }
    }
    runs.into_iter().map(|(a, b, n, _)| (a, b, n)).collect()
}

fn describe(fov: &esd_recording::deid::fov::FieldOfView) -> String {
    use esd_recording::deid::fov::FieldOfView as F;
    match *fov {
        F::Circle {
            cx_px,
            cy_px,
            radius_px,
        } => format!("a circle at ({cx_px:.1}, {cy_px:.1}) px of radius {radius_px:.1} px"),
        F::RoundedRect {
            left_px,
            top_px,
            right_px,
            bottom_px,
            corner_radius_px,
        } => format!(
            "a rounded rectangle ({left_px:.0}, {top_px:.0})-({right_px:.0}, {bottom_px:.0}) px, \
             corners of radius {corner_radius_px:.1} px"
        ),
    }
}
