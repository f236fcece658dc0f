//! The replay's sink: every frame's views, curves and events in frame order into one recording,
//! or with `--split` into one segment per clip or time window beside an index of the whole run's
//! curves and events; the events joined into episodes as they close; the summary, the worst
//! frames and the reading problems at the end.

use crate::sdk;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::sdk::RecordingStream;

use super::destination::{Destination, Stream};
use super::entities::{self, FrameImage, FramePaths, Shown};
use super::layout::{self, GRASPER_RGB, KNIFE_RGB};
use super::video::{SegmentVideo, VideoOutput};
use super::worst::WorstViews;
use super::{blueprint, properties, rerun_err};
use crate::error::{Error, Result};
use esd_core::file_name;
use esd_core::metrics::{Metric, ab_metrics};
use esd_pipeline::{DEFAULT_EPISODE_GAP_S, EpisodeTracker, FrameResult};
use esd_report::report::{self, Report, WorstAt};

/// How `--split` cuts a run into several recordings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Split {
    /// One recording per annotated clip (frames until the next clip stay in the current one).
    Clip,
    /// One recording per window of this many minutes of recorded time.
    Minutes(f64),
}

impl Split {
    pub fn parse(s: &str) -> std::result::Result<Split, String> {
        if s == "clip" {
            return Ok(Split::Clip);
        }
        match s.parse::<f64>() {
            Ok(m) if m.is_finite() && m > 0.0 => Ok(Split::Minutes(m)),
            _ => Err(format!("expected `clip` or a number of minutes, got {s:?}")),
        }
    }

    /// The key of the segment a run starts in: frames before the first clip, or the first
    /// window.
    fn first_key(self) -> String {
        match self {
            Split::Clip => "start".into(),
            Split::Minutes(_) => format!("{:03}", 0),
        }
    }
}

/// What is logged, and how.
#[derive(Debug, Clone)]
pub struct RerunOptions {
    pub destination: Destination,
    pub application_id: &'static str,
    pub recording_name: String,
    /// The recording's id (its catalog segment id), made from the run; `None`: the SDK's random
    /// one. With `--split`, a segment's is this id and its file's key.
    pub recording_id: Option<String>,
    /// Log every N-th frame (metrics and events are logged for every frame).
    pub log_every: u32,
    /// Re-encode logged frames at this scale (1: the recorded bytes, passed through).
    pub log_scale: f32,
    /// Log the model inputs: the trajectory card's frame count, which names their entities.
    pub log_inputs: Option<usize>,
    /// Opacity of the confidence overlays.
    pub overlay_opacity: f32,
    pub split: Option<Split>,
    /// The `--episode-gap` (seconds) the event log's episodes are joined with.
    pub episode_gap_s: f64,
    /// Log model pair B's overlays and the delta curves (A/B comparison).
    pub compare: bool,
    /// How the endoscope view is logged (video stream or images).
    pub video: VideoOutput,
    /// Whether the recording says when it was written (its start time): not when de-identified.
    pub dated: bool,
}

impl RerunOptions {
    pub fn new(destination: Destination) -> RerunOptions {
        RerunOptions {
            destination,
            application_id: "esd-replay",
            recording_name: "esd-replay".into(),
            recording_id: None,
            log_every: 1,
            log_scale: 1.0,
            log_inputs: None,
            overlay_opacity: 0.55,
            split: None,
            episode_gap_s: DEFAULT_EPISODE_GAP_S,
            compare: false,
            video: VideoOutput::default(),
            dated: true,
        }
    }

    /// A recording with no date: no start time (`replay --deidentify`).
    pub fn with_dated(mut self, dated: bool) -> Self {
        self.dated = dated;
        self
    }

    pub fn with_compare(mut self, compare: bool) -> Self {
        self.compare = compare;
        self
    }

    pub fn with_episode_gap_s(mut self, gap_s: f64) -> Self {
        self.episode_gap_s = gap_s;
        self
    }

    pub fn with_video(mut self, video: VideoOutput) -> Self {
        self.video = video;
        self
    }

