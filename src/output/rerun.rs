//! Rerun output: the recording layout of DESIGN §8 (frame, overlays, ground truth, tips,
//! kinematics, error curves, events, summary), its blueprint, the destinations (an `.rrd`
//! written atomically, a spawned viewer, a running one) and `--split` into several `.rrd`s.

use std::path::{Path, PathBuf};

use rerun::blueprint::{
    Blueprint, Horizontal, Spatial2DView, Tabs, TextDocumentView, TextLogView, TimeSeriesView,
    Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};

use super::atomic::AtomicFile;
use super::colormap::overlay_rgba;
use crate::error::{Error, Result};
use crate::pipeline::{Event, FrameResult};
use crate::recording::messages::{ImagePayload, JointStateMsg};

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Destination {
    /// An `.rrd` file (written to a temporary file, renamed when complete).
    File(PathBuf),
    /// A viewer started for this run (`rerun` on the PATH, e.g. from `pip install rerun-sdk`).
    Spawn,
    /// A running viewer or server (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
}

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
}

/// What is logged, and how.
#[derive(Debug, Clone)]
pub struct RerunOptions {
    pub destination: Destination,
    pub application_id: &'static str,
    pub recording_name: String,
    /// Log every N-th frame (metrics and events are logged for every frame).
    pub log_every: u32,
    /// Re-encode logged frames at this scale (1: the recorded bytes, passed through).
    pub log_scale: f32,
    pub log_inputs: bool,
    /// Opacity of the confidence overlays.
    pub overlay_opacity: f32,
    pub split: Option<Split>,
}

impl RerunOptions {
    pub fn new(destination: Destination) -> RerunOptions {
        RerunOptions {
            destination,
            application_id: "esd-replay",
            recording_name: "esd-replay".into(),
            log_every: 1,
            log_scale: 1.0,
            log_inputs: false,
            overlay_opacity: 0.55,
            split: None,
        }
    }

    /// Whether the workers must keep the decoded frame (re-encoding).
    pub fn needs_rgb(&self) -> bool {
        self.log_scale != 1.0
    }
}

/// The entity paths.
pub mod entity {
    pub const IMAGE: &str = "endoscope/image";
    pub const TRAJECTORY_PREDICTED: &str = "endoscope/trajectory/predicted";
    pub const TRAJECTORY_GT: &str = "endoscope/trajectory/ground_truth";
    pub const SAFETY_MARGIN: &str = "endoscope/safety_margin";
    pub const CONFIDENCE_PREDICTED: &str = "endoscope/confidence/predicted";
    pub const CONFIDENCE_GT: &str = "endoscope/confidence/ground_truth";
    pub const TIP_LEFT: &str = "endoscope/tip/left";
    pub const TIP_RIGHT: &str = "endoscope/tip/right";
    pub const ADE: &str = "metrics/trajectory/ade";
    pub const FDE: &str = "metrics/trajectory/fde";
    pub const FRECHET: &str = "metrics/trajectory/frechet";
    pub const MAE: &str = "metrics/confidence/mae";
    pub const MSE: &str = "metrics/confidence/mse";
    pub const IOU: &str = "metrics/confidence/iou";
    pub const TIP_CONFIDENCE: &str = "metrics/tip_confidence";
    pub const EVENTS: &str = "events";
    pub const SUMMARY: &str = "summary";
    /// The error curves with their series names and colours.
    pub const SERIES: [(&str, &str, [u8; 3]); 7] = [
        (ADE, "ADE (px)", [230, 80, 60]),
        (FDE, "FDE (px)", [240, 170, 40]),
        (FRECHET, "Fréchet (px)", [150, 90, 220]),
        (MAE, "MAE (0..255)", [40, 150, 230]),
        (MSE, "MSE (0..255²)", [20, 90, 160]),
        (IOU, "margin IoU", [60, 180, 90]),
        (TIP_CONFIDENCE, "knife-tip confidence", [220, 60, 160]),
    ];
}

/// Logged frames between waits for the SDK's writer (see [`RerunSink::log_frame`]).
const FLUSH_EVERY_FRAMES: u64 = 128;

const RED: [u8; 3] = [235, 50, 40];
const GREEN: [u8; 3] = [40, 220, 80];
const YELLOW: [u8; 3] = [250, 220, 40];

