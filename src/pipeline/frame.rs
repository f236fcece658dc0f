//! The work of one frame in a worker: decode, (corrupt), preprocess, both models, the GT map, the
//! metrics, the tip's confidence and the frame's events. A bad frame becomes events, not a crash.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use geo::{Contains, Coord, LineString, Point, Polygon};
use image::RgbImage;
use serde::Serialize;

use crate::annotation::validate;
use crate::annotation::{DissectionAnnotation, PointPx};
use crate::corrupt::{Corruption, Severity, corrupt};
use crate::ground_truth::{ConfidenceMap, GtOptions, GtSource, RenderOn, frame_ground_truth};
use crate::metrics::{FrameRecord, confidence_errors, trajectory_metrics};
use crate::model::card::TrajectoryCard;
use crate::model::preprocess::{normalize_into, resize_bilinear, to_image_px};
use crate::model::{InferenceError, ModelPair};
use crate::recording::assemble::Frame;
use crate::recording::messages::{ImageMsg, JointStateMsg};

/// What a frame's processing checks and keeps.
#[derive(Debug, Clone)]
pub struct FrameOptions {
    pub gt: GtOptions,
    /// An event when the trajectory ADE (image pixels) is above this.
    pub fail_ade_px: Option<f64>,
    /// An event when the confidence MAE (0..255) is above this.
    pub fail_mae: Option<f64>,
    /// An event when the predicted confidence at the knife tip is below this (0..1).
    pub tip_min_confidence: f64,
    /// Keep the resized model inputs (for `--log-inputs`).
    pub keep_inputs: bool,
    /// Keep the decoded frame (re-encoding for `--log-scale` or a corruption).
    pub keep_rgb: bool,
    /// A corruption applied to every frame (and its context frames) before the models.
    pub corrupt: Option<(Corruption, Severity, u64)>,
}

impl Default for FrameOptions {
    fn default() -> Self {
        FrameOptions {
            gt: GtOptions::default(),
            fail_ade_px: None,
            fail_mae: None,
            tip_min_confidence: 0.3,
            keep_inputs: false,
            keep_rgb: false,
            corrupt: None,
        }
    }
}

/// What a frame's event is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The image could not be decoded (the frame failed).
    Decode,
    /// A model failed or gave non-finite values (the frame failed).
    Model,
    /// The annotation has a problem (the map is rendered from what is usable).
    Annotation,
    /// ADE above `--fail-ade`.
    AdeOverThreshold,
    /// MAE above `--fail-mae`.
    MaeOverThreshold,
    /// The knife tip is outside every annotated safety margin.
    TipOutsideMargin,
    /// The predicted confidence at the knife tip is below the threshold.
    TipLowConfidence,
    /// A problem of the recording (damaged data, out-of-order times) found while reading.
    Recording,
}

impl EventKind {
    /// Whether the frame could not be processed (counted; the run's exit code is non-zero).
    pub fn fails_frame(self) -> bool {
        matches!(self, EventKind::Decode | EventKind::Model)
    }

    pub fn level(self) -> &'static str {
        match self {
            EventKind::Decode | EventKind::Model => "ERROR",
            _ => "WARN",
        }
    }
}

/// One event of a frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    pub kind: EventKind,
    pub message: String,
}

/// Per-stage time of one frame (nanoseconds of this worker's thread).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StageTimes {
    pub decode_ns: u64,
    pub preprocess_ns: u64,
    pub trajectory_ns: u64,
    pub confidence_ns: u64,
    pub gt_ns: u64,
    pub metrics_ns: u64,
}

impl StageTimes {
    pub fn add(&mut self, other: &StageTimes) {
        self.decode_ns += other.decode_ns;
        self.preprocess_ns += other.preprocess_ns;
        self.trajectory_ns += other.trajectory_ns;
        self.confidence_ns += other.confidence_ns;
        self.gt_ns += other.gt_ns;
        self.metrics_ns += other.metrics_ns;
    }

    pub fn total_ns(&self) -> u64 {
        self.decode_ns
            + self.preprocess_ns
            + self.trajectory_ns
            + self.confidence_ns
            + self.gt_ns
            + self.metrics_ns
    }
}