    pub fn with_recording_id(mut self, id: impl Into<String>) -> Self {
        self.recording_id = Some(id.into());
        self
    }

    pub fn with_recording_name(mut self, name: impl Into<String>) -> Self {
        self.recording_name = name.into();
        self
    }

    pub fn with_log_every(mut self, n: u32) -> Self {
        self.log_every = n.max(1);
        self
    }

    pub fn with_log_scale(mut self, scale: f32) -> Self {
        self.log_scale = scale;
        self
    }

    /// Log the model inputs of a trajectory model of `trajectory_frames` input frames.
    pub fn with_log_inputs(mut self, trajectory_frames: usize) -> Self {
        self.log_inputs = Some(trajectory_frames);
        self
    }

    pub fn with_overlay_opacity(mut self, opacity: f32) -> Self {
        self.overlay_opacity = opacity;
        self
    }

    pub fn with_split(mut self, split: Option<Split>) -> Self {
        self.split = split;
        self
    }

    /// Whether the workers must keep the decoded frame (re-encoding).
    pub fn needs_rgb(&self) -> bool {
        self.log_scale != 1.0
    }

    /// Opens a stream; `segment`: the key of a `--split` segment (its id is the run's and it).
    fn open(&self, destination: &Destination, name: &str, segment: Option<&str>) -> Result<Stream> {
        let id = self.recording_id.as_ref().map(|id| match segment {
            Some(key) => format!("{id}-{key}"),
            None => id.clone(),
        });
        let s = Stream::open(
            self.application_id,
            name,
            id,
            self.dated,
            blueprint::replay(self.log_inputs, self.compare),
            destination,
        )?;
        let deltas = ab_metrics()
            .iter()
            .filter(|_| self.compare)
            .map(|&m| layout::delta_curve(m));
        for curve in layout::curves().into_iter().chain(deltas) {
            let [r, g, b] = curve.rgb;
            s.rec
                .log_static(
                    curve.path,
                    &sdk::SeriesLines::new()
                        .with_names([curve.name])
                        .with_colors([sdk::Color::from_rgb(r, g, b)]),
                )
                .map_err(rerun_err)?;
        }
        Ok(s)
    }
}

/// Logged frames between waits for the SDK's writer (see [`RerunSink::log_frame`]).
const FLUSH_EVERY_FRAMES: u64 = 128;

/// The recording (or segment) that gets the views.
struct Segment {
    stream: Stream,
    shown: Shown,
    /// Its key with `--split`: its clip, or its window `000`, `001`, ...
    key: String,
    /// Its file with `--split`.
    path: Option<PathBuf>,
    frames: u64,
    /// Its view's stream (video or images).
    video: SegmentVideo,
}

/// The ordered sink's Rerun side.
pub struct RerunSink {
    opts: RerunOptions,
    current: Segment,
    /// With `--split`: the run's curves and events, beside the segments.
    index: Option<Stream>,
    /// With `--split`: the file names taken so far (a key met again gets a new file).
    taken: BTreeSet<PathBuf>,
    split_start_ns: Option<u64>,
    trajectory_inputs: Vec<String>,
    written: Vec<PathBuf>,
    logged_frames: u64,
    /// What the view did with the recorded video that a user should know (said once).
    video_note: Option<&'static str>,
    /// The frames' events joined into the episodes the event log lists.
    episodes: EpisodeTracker,
    /// The worst frames so far, with their views.
    worst: WorstViews,
}

/// `OUT.rrd` + `key` → `OUT-key.rrd` (the key made a safe file name), or `OUT-key-2.rrd`, ...
/// when that name is taken; with what it added to the base's name (`key`, `key-2`: unique in
/// the run, the segment's part of its recording id).
fn segment_path(base: &Path, key: &str, taken: &BTreeSet<PathBuf>) -> (PathBuf, String) {
    let stem = base
        .file_stem()
        .map_or_else(|| "replay".into(), |s| s.to_string_lossy().into_owned());
    let slug = file_name::slug(key);
    let mut suffix = slug.clone();
    let mut n = 2;
    while taken.contains(&base.with_file_name(format!("{stem}-{suffix}.rrd"))) {
        suffix = format!("{slug}-{n}");
        n += 1;
    }
    (base.with_file_name(format!("{stem}-{suffix}.rrd")), suffix)
}