/// The layout the recording opens on: the endoscope view with its overlays and the kinematics
/// on the left (and the model inputs with `--log-inputs`); the error curves and the event log
/// (with the summary) on the right.
pub fn blueprint(log_inputs: bool) -> Blueprint {
    let endoscope = Spatial2DView::new("Endoscope").with_origin("endoscope");
    let kinematics = TimeSeriesView::new("Kinematics").with_origin("kinematics");
    let trajectory = TimeSeriesView::new("Trajectory error (px)").with_origin("metrics/trajectory");
    let mae = TimeSeriesView::new("Confidence MAE")
        .with_contents([format!("/{}", entity::MAE), format!("/{}", entity::MSE)]);
    let unit = TimeSeriesView::new("IoU, knife-tip confidence (0..1)").with_contents([
        format!("/{}", entity::IOU),
        format!("/{}", entity::TIP_CONFIDENCE),
    ]);
    let log = Tabs::new([
        TextLogView::new("Events")
            .with_origin(entity::EVENTS)
            .into(),
        TextDocumentView::new("Summary")
            .with_origin(entity::SUMMARY)
            .into(),
    ]);
    let left = if log_inputs {
        let inputs = Horizontal::new(
            [
                "inputs/trajectory/t-2",
                "inputs/trajectory/t-1",
                "inputs/trajectory/t",
                "inputs/confidence",
            ]
            .map(|o| {
                Spatial2DView::new(o.trim_start_matches("inputs/"))
                    .with_origin(o)
                    .into()
            }),
        );
        Vertical::new([endoscope.into(), inputs.into(), kinematics.into()])
            .with_row_shares([3.0, 1.0, 1.0])
    } else {
        Vertical::new([endoscope.into(), kinematics.into()]).with_row_shares([3.0, 1.0])
    };
    let right = Vertical::new([trajectory.into(), mae.into(), unit.into(), log.into()])
        .with_row_shares([1.0, 1.0, 1.0, 1.2]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
        .with_auto_views(false)
}

fn rerun_err(e: impl std::fmt::Display) -> Error {
    Error::Rerun(e.to_string())
}

/// One open recording stream (and the file it becomes).
struct Stream {
    rec: RecordingStream,
    file: Option<AtomicFile>,
}

impl Stream {
    fn open(opts: &RerunOptions, destination: &Destination, name: &str) -> Result<Stream> {
        let builder = RecordingStreamBuilder::new(opts.application_id)
            .recording_name(name.to_owned())
            .with_blueprint(blueprint(opts.log_inputs));
        let (rec, file) = match destination {
            Destination::File(path) => {
                let file = AtomicFile::create(path)?;
                let rec = builder.save(file.temp_path()).map_err(rerun_err)?;
                (rec, Some(file))
            }
            Destination::Spawn => (builder.spawn().map_err(rerun_err)?, None),
            Destination::Connect(url) => (
                builder.connect_grpc_opts(url.as_str()).map_err(rerun_err)?,
                None,
            ),
        };
        let s = Stream { rec, file };
        s.log_static_styles()?;
        Ok(s)
    }

    fn log_static_styles(&self) -> Result<()> {
        for (path, name, color) in entity::SERIES {
            self.rec
                .log_static(
                    path,
                    &rerun::SeriesLines::new()
                        .with_names([name])
                        .with_colors([rerun::Color::from_rgb(color[0], color[1], color[2])]),
                )
                .map_err(rerun_err)?;
        }
        Ok(())
    }

    /// Flushes, closes and (for a file) renames into place.
    fn finish(self) -> Result<Option<PathBuf>> {
        self.rec.flush_blocking().map_err(rerun_err)?;
        drop(self.rec);
        match self.file {
            Some(f) => f.persist().map(Some),
            None => Ok(None),
        }
    }
}

/// The ordered sink's Rerun side.
pub struct RerunSink {
    opts: RerunOptions,
    current: Stream,
    /// With `--split`: the run's curves and events, beside the segments.
    index: Option<Stream>,
    /// The open segment's key (`--split`): its clip, or its window `000`, `001`, ...
    segment_key: String,
    /// Frames logged into the open segment.
    segment_frames: u64,
    segment_start_ns: Option<u64>,
    written: Vec<PathBuf>,
    logged_frames: u64,
}

/// The key of the segment a run starts in: frames before the first clip, or the first window.
fn first_segment_key(split: Option<Split>) -> String {
    match split {
        Some(Split::Minutes(_)) => format!("{:03}", 0),
        _ => "start".into(),
    }
}

/// `OUT.rrd` + `key` → `OUT-key.rrd`.
fn segment_path(base: &Path, key: &str) -> PathBuf {
    let stem = base
        .file_stem()
        .map_or_else(|| "replay".into(), |s| s.to_string_lossy().into_owned());
    let safe: String = key
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    base.with_file_name(format!("{stem}-{safe}.rrd"))
}

impl RerunSink {
    pub fn open(opts: RerunOptions) -> Result<RerunSink> {
        let split = opts.split;
        let (current, index) = match (&opts.split, &opts.destination) {
            (None, d) => (Stream::open(&opts, d, &opts.recording_name)?, None),
            (Some(_), Destination::File(path)) => {
                let index = Stream::open(
                    &opts,
                    &Destination::File(path.clone()),
                    &format!("{} (index)", opts.recording_name),
                )?;
                let first = Stream::open(
                    &opts,
                    &Destination::File(segment_path(path, &first_segment_key(opts.split))),
                    &opts.recording_name,
                )?;
                (first, Some(index))
            }
            (Some(_), _) => {
                return Err(Error::invalid(
                    "--split writes .rrd files; it needs -o, not --spawn or --connect",
                ));
            }
        };
        Ok(RerunSink {
            opts,
            current,
            index,
            segment_key: first_segment_key(split),
            segment_frames: 0,
            segment_start_ns: None,
            written: Vec::new(),
            logged_frames: 0,
        })
    }

    pub fn logged_frames(&self) -> u64 {
        self.logged_frames
    }

    fn maybe_split(&mut self, r: &FrameResult) -> Result<()> {
        let (Some(split), Destination::File(base)) = (self.opts.split, &self.opts.destination)
        else {
            return Ok(());
        };
        let key = match split {
            // Frames without an annotation stay in the current clip's segment.
            Split::Clip => r
                .record
                .clip
                .clone()
                .unwrap_or_else(|| self.segment_key.clone()),
            Split::Minutes(m) => {
                let start = *self.segment_start_ns.get_or_insert(r.log_time_ns);
                let window =
                    ((r.log_time_ns.saturating_sub(start)) as f64 / 60e9 / m).floor() as u64;
                format!("{:03}", window)
            }
        };
        if self.segment_key == key {
            return Ok(());
        }
        let next = Stream::open(
            &self.opts,
            &Destination::File(segment_path(base, &key)),
            &format!("{} {key}", self.opts.recording_name),
        )?;
        let done = std::mem::replace(&mut self.current, next);
        if self.segment_frames > 0 {
            self.written.extend(done.finish()?);
        } // else dropped uncommitted: a segment without frames leaves no file
        self.segment_key = key;
        self.segment_frames = 0;
        Ok(())
    }

    /// Logs one frame (in frame order).
    pub fn log_frame(&mut self, r: &FrameResult) -> Result<()> {
        self.maybe_split(r)?;
        self.segment_frames += 1;
        let frame = r.record.frame;
        let log_full = frame.is_multiple_of(u64::from(self.opts.log_every.max(1)));
        for s in std::iter::once(&self.current).chain(self.index.as_ref()) {
            s.rec.set_time_sequence("frame", frame as i64);
            s.rec
                .set_timestamp_nanos_since_epoch("capture_time", r.log_time_ns as i64);
        }
        if log_full {
            self.log_views(r)?;
            self.logged_frames += 1;
            // Backpressure: the SDK queues up to 1024 chunks for its writer thread; waiting for
            // it now and then keeps memory flat however long the recording is.
            if self.logged_frames.is_multiple_of(FLUSH_EVERY_FRAMES) {
                for s in std::iter::once(&self.current).chain(self.index.as_ref()) {
                    s.rec.flush_blocking().map_err(rerun_err)?;
                }
            }
        }
        for s in std::iter::once(&self.current).chain(self.index.as_ref()) {
            log_metrics(&s.rec, r)?;
            log_events(&s.rec, &r.events)?;
        }
        Ok(())
    }

    fn log_views(&self, r: &FrameResult) -> Result<()> {
        let rec = &self.current.rec;
        let e = rerun_err;
        // The frame: the recorded bytes, unless the workers kept the decoded frame to be
        // re-encoded (`--log-scale`, a corruption).
        match (&r.image.payload, &r.rgb) {
            (_, Some(rgb)) => {
                let (jpeg, w, h) = encode_jpeg(rgb, self.opts.log_scale)?;
                rec.log(
                    entity::IMAGE,
                    &rerun::EncodedImage::from_file_contents(jpeg).with_draw_order(0.0),
                )
                .map_err(e)?;
                rec.log(
                    entity::IMAGE,
                    &rerun::Transform3D::from_scale([
                        r.width as f32 / w as f32,
                        r.height as f32 / h as f32,
                        1.0,
                    ]),
                )
                .map_err(e)?;
            }
            (ImagePayload::Raw { .. }, None) => match r.image.to_rgb() {
                Ok(rgb) => {
                    rec.log(
                        entity::IMAGE,
                        &rerun::Image::from_rgb24(rgb.into_raw(), [r.width, r.height])
                            .with_draw_order(0.0),
                    )
                    .map_err(e)?;
                }
                Err(_) => rec.log(entity::IMAGE, &rerun::Clear::flat()).map_err(e)?,
            },
            (ImagePayload::Compressed { data, .. }, None) => {
                rec.log(
                    entity::IMAGE,
                    &rerun::EncodedImage::from_file_contents(data.to_vec()).with_draw_order(0.0),
                )
                .map_err(e)?;
            }
        }
        // Predicted overlays: every logged frame; ground truth only where there is one.
        match &r.confidence {
            Some(map) => self.log_overlay(
                entity::CONFIDENCE_PREDICTED,
                overlay_rgba(&map.values, map.scale),
                map.width,
                map.height,
                r,
            )?,
            None => rec
                .log(entity::CONFIDENCE_PREDICTED, &rerun::Clear::flat())
                .map_err(e)?,
        }
        match &r.gt_map {
            Some(gt) => self.log_overlay(
                entity::CONFIDENCE_GT,
                overlay_rgba(&gt.values, 1.0),
                gt.width,
                gt.height,
                r,
            )?,
            None => rec
                .log(entity::CONFIDENCE_GT, &rerun::Clear::flat())
                .map_err(e)?,
        }
        match &r.trajectory_px {
            Some(pts) => log_path(rec, entity::TRAJECTORY_PREDICTED, pts, RED, "predicted")?,
            None => rec
                .log(entity::TRAJECTORY_PREDICTED, &rerun::Clear::flat())
                .map_err(e)?,
        }
        match &r.annotation {
            Some(ann) => {
                let gt: Vec<Vec<[f32; 2]>> = ann.trajectories.iter().map(|t| to_f32(t)).collect();
                rec.log(
                    entity::TRAJECTORY_GT,
                    &rerun::LineStrips2D::new(gt.clone())
                        .with_colors([rerun::Color::from_rgb(GREEN[0], GREEN[1], GREEN[2])])
                        .with_radii([2.0])
                        .with_draw_order(20.0),
                )
                .map_err(e)?;
                rec.log(
                    entity::TRAJECTORY_GT,
                    &rerun::Points2D::new(gt.into_iter().flatten())
                        .with_colors([rerun::Color::from_rgb(GREEN[0], GREEN[1], GREEN[2])])
                        .with_radii([3.5])
                        .with_draw_order(21.0),
                )
                .map_err(e)?;
                let margins: Vec<Vec<[f32; 2]>> = ann
                    .safety_margins
                    .iter()
                    .map(|m| {
                        let mut ring = to_f32(m);
                        if let Some(first) = ring.first().copied() {
                            ring.push(first);
                        }
                        ring
                    })
                    .collect();
                rec.log(
                    entity::SAFETY_MARGIN,
                    &rerun::LineStrips2D::new(margins)
                        .with_colors([rerun::Color::from_rgb(YELLOW[0], YELLOW[1], YELLOW[2])])
                        .with_radii([1.5])
                        .with_draw_order(15.0),
                )
                .map_err(e)?;
            }
            None => {
                rec.log(entity::TRAJECTORY_GT, &rerun::Clear::flat())
                    .map_err(e)?;
                rec.log(entity::SAFETY_MARGIN, &rerun::Clear::flat())
                    .map_err(e)?;
            }
        }
        for (path, tip, label, color) in [
            (entity::TIP_LEFT, r.tip_left_px, "grasper", [80, 200, 255]),
            (entity::TIP_RIGHT, r.tip_right_px, "knife", [255, 255, 255]),
        ] {
            match tip {
                Some(p) => rec
                    .log(
                        path,
                        &rerun::Points2D::new([[p[0] as f32, p[1] as f32]])
                            .with_colors([rerun::Color::from_rgb(color[0], color[1], color[2])])
                            .with_radii([5.0])
                            .with_labels([label])
                            .with_draw_order(30.0),
                    )
                    .map_err(e)?,
                None => rec.log(path, &rerun::Clear::flat()).map_err(e)?,
            }
        }
        for (side, joints) in [("left", &r.joints_left), ("right", &r.joints_right)] {
            if let Some(j) = joints {
                log_joints(rec, side, j)?;
            }
        }
        if self.opts.log_inputs
            && let Some(inputs) = &r.inputs
        {
            let n = inputs.trajectory.len();
            for (k, img) in inputs.trajectory.iter().enumerate() {
                let name = if k + 1 == n {
                    "inputs/trajectory/t".to_string()
                } else {
                    format!("inputs/trajectory/t-{}", n - 1 - k)
                };
                rec.log(
                    name,
                    &rerun::Image::from_rgb24(img.as_raw().clone(), [img.width(), img.height()]),
                )
                .map_err(e)?;
            }
            let c = &inputs.confidence;
            rec.log(
                "inputs/confidence",
                &rerun::Image::from_rgb24(c.as_raw().clone(), [c.width(), c.height()]),
            )
            .map_err(e)?;
        }
        Ok(())
    }

    fn log_overlay(
        &self,
        path: &str,
        rgba: Vec<u8>,
        w: u32,
        h: u32,
        r: &FrameResult,
    ) -> Result<()> {
        log_overlay(
            &self.current.rec,
            path,
            rgba,
            [w, h],
            [r.width, r.height],
            self.opts.overlay_opacity,
        )
    }

    /// Logs the run's summary (static), recording problems, and closes every stream. Returns
    /// the files written.
    pub fn finish(mut self, summary_markdown: &str, problems: &[String]) -> Result<Vec<PathBuf>> {
        for s in std::iter::once(&self.current).chain(self.index.as_ref()) {
            for p in problems {
                s.rec
                    .log(
                        entity::EVENTS,
                        &rerun::TextLog::new(format!("[recording] {p}"))
                            .with_level(rerun::TextLogLevel::WARN),
                    )
                    .map_err(rerun_err)?;
            }
            s.rec
                .log_static(
                    entity::SUMMARY,
                    &rerun::TextDocument::from_markdown(summary_markdown),
                )
                .map_err(rerun_err)?;
        }
        let mut written = std::mem::take(&mut self.written);
        written.extend(self.current.finish()?);
        if let Some(index) = self.index {
            written.extend(index.finish()?);
        }
        Ok(written)
    }
}

/// An RGBA overlay of `size` (the model's resolution) scaled onto a `frame` of another size by
/// its transform.
fn log_overlay(
    rec: &RecordingStream,
    path: &str,
    rgba: Vec<u8>,
    size: [u32; 2],
    frame: [u32; 2],
    opacity: f32,
) -> Result<()> {
    rec.log(
        path,
        &rerun::Image::from_rgba32(rgba, size)
            .with_opacity(opacity)
            .with_draw_order(10.0),
    )
    .map_err(rerun_err)?;
    let scale = [
        frame[0] as f32 / size[0] as f32,
        frame[1] as f32 / size[1] as f32,
        1.0,
    ];
    rec.log(path, &rerun::Transform3D::from_scale(scale))
        .map_err(rerun_err)
}

fn to_f32(points: &[[f64; 2]]) -> Vec<[f32; 2]> {
    points.iter().map(|p| [p[0] as f32, p[1] as f32]).collect()
}

fn log_path(
    rec: &RecordingStream,
    path: &str,
    pts: &[[f64; 2]],
    color: [u8; 3],
    label: &str,
) -> Result<()> {
    let pts = to_f32(pts);
    let c = rerun::Color::from_rgb(color[0], color[1], color[2]);
    rec.log(
        path,
        &rerun::LineStrips2D::new([pts.clone()])
            .with_colors([c])
            .with_radii([2.0])
            .with_labels([label])
            .with_draw_order(20.0),
    )
    .map_err(rerun_err)?;
    rec.log(
        path,
        &rerun::Points2D::new(pts)
            .with_colors([c])
            .with_radii([3.5])
            .with_draw_order(21.0),
    )
    .map_err(rerun_err)
}

/// A joint name as one entity path part.
fn joint_path(side: &str, name: &str) -> String {
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("kinematics/{side}/{safe}")
}

fn log_joints(rec: &RecordingStream, side: &str, j: &JointStateMsg) -> Result<()> {
    for (k, pos) in j.position.iter().enumerate() {
        let name = j
            .name
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("joint_{k}"));
        if pos.is_finite() {
            rec.log(joint_path(side, &name), &rerun::Scalars::single(*pos))
                .map_err(rerun_err)?;
        }
    }
    Ok(())
}

