//! One small logger per entity kind (the frame, an overlay, trajectories, the safety margin, a
//! tip, joints, the error curves, episodes, the worst frames, the model inputs), the one "log or clear" rule, and the
//! frame views the replay and the robustness recording share.

use crate::sdk;
use esd_image::Jpeg;
use std::collections::{BTreeMap, HashMap};

use crate::sdk::{EntityPath, RecordingStream, TextLogLevel};
use image::RgbImage;

use super::layout::{self, GROUND_TRUTH_RGB, MARGIN_RGB, PREDICTED_RGB};
use super::rerun_err;
use crate::error::Result;
use esd_core::annotation::{DissectionAnnotation, PointPx};
use esd_core::colormap::overlay_png;
use esd_core::metrics::{Metric, ab_metrics};
use esd_pipeline::frame::{ModelInputs, PredictedMap};
use esd_pipeline::{Episode, EventKind, FrameResult};
use esd_recording::messages::{ImagePayload, JointStateMsg};
use esd_report::report::WorstAt;

fn color(rgb: [u8; 3]) -> sdk::Color {
    sdk::Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

fn to_f32(points: &[PointPx]) -> Vec<[f32; 2]> {
    points.iter().map(|p| [p[0] as f32, p[1] as f32]).collect()
}

/// What a stream's entities show at the current time (`true`: data, `false`: cleared). An
/// entity a frame has nothing for is cleared once — the first time, or when its data goes — and
/// stays empty until it is logged again.
#[derive(Debug, Default)]
pub struct Shown(HashMap<EntityPath, bool>);

impl Shown {
    /// Logs `value` on `path` with `log`, or clears `path` when there is no value and it is not
    /// cleared already.
    pub fn log_or_clear<T>(
        &mut self,
        rec: &RecordingStream,
        path: impl Into<EntityPath>,
        value: Option<T>,
        log: impl FnOnce(&RecordingStream, &EntityPath, T) -> Result<()>,
    ) -> Result<()> {
        let path = path.into();
        match value {
            Some(v) => {
                log(rec, &path, v)?;
                self.0.insert(path, true);
            }
            None => {
                if self.0.get(&path) != Some(&false) {
                    rec.log(path.clone(), &sdk::Clear::flat())
                        .map_err(rerun_err)?;
                    self.0.insert(path, false);
                }
            }
        }
        Ok(())
    }
}

/// A frame as it is logged.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameImage {
    /// The recorded JPEG/PNG bytes, passed through.
    Recorded(Vec<u8>),
    /// Re-encoded (`--log-scale`, a corruption).
    Jpeg(Jpeg),
    /// Raw pixels (a raw recorded frame).
    Rgb(RgbImage),
    /// One H.264 sample of the view's `VideoStream` (its codec logged when the stream began),
    /// of frames at `size_px`.
    Video {
        sample: Vec<u8>,
        keyframe: bool,
        size_px: [u32; 2],
    },
}

impl FrameImage {
    /// What the replay logs of a frame as an image: the decoded frame re-encoded at `scale` when
    /// the workers kept it, else the recorded bytes, else the raw pixels, else a decoded video
    /// frame as JPEG (`None` when they do not decode).
    pub fn of(r: &FrameResult, scale: f32) -> Result<Option<FrameImage>> {
        Ok(match (&r.rgb, &r.image.payload) {
            (Some(rgb), _) => Some(FrameImage::Jpeg(Jpeg::encode(rgb, scale)?)),
            (None, ImagePayload::Compressed { data, .. }) => {
                Some(FrameImage::Recorded(data.clone()))
            }
            (None, ImagePayload::Raw { .. }) => r.image.to_rgb().ok().map(FrameImage::Rgb),
            (None, ImagePayload::Video { .. }) => match &r.pixels {
                Some(p) => Some(FrameImage::Jpeg(Jpeg::encode(p, scale)?)),
                None => None,
            },
        })
    }
}