impl RerunSink {
    pub fn open(opts: RerunOptions) -> Result<RerunSink> {
        let mut taken = BTreeSet::new();
        let (stream, index, key, path) = match (opts.split, &opts.destination) {
            (None, d) => (
                opts.open(d, &opts.recording_name, None)?,
                None,
                String::new(),
                None,
            ),
            (Some(split), Destination::File(path)) => {
                let index = opts.open(
                    &Destination::File(path.clone()),
                    &format!("{} (index)", opts.recording_name),
                    None,
                )?;
                let key = split.first_key();
                let (first, suffix) = segment_path(path, &key, &taken);
                taken.insert(first.clone());
                let stream = opts.open(
                    &Destination::File(first.clone()),
                    &opts.recording_name,
                    Some(&suffix),
                )?;
                (stream, Some(index), key, Some(first))
            }
            (Some(_), _) => {
                return Err(Error::invalid(
                    "--split writes .rrd files; it needs -o, not --spawn or --connect",
                ));
            }
        };
        Ok(RerunSink {
            episodes: EpisodeTracker::new(opts.episode_gap_s),
            worst: WorstViews::new(report::WORST_K, esd_core::metrics::paper_metrics()),
            trajectory_inputs: opts
                .log_inputs
                .map_or_else(Vec::new, layout::trajectory_inputs),
            opts,
            current: Segment {
                stream,
                shown: Shown::default(),
                key,
                path,
                frames: 0,
                video: SegmentVideo::default(),
            },
            index,
            taken,
            split_start_ns: None,
            written: Vec::new(),
            logged_frames: 0,
            video_note: None,
        })
    }

    pub fn logged_frames(&self) -> u64 {
        self.logged_frames
    }