/// The error curves (one row per frame that has the metric; NaN never logged).
fn log_metrics(rec: &RecordingStream, r: &FrameResult) -> Result<()> {
    let mut values: Vec<(&str, f64)> = Vec::new();
    if let Some(t) = &r.record.trajectory {
        values.extend([
            (entity::ADE, t.image_px.ade),
            (entity::FDE, t.image_px.fde),
            (entity::FRECHET, t.image_px.frechet),
        ]);
    }
    if let Some(c) = &r.record.confidence {
        values.extend([
            (entity::MAE, c.mae),
            (entity::MSE, c.mse),
            (entity::IOU, c.iou),
        ]);
    }
    if let Some(t) = r.tip_confidence {
        values.push((entity::TIP_CONFIDENCE, t));
    }
    for (path, v) in values {
        if v.is_finite() {
            rec.log(path, &rerun::Scalars::single(v))
                .map_err(rerun_err)?;
        }
    }
    Ok(())
}

fn log_events(rec: &RecordingStream, events: &[Event]) -> Result<()> {
    for ev in events {
        let level = match ev.kind.level() {
            "ERROR" => rerun::TextLogLevel::ERROR,
            _ => rerun::TextLogLevel::WARN,
        };
        rec.log(
            entity::EVENTS,
            &rerun::TextLog::new(format!("[{:?}] {}", ev.kind, ev.message)).with_level(level),
        )
        .map_err(rerun_err)?;
    }
    Ok(())
}