/// The frame at the bottom of its view (draw order 0); a re-encoded one is scaled back onto
/// `frame_px` by its transform.
pub fn image(
    rec: &RecordingStream,
    path: &EntityPath,
    image: FrameImage,
    frame_px: [u32; 2],
) -> Result<()> {
    match image {
        FrameImage::Recorded(bytes) => rec.log(
            path.clone(),
            &sdk::EncodedImage::from_file_contents(bytes).with_draw_order(0.0),
        ),
        FrameImage::Jpeg(Jpeg { bytes, size_px }) => rec
            .log(
                path.clone(),
                &sdk::EncodedImage::from_file_contents(bytes).with_draw_order(0.0),
            )
            .and_then(|()| rec.log(path.clone(), &scale_onto(size_px, frame_px))),
        FrameImage::Rgb(rgb) => {
            let size = [rgb.width(), rgb.height()];
            rec.log(
                path.clone(),
                &sdk::Image::from_rgb24(rgb.into_raw(), size).with_draw_order(0.0),
            )
        }
        FrameImage::Video {
            sample,
            keyframe,
            size_px,
        } => rec
            .log(
                path.clone(),
                &sdk::VideoStream::update_fields()
                    .with_sample(sample)
                    .with_is_keyframe(keyframe),
            )
            .and_then(|()| {
                if size_px == frame_px {
                    Ok(())
                } else {
                    rec.log(path.clone(), &scale_onto(size_px, frame_px))
                }
            }),
    }
    .map_err(rerun_err)
}

/// The transform that draws an image of `size_px` over a frame of `frame_px`.
fn scale_onto(size_px: [u32; 2], frame_px: [u32; 2]) -> sdk::Transform3D {
    sdk::Transform3D::from_scale([
        frame_px[0] as f32 / size_px[0] as f32,
        frame_px[1] as f32 / size_px[1] as f32,
        1.0,
    ])
}

/// A confidence map (`values` on 0..`scale` at `size_px`, the model's resolution) as a JET
/// overlay with alpha from the confidence (an indexed PNG), scaled onto the frame.
pub fn overlay(
    rec: &RecordingStream,
    path: &EntityPath,
    values: &[f32],
    scale: f32,
    size_px: [u32; 2],
    frame_px: [u32; 2],
    opacity: f32,
) -> Result<()> {
    let png = overlay_png(values, scale, size_px)?;
    rec.log(
        path.clone(),
        &sdk::EncodedImage::new(png)
            .with_media_type(sdk::MediaType::PNG)
            .with_opacity(opacity)
            .with_draw_order(10.0),
    )
    .and_then(|()| rec.log(path.clone(), &scale_onto(size_px, frame_px)))
    .map_err(rerun_err)
}

/// Trajectories as lines through their points (red predicted, green ground truth).
pub fn trajectories(
    rec: &RecordingStream,
    path: &EntityPath,
    strips: &[Vec<PointPx>],
    rgb: [u8; 3],
    label: Option<&str>,
) -> Result<()> {
    let strips: Vec<Vec<[f32; 2]>> = strips.iter().map(|s| to_f32(s)).collect();
    let points: Vec<[f32; 2]> = strips.iter().flatten().copied().collect();
    let lines = sdk::LineStrips2D::new(strips)
        .with_colors([color(rgb)])
        .with_radii([2.0])
        .with_draw_order(20.0);
    let lines = match label {
        Some(l) => lines.with_labels([l]),
        None => lines,
    };
    rec.log(path.clone(), &lines)
        .and_then(|()| {
            rec.log(
                path.clone(),
                &sdk::Points2D::new(points)
                    .with_colors([color(rgb)])
                    .with_radii([3.5])
                    .with_draw_order(21.0),
            )
        })
        .map_err(rerun_err)
}