/// A predicted confidence map: the raw model output at the model's resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedMap {
    pub width: u32,
    pub height: u32,
    /// Raw regression on the 0..`scale` range (not clamped).
    pub values: Vec<f32>,
    pub scale: f32,
}

/// The model inputs of a frame as images (what `--log-inputs` shows).
#[derive(Debug, Clone)]
pub struct ModelInputs {
    /// Oldest first.
    pub trajectory: Vec<Arc<RgbImage>>,
    pub confidence: RgbImage,
}

/// Everything the sink needs about one processed frame.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// Metrics (and the frame index and clip) as the reports carry them.
    pub record: FrameRecord,
    pub log_time_ns: u64,
    pub image_index: u64,
    pub width: u32,
    pub height: u32,
    pub image: Arc<ImageMsg>,
    /// The decoded (and corrupted) frame, when kept.
    pub rgb: Option<RgbImage>,
    /// The predicted trajectory in image pixels.
    pub trajectory_px: Option<Vec<PointPx>>,
    pub confidence: Option<PredictedMap>,
    /// Ground truth at the confidence model's resolution.
    pub gt_map: Option<ConfidenceMap>,
    pub gt_source: Option<GtSource>,
    /// The annotation scaled to the image.
    pub annotation: Option<DissectionAnnotation>,
    /// Projected tips (left = grasper, right = knife), image pixels.
    pub tip_left_px: Option<PointPx>,
    pub tip_right_px: Option<PointPx>,
    /// Predicted confidence (0..1) at the knife tip.
    pub tip_confidence: Option<f64>,
    pub joints_left: Option<Arc<JointStateMsg>>,
    pub joints_right: Option<Arc<JointStateMsg>>,
    pub events: Vec<Event>,
    pub inputs: Option<ModelInputs>,
    pub times: StageTimes,
}

impl FrameResult {
    /// The frame could not be processed (a decode or model failure).
    pub fn failed(&self) -> bool {
        self.events.iter().any(|e| e.kind.fails_frame())
    }
}

/// Resized trajectory-model frames shared by the workers, keyed by the frame's log time (a
/// frame's context was usually some other worker's current frame a second earlier).
#[derive(Debug, Default)]
pub struct ContextCache {
    frames: Mutex<BTreeMap<u64, Arc<RgbImage>>>,
    /// Entries older than the newest minus this are dropped.
    horizon_ns: u64,
}

impl ContextCache {
    pub fn new(horizon_ns: u64) -> ContextCache {
        ContextCache {
            frames: Mutex::new(BTreeMap::new()),
            horizon_ns,
        }
    }

    fn get(&self, log_time_ns: u64) -> Option<Arc<RgbImage>> {
        self.frames.lock().ok()?.get(&log_time_ns).cloned()
    }

    fn insert(&self, log_time_ns: u64, image: Arc<RgbImage>) {
        if let Ok(mut frames) = self.frames.lock() {
            frames.insert(log_time_ns, image);
            let newest = *frames.keys().next_back().expect("just inserted");
            let keep_from = newest.saturating_sub(self.horizon_ns);
            *frames = frames.split_off(&keep_from);
        }
    }
}

/// A worker's state: its models and the shared context cache.
pub struct Processor {
    pub models: ModelPair,
    cache: Arc<ContextCache>,
    options: Arc<FrameOptions>,
}

fn elapsed_ns(t: Instant) -> u64 {
    t.elapsed().as_nanos() as u64
}

impl Processor {
    pub fn new(
        models: ModelPair,
        cache: Arc<ContextCache>,
        options: Arc<FrameOptions>,
    ) -> Processor {
        Processor {
            models,
            cache,
            options,
        }
    }

    /// The context offsets (seconds before the frame, oldest first) the trajectory model needs.
    pub fn context_offsets_s(card: &TrajectoryCard) -> Vec<f64> {
        (1..card.frames)
            .rev()
            .map(|k| k as f64 * card.frame_interval_s)
            .collect()
    }