/// `rgb` scaled by `scale` and encoded as JPEG (quality 90), with its size.
pub fn encode_jpeg(rgb: &image::RgbImage, scale: f32) -> Result<(Vec<u8>, u32, u32)> {
    let w = ((rgb.width() as f32) * scale).round().clamp(1.0, 65535.0) as u32;
    let h = ((rgb.height() as f32) * scale).round().clamp(1.0, 65535.0) as u32;
    let small = if (w, h) == rgb.dimensions() {
        rgb.clone()
    } else {
        crate::model::preprocess::resize_bilinear(rgb, w, h)
    };
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 90)
        .encode(
            small.as_raw(),
            w as u16,
            h as u16,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|err| Error::Encode {
            what: "logged frame".into(),
            message: err.to_string(),
        })?;
    Ok((jpeg, w, h))
}

/// The robustness recording: each annotated frame under each corruption and severity (the
/// corrupted frame, the predicted map and trajectory), and the MAE of every corruption by
/// severity (timeline `severity`).
pub struct RobustnessRecording {
    stream: Stream,
}

/// `robustness/<corruption>/s<severity>` (or `robustness/clean`).
pub fn condition_path(
    condition: Option<(crate::corrupt::Corruption, crate::corrupt::Severity)>,
) -> String {
    match condition {
        Some((c, s)) => format!("robustness/{}/s{}", c.name(), s.get()),
        None => "robustness/clean".into(),
    }
}