/// The annotated safety margins as closed yellow rings.
pub fn safety_margins(
    rec: &RecordingStream,
    path: &EntityPath,
    margins: &[Vec<PointPx>],
) -> Result<()> {
    let rings: Vec<Vec<[f32; 2]>> = margins
        .iter()
        .map(|m| {
            let mut ring = to_f32(m);
            ring.extend(ring.first().copied());
            ring
        })
        .collect();
    rec.log(
        path.clone(),
        &sdk::LineStrips2D::new(rings)
            .with_colors([color(MARGIN_RGB)])
            .with_radii([1.5])
            .with_draw_order(15.0),
    )
    .map_err(rerun_err)
}

/// A projected instrument tip, labelled.
pub fn tip(
    rec: &RecordingStream,
    path: &EntityPath,
    tip_px: PointPx,
    label: &str,
    rgb: [u8; 3],
) -> Result<()> {
    rec.log(
        path.clone(),
        &sdk::Points2D::new([[tip_px[0] as f32, tip_px[1] as f32]])
            .with_colors([color(rgb)])
            .with_radii([5.0])
            .with_labels([label])
            .with_draw_order(30.0),
    )
    .map_err(rerun_err)
}

/// An arm's joint positions, one curve per joint (a joint without a name is `joint_<k>`;
/// non-finite positions are not logged).
pub fn joints(rec: &RecordingStream, side: &str, joints: &JointStateMsg) -> Result<()> {
    for (k, position) in joints.position.iter().enumerate() {
        if !position.is_finite() {
            continue;
        }
        let path = match joints.name.get(k).filter(|n| !n.is_empty()) {
            Some(name) => layout::joint(side, name),
            None => layout::joint(side, &format!("joint_{k}")),
        };
        rec.log(path, &sdk::Scalars::single(*position))
            .map_err(rerun_err)?;
    }
    Ok(())
}

/// The error curves of a frame (one row per metric it has; NaN never logged).
pub fn metrics(rec: &RecordingStream, r: &FrameResult) -> Result<()> {
    for m in Metric::all() {
        if let (Some(path), Some(v)) = (layout::metric_path(m), m.of(&r.record)) {
            scalar(rec, path, v)?;
        }
    }
    Ok(())
}

/// B − A of a frame on the delta curves (A/B comparison).
pub fn deltas(rec: &RecordingStream, r: &FrameResult) -> Result<()> {
    let Some(b) = &r.compare else {
        return Ok(());
    };
    let d = esd_pipeline::compare::FrameDelta::of(&r.record, &b.record);
    for &m in ab_metrics() {
        if let Some(v) = d.get(m) {
            scalar(rec, layout::delta_curve(m).path, v)?;
        }
    }
    Ok(())
}

/// Model pair B's trajectory (blue, labelled B) and confidence overlay (logged by the same
/// function as A's), each logged or cleared.
pub fn compare_views(
    rec: &RecordingStream,
    shown: &mut Shown,
    r: &FrameResult,
    opacity: f32,
) -> Result<()> {
    let b = r.compare.as_deref();
    predictions(
        rec,
        shown,
        (layout::CONFIDENCE_B, layout::TRAJECTORY_B),
        b.and_then(|b| b.confidence.as_ref()),
        b.and_then(|b| b.trajectory_px.as_ref()),
        (layout::PREDICTED_B_RGB, "B"),
        [r.width, r.height],
        opacity,
    )
}

/// A model pair's predictions on `paths` (confidence overlay, trajectory), each logged or
/// cleared: the one code path of A's and B's overlays.
#[allow(clippy::too_many_arguments)]
fn predictions(
    rec: &RecordingStream,
    shown: &mut Shown,
    paths: (&str, &str),
    confidence: Option<&PredictedMap>,
    trajectory_px: Option<&Vec<PointPx>>,
    (rgb, label): ([u8; 3], &str),
    frame_px: [u32; 2],
    opacity: f32,
) -> Result<()> {
    shown.log_or_clear(rec, paths.0, confidence, |rec, p, m| {
        overlay(
            rec,
            p,
            &m.values,
            m.scale,
            [m.width, m.height],
            frame_px,
            opacity,
        )
    })?;
    shown.log_or_clear(rec, paths.1, trajectory_px, |rec, p, pts| {
        trajectories(rec, p, std::slice::from_ref(pts), rgb, Some(label))
    })
}