    /// Decodes an image and applies the corruption, seeded by the image's own log time (so a
    /// frame gets the same noise as current frame and as another frame's context).
    fn decode(
        image: &ImageMsg,
        log_time_ns: u64,
        corruption: Option<(Corruption, Severity, u64)>,
    ) -> Result<RgbImage, String> {
        let rgb = image.to_rgb()?;
        Ok(match corruption {
            Some((c, s, seed)) => corrupt(
                &rgb,
                c,
                s,
                seed ^ log_time_ns.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            ),
            None => rgb,
        })
    }

    /// Processes one frame with the run's options (and its corruption, if any).
    pub fn process(&mut self, frame: Frame) -> FrameResult {
        let corruption = self.options.corrupt;
        self.process_with(frame, corruption, true)
    }

    /// Processes one frame under `corruption` (the robustness protocol runs many per frame);
    /// `share_context` uses the workers' shared cache of resized context frames (only right
    /// when every frame of the run gets the same corruption).
    pub fn process_with(
        &mut self,
        frame: Frame,
        corruption: Option<(Corruption, Severity, u64)>,
        share_context: bool,
    ) -> FrameResult {
        let opts = Arc::clone(&self.options);
        let mut times = StageTimes::default();
        let mut events = Vec::new();
        let mut result = FrameResult {
            record: FrameRecord {
                frame: frame.index,
                clip: frame.annotation.as_ref().and_then(|a| a.clip.clone()),
                trajectory: None,
                confidence: None,
            },
            log_time_ns: frame.log_time_ns,
            image_index: frame.image_index,
            width: frame.width,
            height: frame.height,
            image: Arc::clone(&frame.image),
            rgb: None,
            trajectory_px: None,
            confidence: None,
            gt_map: None,
            gt_source: None,
            annotation: frame
                .annotation
                .as_ref()
                .map(|a| a.scaled_to(frame.width, frame.height)),
            tip_left_px: None,
            tip_right_px: None,
            tip_confidence: None,
            joints_left: frame.joints_left.clone(),
            joints_right: frame.joints_right.clone(),
            events: Vec::new(),
            inputs: None,
            times,
        };
        if let Some(camera) = &frame.camera {
            result.tip_left_px = frame
                .tip_left
                .as_ref()
                .and_then(|t| camera.project_to_image_px(t.position_m));
            result.tip_right_px = frame
                .tip_right
                .as_ref()
                .and_then(|t| camera.project_to_image_px(t.position_m));
        }

        let t = Instant::now();
        let rgb = match Self::decode(&frame.image, frame.log_time_ns, corruption) {
            Ok(rgb) => rgb,
            Err(e) => {
                events.push(Event {
                    kind: EventKind::Decode,
                    message: format!("image not decoded: {e}"),
                });
                result.events = events;
                return result;
            }
        };
        times.decode_ns += elapsed_ns(t);

        // The confidence model.
        let ccard = &self.models.confidence_card;
        let t = Instant::now();
        let conf_img = resize_bilinear(&rgb, ccard.width, ccard.height);
        let mut conf_input = vec![0.0f32; 3 * (ccard.width * ccard.height) as usize];
        normalize_into(&conf_img, &ccard.normalization, &mut conf_input);
        times.preprocess_ns += elapsed_ns(t);
        let t = Instant::now();
        match self.models.confidence.run(&conf_input) {
            Ok(values) => {
                result.confidence = Some(PredictedMap {
                    width: ccard.width,
                    height: ccard.height,
                    values,
                    scale: ccard.scale,
                })
            }
            Err(e) => events.push(model_event("confidence", &e)),
        }
        times.confidence_ns += elapsed_ns(t);

        // The trajectory model: this frame and its context frames, resized once and shared.
        let tcard = &self.models.trajectory_card;
        let t = Instant::now();
        let mut ctx_decode_ns = 0;
        let current = Arc::new(resize_bilinear(&rgb, tcard.width, tcard.height));
        if share_context {
            self.cache.insert(frame.log_time_ns, Arc::clone(&current));
        }
        let mut stack: Vec<Arc<RgbImage>> = Vec::with_capacity(tcard.frames);
        for ctx in frame
            .context
            .iter()
            .rev()
            .take(tcard.frames.saturating_sub(1))
            .rev()
        {
            let cached = if share_context {
                self.cache.get(ctx.log_time_ns)
            } else {
                None
            };
            let resized = match cached {
                Some(r) => r,
                None => {
                    let d = Instant::now();
                    let decoded = Self::decode(&ctx.image, ctx.log_time_ns, corruption);
                    ctx_decode_ns += elapsed_ns(d);
                    match decoded {
                        Ok(img) => {
                            let r = Arc::new(resize_bilinear(&img, tcard.width, tcard.height));
                            if share_context {
                                self.cache.insert(ctx.log_time_ns, Arc::clone(&r));
                            }
                            r
                        }
                        Err(e) => {
                            events.push(Event {
                                kind: EventKind::Decode,
                                message: format!(
                                    "context frame at {} ns not decoded: {e}",
                                    ctx.log_time_ns
                                ),
                            });
                            Arc::clone(&current)
                        }
                    }
                }
            };
            stack.push(resized);
        }
        while stack.len() + 1 < tcard.frames {
            stack.insert(
                0,
                stack
                    .first()
                    .cloned()
                    .unwrap_or_else(|| Arc::clone(&current)),
            );
        }
        stack.push(Arc::clone(&current));
        let plane = 3 * (tcard.width * tcard.height) as usize;
        let mut traj_input = vec![0.0f32; plane * tcard.frames];
        for (img, chunk) in stack.iter().zip(traj_input.chunks_mut(plane)) {
            normalize_into(img, &tcard.normalization, chunk);
        }
        // Context decodes are decoding, not preprocessing.
        times.decode_ns += ctx_decode_ns;
        times.preprocess_ns += elapsed_ns(t).saturating_sub(ctx_decode_ns);
        let t = Instant::now();
        match self.models.trajectory.run(&traj_input) {
            Ok(values) => {
                let pts: Vec<PointPx> = values
                    .chunks_exact(2)
                    .map(|p| [f64::from(p[0]), f64::from(p[1])])
                    .collect();
                result.trajectory_px = Some(to_image_px(
                    &pts,
                    tcard.width,
                    tcard.height,
                    frame.width,
                    frame.height,
                ));
            }
            Err(e) => events.push(model_event("trajectory", &e)),
        }
        times.trajectory_ns += elapsed_ns(t);

        // Ground truth at the confidence model's resolution, and the metrics.
        let t = Instant::now();
        if let Some(ann) = &frame.annotation {
            for problem in validate(ann) {
                events.push(Event {
                    kind: EventKind::Annotation,
                    message: problem.to_string(),
                });
            }
        }
        if let Some((map, source)) = frame_ground_truth(
            frame.annotation.as_deref(),
            frame.gt_confidence.as_deref(),
            ccard.width,
            ccard.height,
            &opts.gt,
            RenderOn::ThisThread,
        ) {
            result.gt_map = Some(map);
            result.gt_source = Some(source);
        }
        times.gt_ns += elapsed_ns(t);

        let t = Instant::now();
        if let (Some(pred), Some(ann)) = (&result.trajectory_px, &result.annotation)
            && let Ok(m) = trajectory_metrics(pred, &ann.trajectories, frame.width, frame.height)
        {
            if let Some(limit) = opts.fail_ade_px
                && m.image_px.ade > limit
            {
                events.push(Event {
                    kind: EventKind::AdeOverThreshold,
                    message: format!("ADE {:.1} px > {limit} px", m.image_px.ade),
                });
            }
            result.record.trajectory = Some(m);
        }
        if let (Some(pred), Some(gt)) = (&result.confidence, &result.gt_map)
            && let Ok(c) = confidence_errors(&pred.values, pred.width, pred.height, gt)
        {
            if let Some(limit) = opts.fail_mae
                && c.mae > limit
            {
                events.push(Event {
                    kind: EventKind::MaeOverThreshold,
                    message: format!("MAE {:.1} > {limit}", c.mae),
                });
            }
            result.record.confidence = Some(c);
        }
        if let Some(tip) = result.tip_right_px {
            if let Some(pred) = &result.confidence {
                let conf = sample_map(pred, tip, frame.width, frame.height);
                if let Some(c) = conf
                    && c < opts.tip_min_confidence
                {
                    events.push(Event {
                        kind: EventKind::TipLowConfidence,
                        message: format!(
                            "knife tip confidence {c:.2} < {}",
                            opts.tip_min_confidence
                        ),
                    });
                }
                result.tip_confidence = conf;
            }
            if let Some(ann) = &result.annotation
                && !ann.safety_margins.is_empty()
                && !inside_any(tip, &ann.safety_margins)
            {
                events.push(Event {
                    kind: EventKind::TipOutsideMargin,
                    message: format!(
                        "knife tip ({:.0}, {:.0}) is outside the safety margin",
                        tip[0], tip[1]
                    ),
                });
            }
        }
        times.metrics_ns += elapsed_ns(t);

        if opts.keep_inputs {
            result.inputs = Some(ModelInputs {
                trajectory: stack,
                confidence: conf_img,
            });
        }
        if opts.keep_rgb {
            result.rgb = Some(rgb);
        }
        result.events = events;
        result.times = times;
        result
    }
}