impl RobustnessRecording {
    pub fn create(
        path: &Path,
        corruptions: &[crate::corrupt::Corruption],
        severities: &[crate::corrupt::Severity],
    ) -> Result<RobustnessRecording> {
        let mut tabs: Vec<rerun::blueprint::ContainerLike> = Vec::new();
        let curves = TimeSeriesView::new("MAE by severity").with_origin("robustness/mae");
        tabs.push(
            Horizontal::new([
                Spatial2DView::new("clean")
                    .with_origin(condition_path(None))
                    .into(),
                curves.into(),
            ])
            .into(),
        );
        for c in corruptions {
            let views: Vec<rerun::blueprint::ContainerLike> = severities
                .iter()
                .map(|s| {
                    Spatial2DView::new(format!("{} {}", c.name(), s.get()))
                        .with_origin(condition_path(Some((*c, *s))))
                        .into()
                })
                .collect();
            tabs.push(rerun::blueprint::Grid::new(views).into());
        }
        let blueprint = Blueprint::new(Tabs::new(tabs)).with_auto_views(false);
        let file = AtomicFile::create(path)?;
        let rec = RecordingStreamBuilder::new("esd-replay")
            .recording_name("robustness")
            .with_blueprint(blueprint)
            .save(file.temp_path())
            .map_err(rerun_err)?;
        Ok(RobustnessRecording {
            stream: Stream {
                rec,
                file: Some(file),
            },
        })
    }