    /// Why the recorded video was not passed through as recorded, when it could not be (its
    /// B-frames: encoded again).
    pub fn video_note(&self) -> Option<&'static str> {
        self.video_note
    }

    /// Every open stream: the segment (or the one recording) and the index.
    fn streams(&self) -> impl Iterator<Item = &Stream> {
        std::iter::once(&self.current.stream).chain(self.index.as_ref())
    }

    /// The segment key of a frame with `--split`.
    fn segment_key(&mut self, split: Split, r: &FrameResult) -> String {
        match split {
            // Frames without an annotation stay in the current clip's segment.
            Split::Clip => r
                .record
                .clip
                .clone()
                .unwrap_or_else(|| self.current.key.clone()),
            Split::Minutes(m) => {
                let start = *self.split_start_ns.get_or_insert(r.log_time_ns);
                let window = (r.log_time_ns.saturating_sub(start) as f64 / 60e9 / m).floor();
                format!("{:03}", window as u64)
            }
        }
    }

    /// With `--split`, opens the frame's segment when it is not the current one.
    fn maybe_split(&mut self, r: &FrameResult) -> Result<()> {
        let Some(split) = self.opts.split else {
            return Ok(());
        };
        let key = self.segment_key(split, r);
        let Destination::File(base) = &self.opts.destination else {
            return Ok(());
        };
        // A passed-through video stream is cut at its next keyframe.
        if self.current.key == key || !self.current.video.may_cut_before(r) {
            return Ok(());
        }
        let (path, suffix) = segment_path(base, &key, &self.taken);
        let stream = self.opts.open(
            &Destination::File(path.clone()),
            &format!("{} {key}", self.opts.recording_name),
            Some(&suffix),
        )?;
        self.taken.insert(path.clone());
        let next = Segment {
            stream,
            shown: Shown::default(),
            key,
            path: Some(path),
            frames: 0,
            video: SegmentVideo::default(),
        };
        let done = std::mem::replace(&mut self.current, next);
        if done.frames > 0 {
            self.written.extend(done.stream.finish()?);
        } else if let Some(p) = &done.path {
            // Dropped uncommitted: a segment without frames leaves no file, and frees its name.
            self.taken.remove(p);
        }
        Ok(())
    }

    /// Logs one frame (in frame order).
    pub fn log_frame(&mut self, r: &FrameResult) -> Result<()> {
        self.maybe_split(r)?;
        self.current.frames += 1;
        let frame = r.record.frame;
        for s in self.streams() {
            entities::set_frame_time(&s.rec, frame, r.log_time_ns);
        }
        let views = frame.is_multiple_of(u64::from(self.opts.log_every.max(1)));
        // A video stream gets every frame; `--log-every` thins the rest.
        let image = if views || self.current.video.wants_every_frame() {
            let Segment { stream, video, .. } = &mut self.current;
            let image = video.frame_image(&self.opts.video, r, &stream.rec, self.opts.log_scale)?;
            if let Some(why) = video.reencoded() {
                self.video_note = Some(why);
            }
            image
        } else {
            None
        };
        // Backpressure: the SDK queues up to 1024 chunks for its writer thread; waiting for it
        // now and then keeps memory flat however long the recording is.
        self.current.stream.frame_size([r.width, r.height])?;
        let flush = if views {
            let Segment { stream, shown, .. } = &mut self.current;
            log_views(
                &stream.rec,
                shown,
                &self.opts,
                &self.trajectory_inputs,
                r,
                image,
            )?;
            for (side, joints) in [("left", &r.joints_left), ("right", &r.joints_right)] {
                if let Some(j) = joints {
                    entities::joints(&stream.rec, side, j)?;
                }
            }
            self.logged_frames += 1;
            self.logged_frames.is_multiple_of(FLUSH_EVERY_FRAMES)
        } else if self.current.video.is_video() {
            let Segment { stream, shown, .. } = &mut self.current;
            shown.log_or_clear(&stream.rec, layout::IMAGE, image, |rec, p, img| {
                entities::image(rec, p, img, [r.width, r.height])
            })?;
            frame.is_multiple_of(FLUSH_EVERY_FRAMES)
        } else {
            false
        };
        if flush {
            for s in self.streams() {
                s.flush()?;
            }
        }
        for s in self.streams() {
            entities::metrics(&s.rec, r)?;
            entities::deltas(&s.rec, r)?;
        }
        self.worst.push(r, self.opts.log_scale)?;
        // The episodes this frame closes, each at its start; then back to this frame's time.
        let closed = self.episodes.push(r);
        if !closed.is_empty() {
            for s in self.streams() {
                for ep in &closed {
                    entities::episode(&s.rec, ep)?;
                }
                entities::set_frame_time(&s.rec, frame, r.log_time_ns);
            }
        }
        Ok(())
    }

    /// Each worst frame's views again at its step of the `worst` timeline (and on no other
    /// timeline), in the recording, or with `--split` in the index: stepping through that
    /// timeline shows the frames in order of severity.
    fn log_worst_views(&self, worst: &BTreeMap<Metric, Vec<WorstAt>>) -> Result<()> {
        let rec = &self.index.as_ref().unwrap_or(&self.current.stream).rec;
        rec.reset_time();
        for (step, _, _, w) in entities::worst_steps(worst) {
            let Some(kept) = self.worst.get(w.frame) else {
                continue;
            };
            rec.set_time_sequence(layout::WORST_TIMELINE, step);
            log_views(
                rec,
                &mut Shown::default(),
                &self.opts,
                &self.trajectory_inputs,
                &kept.result,
                kept.image.clone(),
            )?;
        }
        rec.disable_timeline(layout::WORST_TIMELINE);
        Ok(())
    }

    /// Logs the recording's problems, the episodes still open, the worst frames (their rows, and
    /// their views on the `worst` timeline), the run's summary (static), and closes every
    /// stream. Returns the files written.
    /// Ends the run: the problems, the episodes still open, the worst frames, the summary and
    /// (on the recording, or with `--split` on the index: the whole run's numbers) the report's
    /// properties; then every stream is closed.
    pub fn finish(
        mut self,
        report: &Report,
        summary_markdown: &str,
        problems: &[String],
    ) -> Result<Vec<PathBuf>> {
        let worst = &report.worst_frames;
        properties::send(
            &self.index.as_ref().unwrap_or(&self.current.stream).rec,
            report,
        )?;
        let open = self.episodes.finish();
        for s in self.streams() {
            for p in problems {
                entities::recording_problem(&s.rec, p)?;
            }
            for ep in &open {
                entities::episode(&s.rec, ep)?;
            }
            entities::worst_frames(&s.rec, worst)?;
            s.rec
                .log_static(
                    layout::SUMMARY,
                    &sdk::TextDocument::from_markdown(summary_markdown),
                )
                .map_err(rerun_err)?;
        }
        self.log_worst_views(worst)?;
        let mut written = std::mem::take(&mut self.written);
        written.extend(self.current.stream.finish()?);
        if let Some(index) = self.index {
            written.extend(index.finish()?);
        }
        Ok(written)
    }
}