/// One value of a curve, if finite.
pub fn scalar(rec: &RecordingStream, path: impl Into<EntityPath>, value: f64) -> Result<()> {
    if value.is_finite() {
        rec.log(path, &sdk::Scalars::single(value))
            .map_err(rerun_err)?;
    }
    Ok(())
}

/// How loud an event is (one of the SDK's `TextLogLevel`s): a frame that could not be processed
/// is an error, the rest warnings.
pub fn level(kind: EventKind) -> &'static str {
    if kind.fails_frame() {
        TextLogLevel::ERROR
    } else {
        TextLogLevel::WARN
    }
}

/// Sets the stream's time to a frame (both timelines).
pub fn set_frame_time(rec: &RecordingStream, frame: u64, log_time_ns: u64) {
    rec.set_time_sequence("frame", frame as i64);
    rec.set_timestamp_nanos_since_epoch("capture_time", log_time_ns as i64);
}

/// An episode: one row of the event log at its start, and its span on its kind's 0/1 curve
/// (0 just before, 1 from start to end, 0 just after). Leaves the stream's time at the
/// episode's end: the caller sets it back.
pub fn episode(rec: &RecordingStream, ep: &Episode) -> Result<()> {
    set_frame_time(rec, ep.start_frame, ep.start_ns);
    rec.log(
        layout::EVENTS,
        &sdk::TextLog::new(format!("[{:?}] {}", ep.kind, ep.message)).with_level(level(ep.kind)),
    )
    .map_err(rerun_err)?;
    let path = layout::episodes(ep.kind);
    rec.log_static(
        path.as_str(),
        &sdk::SeriesLines::new().with_names([ep.kind.describe()]),
    )
    .map_err(rerun_err)?;
    let before = ep
        .start_frame
        .checked_sub(1)
        .map(|f| (f, ep.start_ns.saturating_sub(1), 0.0));
    let points = before.into_iter().chain([
        (ep.start_frame, ep.start_ns, 1.0),
        (ep.end_frame, ep.end_ns, 1.0),
        (ep.end_frame + 1, ep.end_ns.saturating_add(1), 0.0),
    ]);
    for (frame, ns, v) in points {
        set_frame_time(rec, frame, ns);
        rec.log(path.as_str(), &sdk::Scalars::single(v))
            .map_err(rerun_err)?;
    }
    Ok(())
}

/// The steps of the `worst` timeline: every listed frame, metric by metric, worst first, as
/// `(step, metric, rank from 0, frame)`.
pub fn worst_steps(
    worst: &BTreeMap<Metric, Vec<WorstAt>>,
) -> impl Iterator<Item = (i64, Metric, usize, &WorstAt)> {
    worst
        .iter()
        .flat_map(|(m, frames)| {
            frames
                .iter()
                .enumerate()
                .map(move |(rank, w)| (*m, rank, w))
        })
        .enumerate()
        .map(|(step, (m, rank, w))| (step as i64, m, rank, w))
}

/// The worst frames of each metric: one row each at its frame, ranked by severity on the
/// `worst` timeline. Leaves the stream's time at the last row.
pub fn worst_frames(rec: &RecordingStream, worst: &BTreeMap<Metric, Vec<WorstAt>>) -> Result<()> {
    for (step, metric, rank, w) in worst_steps(worst) {
        set_frame_time(rec, w.frame, w.log_time_ns);
        rec.set_time_sequence(layout::WORST_TIMELINE, step);
        rec.log(
            layout::WORST,
            &sdk::TextLog::new(format!(
                "{} #{}: {:.3} at frame {}{}",
                metric.header(),
                rank + 1,
                w.value,
                w.frame,
                w.clip
                    .as_ref()
                    .map_or_else(String::new, |c| format!(" ({c})"))
            ))
            .with_level(TextLogLevel::INFO),
        )
        .map_err(rerun_err)?;
    }
    rec.disable_timeline(layout::WORST_TIMELINE);
    Ok(())
}