    /// One frame under one condition; `jpeg` is the corrupted frame at `jpeg_w` x `jpeg_h`.
    pub fn log(
        &self,
        path: &str,
        r: &FrameResult,
        jpeg: Option<&(Vec<u8>, u32, u32)>,
    ) -> Result<()> {
        let rec = &self.stream.rec;
        let e = rerun_err;
        rec.set_time_sequence("frame", r.record.frame as i64);
        rec.set_timestamp_nanos_since_epoch("capture_time", r.log_time_ns as i64);
        if let Some((bytes, w, h)) = jpeg {
            let image = format!("{path}/image");
            rec.log(
                image.as_str(),
                &rerun::EncodedImage::from_file_contents(bytes.clone()).with_draw_order(0.0),
            )
            .map_err(e)?;
            rec.log(
                image.as_str(),
                &rerun::Transform3D::from_scale([
                    r.width as f32 / *w as f32,
                    r.height as f32 / *h as f32,
                    1.0,
                ]),
            )
            .map_err(e)?;
        }
        if let Some(map) = &r.confidence {
            let rgba = overlay_rgba(&map.values, map.scale);
            let size = [map.width, map.height];
            log_overlay(
                rec,
                &format!("{path}/confidence"),
                rgba,
                size,
                [r.width, r.height],
                0.55,
            )?;
        }
        if let Some(pts) = &r.trajectory_px {
            log_path(
                rec,
                &format!("{path}/trajectory/predicted"),
                pts,
                RED,
                "predicted",
            )?;
        }
        if let Some(ann) = &r.annotation {
            let gt: Vec<Vec<[f32; 2]>> = ann.trajectories.iter().map(|t| to_f32(t)).collect();
            rec.log(
                format!("{path}/trajectory/ground_truth"),
                &rerun::LineStrips2D::new(gt)
                    .with_colors([rerun::Color::from_rgb(GREEN[0], GREEN[1], GREEN[2])])
                    .with_radii([2.0])
                    .with_draw_order(20.0),
            )
            .map_err(e)?;
        }
        if let Some(c) = &r.record.confidence
            && c.mae.is_finite()
        {
            rec.log(format!("{path}/mae"), &rerun::Scalars::single(c.mae))
                .map_err(e)?;
        }
        Ok(())
    }

    /// The mean MAE of each corruption at each severity, on the `severity` timeline; the table
    /// as a document; then closes the file.
    pub fn finish(self, table: &crate::robustness::RobustnessTable) -> Result<Option<PathBuf>> {
        let rec = &self.stream.rec;
        rec.reset_time();
        for row in &table.corruptions {
            let path = format!("robustness/mae/{}", row.corruption.name());
            rec.log_static(
                path.as_str(),
                &rerun::SeriesLines::new().with_names([row.corruption.name()]),
            )
            .map_err(rerun_err)?;
            for cell in &row.per_severity {
                if let Some(mae) = cell
                    .metrics
                    .get(&crate::metrics::Metric::Mae)
                    .and_then(|s| s.mean)
                {
                    rec.set_time_sequence("severity", i64::from(cell.severity));
                    rec.log(path.as_str(), &rerun::Scalars::single(mae))
                        .map_err(rerun_err)?;
                }
            }
        }
        rec.log_static(
            "robustness/table",
            &rerun::TextDocument::from_markdown(table.markdown()),
        )
        .map_err(rerun_err)?;
        self.stream.finish()
    }
}