fn model_event(which: &str, e: &InferenceError) -> Event {
    Event {
        kind: EventKind::Model,
        message: format!("{which} model: {e}"),
    }
}

/// The predicted confidence (0..1, clamped) at image pixel `p` (nearest model pixel); `None`
/// outside the frame.
fn sample_map(map: &PredictedMap, p: PointPx, image_w: u32, image_h: u32) -> Option<f64> {
    if !(p[0] >= 0.0 && p[1] >= 0.0 && p[0] < f64::from(image_w) && p[1] < f64::from(image_h)) {
        return None;
    }
    let x = ((p[0] * f64::from(map.width) / f64::from(image_w)) as u32).min(map.width - 1);
    let y = ((p[1] * f64::from(map.height) / f64::from(image_h)) as u32).min(map.height - 1);
    let v = map.values[(y * map.width + x) as usize];
    Some((f64::from(v) / f64::from(map.scale)).clamp(0.0, 1.0))
}

fn inside_any(p: PointPx, polygons: &[Vec<PointPx>]) -> bool {
    let point = Point::new(p[0], p[1]);
    polygons.iter().filter(|poly| poly.len() >= 3).any(|poly| {
        let ring: LineString<f64> = poly.iter().map(|q| Coord { x: q[0], y: q[1] }).collect();
        Polygon::new(ring, vec![]).contains(&point)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tips_inside_and_outside_a_margin() {
        let square = vec![vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]];
        assert!(inside_any([5.0, 5.0], &square));
        assert!(!inside_any([15.0, 5.0], &square));
        assert!(!inside_any([5.0, 5.0], &[vec![[0.0, 0.0], [1.0, 1.0]]]));
    }

    #[test]
    fn the_map_is_sampled_at_the_tip_in_model_pixels() {
        let mut values = vec![0.0; 4];
        values[3] = 510.0; // bottom right, beyond the scale: clamped to 1
        values[1] = 127.5;
        let map = PredictedMap {
            width: 2,
            height: 2,
            values,
            scale: 255.0,
        };
        assert_eq!(sample_map(&map, [150.0, 150.0], 200, 200), Some(1.0));
        assert_eq!(sample_map(&map, [150.0, 10.0], 200, 200), Some(0.5));
        assert_eq!(sample_map(&map, [10.0, 10.0], 200, 200), Some(0.0));
        assert_eq!(sample_map(&map, [-1.0, 10.0], 200, 200), None);
        assert_eq!(sample_map(&map, [f64::NAN, 10.0], 200, 200), None);
    }

    #[test]
    fn the_context_cache_drops_old_frames() {
        let cache = ContextCache::new(10);
        let img = Arc::new(RgbImage::new(1, 1));
        for t in [0, 5, 12, 30] {
            cache.insert(t, Arc::clone(&img));
        }
        assert!(cache.get(0).is_none() && cache.get(12).is_none());
        assert!(cache.get(30).is_some());
    }
}