/// A problem of the recording found while reading, in the event log.
pub fn recording_problem(rec: &RecordingStream, problem: &str) -> Result<()> {
    rec.log(
        layout::EVENTS,
        &sdk::TextLog::new(format!("[recording] {problem}")).with_level(TextLogLevel::WARN),
    )
    .map_err(rerun_err)
}

/// A model input as an image.
pub fn input(rec: &RecordingStream, path: &EntityPath, image: &RgbImage) -> Result<()> {
    rec.log(
        path.clone(),
        &sdk::Image::from_rgb24(image.as_raw().clone(), [image.width(), image.height()]),
    )
    .map_err(rerun_err)
}

/// The model inputs of a frame: the trajectory model's frames on `trajectory_paths` (oldest
/// first, named from its card), the confidence model's input.
pub fn inputs(
    rec: &RecordingStream,
    shown: &mut Shown,
    trajectory_paths: &[String],
    inputs: Option<&ModelInputs>,
) -> Result<()> {
    for (k, path) in trajectory_paths.iter().enumerate() {
        let frame = inputs.and_then(|i| i.trajectory.get(k));
        shown.log_or_clear(rec, path.as_str(), frame, |rec, p, img| input(rec, p, img))?;
    }
    shown.log_or_clear(
        rec,
        layout::INPUT_CONFIDENCE,
        inputs.map(|i| &i.confidence),
        input,
    )
}

/// The paths of the views every recording of a frame has.
pub struct FramePaths<'a> {
    pub image: &'a str,
    pub confidence: &'a str,
    pub trajectory_predicted: &'a str,
    pub trajectory_gt: &'a str,
}

/// The frame and what both models and the ground truth drew on it: the frame, the predicted
/// overlay, the predicted and annotated trajectories (each logged, or cleared when absent).
pub fn frame_views(
    rec: &RecordingStream,
    shown: &mut Shown,
    paths: &FramePaths<'_>,
    r: &FrameResult,
    image: Option<FrameImage>,
    opacity: f32,
) -> Result<()> {
    let frame_px = [r.width, r.height];
    shown.log_or_clear(rec, paths.image, image, |rec, p, img| {
        self::image(rec, p, img, frame_px)
    })?;
    predictions(
        rec,
        shown,
        (paths.confidence, paths.trajectory_predicted),
        r.confidence.as_ref(),
        r.trajectory_px.as_ref(),
        (PREDICTED_RGB, "predicted"),
        frame_px,
        opacity,
    )?;
    shown.log_or_clear(
        rec,
        paths.trajectory_gt,
        r.annotation.as_ref(),
        |rec, p, ann: &DissectionAnnotation| {
            trajectories(rec, p, &ann.trajectories, GROUND_TRUTH_RGB, None)
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_are_errors_and_the_rest_warnings() {
        // The bug: levels decided by matching strings ("ERROR"), so a renamed level went unseen.
        for kind in [EventKind::Decode, EventKind::Model] {
            assert_eq!(level(kind), TextLogLevel::ERROR, "{kind:?}");
        }
        for kind in [
            EventKind::Annotation,
            EventKind::AdeOverThreshold,
            EventKind::MaeOverThreshold,
            EventKind::TipOutsideMargin,
            EventKind::TipLowConfidence,
            EventKind::Recording,
        ] {
            assert_eq!(level(kind), TextLogLevel::WARN, "{kind:?}");
        }
    }
}