/// The views of a logged frame, each entity logged or cleared: the frame, both models' overlays
/// and trajectories, the ground truth, the margin, the tips and (when logged) the model inputs.
fn log_views(
    rec: &RecordingStream,
    shown: &mut Shown,
    opts: &RerunOptions,
    trajectory_inputs: &[String],
    r: &FrameResult,
    image: Option<FrameImage>,
) -> Result<()> {
    let paths = FramePaths {
        image: layout::IMAGE,
        confidence: layout::CONFIDENCE_PREDICTED,
        trajectory_predicted: layout::TRAJECTORY_PREDICTED,
        trajectory_gt: layout::TRAJECTORY_GT,
    };
    entities::frame_views(rec, shown, &paths, r, image, opts.overlay_opacity)?;
    if opts.compare {
        entities::compare_views(rec, shown, r, opts.overlay_opacity)?;
    }
    let frame_px = [r.width, r.height];
    shown.log_or_clear(
        rec,
        layout::CONFIDENCE_GT,
        r.gt_map.as_ref(),
        |rec, p, gt| {
            entities::overlay(
                rec,
                p,
                &gt.values,
                1.0,
                [gt.width, gt.height],
                frame_px,
                opts.overlay_opacity,
            )
        },
    )?;
    shown.log_or_clear(
        rec,
        layout::SAFETY_MARGIN,
        r.annotation.as_ref(),
        |rec, p, ann| entities::safety_margins(rec, p, &ann.safety_margins),
    )?;
    for (path, tip, label, rgb) in [
        (layout::TIP_LEFT, r.tip_left_px, "grasper", GRASPER_RGB),
        (layout::TIP_RIGHT, r.tip_right_px, "knife", KNIFE_RGB),
    ] {
        shown.log_or_clear(rec, path, tip, |rec, p, tip| {
            entities::tip(rec, p, tip, label, rgb)
        })?;
    }
    if opts.log_inputs.is_some() {
        entities::inputs(rec, shown, trajectory_inputs, r.inputs.as_ref())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_names_are_safe_and_never_reused() {
        // The bug: a clip met again (or two clips with the same safe name) reopened the same
        // file, and its first segment was overwritten.
        let base = Path::new("/out/run.rrd");
        let mut taken = BTreeSet::new();
        let (first, suffix) = segment_path(base, "synth_0001/clip_0002", &taken);
        assert_eq!(first, Path::new("/out/run-synth_0001-clip_0002.rrd"));
        assert_eq!(suffix, "synth_0001-clip_0002");
        taken.insert(first);
        assert_eq!(
            segment_path(base, "synth_0001-clip_0002", &taken),
            (
                PathBuf::from("/out/run-synth_0001-clip_0002-2.rrd"),
                "synth_0001-clip_0002-2".to_string()
            )
        );
        assert_eq!(
            segment_path(base, "000", &taken).0,
            Path::new("/out/run-000.rrd")
        );
    }
}
