//! The work of one frame in a worker: decode, (corrupt), preprocess, both models, the GT map, the
//! metrics, the tip's confidence and the frame's events. A bad frame becomes events, not a crash.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use geo::{Contains, Coord, LineString, Point, Polygon};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use esd_core::annotation::{DissectionAnnotation, PointPx};
use esd_core::cpu_clock::ThreadCpu;
use esd_core::ground_truth::{ConfidenceMap, GtOptions, GtSource, RenderOn, frame_ground_truth};
use esd_core::metrics::{
    ConfidenceErrors, FrameRecord, TrajectoryMetrics, confidence_errors, trajectory_metrics,
};
use esd_corrupt::{Corruption, Severity, corrupt};
use esd_image::resize_bilinear;
use esd_model::card::{ConfidenceCard, TrajectoryCard};
use esd_model::preprocess::{planes_of, to_image_px};
use esd_model::{InferenceError, ModelPair};
use esd_recording::assemble::Frame;
use esd_recording::messages::{ImageMsg, JointStateMsg, PixelError};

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
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    strum::IntoStaticStr,
    strum::EnumIter,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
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
}

/// One event of a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub kind: EventKind,
    pub message: String,
    /// The measured value of the condition (tip confidence, ADE px, MAE), when it has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
}

impl Event {
    pub fn new(kind: EventKind, message: String) -> Event {
        Event {
            kind,
            message,
            value: None,
        }
    }

    pub fn with_value(mut self, value: f64) -> Event {
        self.value = Some(value);
        self
    }
}

/// Per-stage time of one frame: CPU nanoseconds of the worker's thread ([`ThreadCpu`]).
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
    pub width: u32,
    pub height: u32,
    pub image: Arc<ImageMsg>,
    /// A video frame's decoded pixels (shared with the reader, not copied).
    pub pixels: Option<Arc<RgbImage>>,
    /// The decoded (and corrupted) frame, when kept (a video frame's is `pixels` itself).
    pub rgb: Option<Arc<RgbImage>>,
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
    pub joints_left: Option<Arc<JointStateMsg>>,
    pub joints_right: Option<Arc<JointStateMsg>>,
    pub events: Vec<Event>,
    pub inputs: Option<ModelInputs>,
    pub times: StageTimes,
    /// What model pair B gave, in an A/B comparison.
    pub compare: Option<Box<CompareResult>>,
}

/// What model pair B of an A/B comparison gave on a frame.
#[derive(Debug, Clone)]
pub struct CompareResult {
    /// B's metrics (the frame and clip are A's).
    pub record: FrameRecord,
    /// B's predicted trajectory in image pixels.
    pub trajectory_px: Option<Vec<PointPx>>,
    pub confidence: Option<PredictedMap>,
}

/// Model pair B of an A/B comparison, with its own cache of resized context frames.
pub struct ComparePair {
    pub models: ModelPair,
    pub cache: Arc<ContextCache>,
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
    /// Model pair B, run on the same frames (A/B comparison).
    compare: Option<ComparePair>,
}

/// Stage 1: the frame decoded (and corrupted), and the trajectory model's frames at its input size.
struct Decoded {
    /// The models' frame: a JPEG decoded at the DCT reduction that still covers every model input.
    rgb: Arc<RgbImage>,
    /// The frame at its own size, when the output needs its pixels (`keep_rgb`).
    full: Option<Arc<RgbImage>>,
    /// The trajectory model's frames, oldest first, this frame last.
    trajectory_frames: Vec<Arc<RgbImage>>,
    /// Context frames that could not be decoded (this frame stands in for them).
    events: Vec<Event>,
    decode_ns: u64,
    resize_ns: u64,
}

/// Stage 2: the confidence model on the frame.
struct ConfidenceOut {
    map: Option<PredictedMap>,
    input: RgbImage,
    event: Option<Event>,
    preprocess_ns: u64,
    infer_ns: u64,
}

/// Stage 3: the trajectory model on the frame and its context.
struct TrajectoryOut {
    points_px: Option<Vec<PointPx>>,
    event: Option<Event>,
    preprocess_ns: u64,
    infer_ns: u64,
}

/// Stage 4: the frame's ground truth at the confidence model's resolution.
struct GroundTruthOut {
    map: Option<ConfidenceMap>,
    source: Option<GtSource>,
    events: Vec<Event>,
    gt_ns: u64,
}

/// Stage 5: the metrics against the ground truth and the checks of the frame.
struct Checks {
    trajectory: Option<TrajectoryMetrics>,
    confidence: Option<ConfidenceErrors>,
    tip_confidence: Option<f64>,
    events: Vec<Event>,
    metrics_ns: u64,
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
            compare: None,
        }
    }

    /// Runs model pair B on every frame too (A/B comparison).
    pub fn with_compare(mut self, compare: Option<ComparePair>) -> Processor {
        self.compare = compare;
        self
    }

    /// The context offsets (seconds before the frame, oldest first) the trajectory model needs.
    pub fn context_offsets_s(card: &TrajectoryCard) -> Vec<f64> {
        (1..card.frames)
            .rev()
            .map(|k| k as f64 * card.frame_interval_s)
            .collect()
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
        let (tip_left_px, tip_right_px) = project_tips(&frame);
        let mut result = FrameResult {
            record: FrameRecord {
                frame: frame.index,
                clip: frame.annotation.as_ref().and_then(|a| a.clip.clone()),
                trajectory: None,
                confidence: None,
                tip_confidence: None,
            },
            log_time_ns: frame.log_time_ns,
            width: frame.width,
            height: frame.height,
            image: Arc::clone(&frame.image),
            pixels: frame.pixels.clone(),
            rgb: None,
            trajectory_px: None,
            confidence: None,
            gt_map: None,
            gt_source: None,
            annotation: frame
                .annotation
                .as_ref()
                .map(|a| a.scaled_to(frame.width, frame.height)),
            tip_left_px,
            tip_right_px,
            joints_left: frame.joints_left.clone(),
            joints_right: frame.joints_right.clone(),
            events: Vec::new(),
            inputs: None,
            times: StageTimes::default(),
            compare: None,
        };
        let covering = self.model_input_px();
        let decoded = match self.decode(&frame, corruption, share_context, covering) {
            Ok(d) => d,
            Err((event, decode_ns)) => {
                result.events.push(event);
                result.times.decode_ns = decode_ns;
                return result;
            }
        };
        let confidence = run_confidence(&mut self.models, &decoded.rgb);
        let trajectory = run_trajectory(&mut self.models, &decoded.trajectory_frames, &frame);
        let gt = ground_truth(&frame, &self.models.confidence_card, &self.options.gt);
        let checks = check(&self.options, &result, &confidence, &trajectory, &gt);

        result.times = StageTimes {
            decode_ns: decoded.decode_ns,
            preprocess_ns: decoded.resize_ns + confidence.preprocess_ns + trajectory.preprocess_ns,
            trajectory_ns: trajectory.infer_ns,
            confidence_ns: confidence.infer_ns,
            gt_ns: gt.gt_ns,
            metrics_ns: checks.metrics_ns,
        };
        if let Some(b) = self.compare.as_mut() {
            // B on the same decoded frame and ground truth (rendered again only when B's
            // confidence model has another resolution); B's events are A's, not repeated.
            let stack = trajectory_stack(
                &b.models.trajectory_card,
                &b.cache,
                &decoded.rgb,
                &frame,
                corruption,
                share_context,
                covering,
            );
            let b_confidence = run_confidence(&mut b.models, &decoded.rgb);
            let b_trajectory = run_trajectory(&mut b.models, &stack.frames, &frame);
            let card = &b.models.confidence_card;
            let a_card = &self.models.confidence_card;
            let own_gt = ((card.width, card.height) != (a_card.width, a_card.height))
                .then(|| ground_truth(&frame, card, &self.options.gt));
            let b_gt = own_gt.as_ref().unwrap_or(&gt);
            let b_checks = check(&self.options, &result, &b_confidence, &b_trajectory, b_gt);
            let t = &mut result.times;
            t.decode_ns += stack.decode_ns;
            t.preprocess_ns +=
                stack.resize_ns + b_confidence.preprocess_ns + b_trajectory.preprocess_ns;
            t.trajectory_ns += b_trajectory.infer_ns;
            t.confidence_ns += b_confidence.infer_ns;
            t.gt_ns += own_gt.as_ref().map_or(0, |g| g.gt_ns);
            t.metrics_ns += b_checks.metrics_ns;
            result.compare = Some(Box::new(CompareResult {
                record: FrameRecord {
                    frame: result.record.frame,
                    clip: result.record.clip.clone(),
                    trajectory: b_checks.trajectory,
                    confidence: b_checks.confidence,
                    tip_confidence: b_checks.tip_confidence,
                },
                trajectory_px: b_trajectory.points_px,
                confidence: b_confidence.map,
            }));
        }
        result.events.extend(decoded.events);
        result.events.extend(confidence.event);
        result.events.extend(trajectory.event);
        result.events.extend(gt.events);
        result.events.extend(checks.events);
        result.record.trajectory = checks.trajectory;
        result.record.confidence = checks.confidence;
        result.record.tip_confidence = checks.tip_confidence;
        result.trajectory_px = trajectory.points_px;
        result.confidence = confidence.map;
        result.gt_map = gt.map;
        result.gt_source = gt.source;
        if self.options.keep_inputs {
            result.inputs = Some(ModelInputs {
                trajectory: decoded.trajectory_frames,
                confidence: confidence.input,
            });
        }
        result.rgb = decoded.full;
        result
    }

    /// Stage 1: decodes the frame and gives the trajectory model its frames (this one and its
    /// context, resized once and shared between workers through the cache). A frame that does
    /// not decode fails (its event and the time spent); a context frame that does not decode is
    /// an event, and this frame stands in for it. A JPEG is decoded at the reduction that still
    /// covers `covering` ([`Processor::model_input_px`]).
    fn decode(
        &self,
        frame: &Frame,
        corruption: Option<(Corruption, Severity, u64)>,
        share_context: bool,
        covering: (u32, u32),
    ) -> Result<Decoded, (Event, u64)> {
        let t = ThreadCpu::start();
        let failed = |e: PixelError, t: ThreadCpu| {
            let event = Event::new(EventKind::Decode, format!("image not decoded: {e}"));
            (event, t.elapsed_ns())
        };
        let decoded = decode_image(
            &frame.image,
            frame.pixels.as_ref(),
            frame.log_time_ns,
            corruption,
            covering,
        )
        .map_err(|e| failed(e, t))?;
        // The output's pixels are the frame's own: a reduced JPEG is decoded again in full.
        let full = match self.options.keep_rgb {
            false => None,
            true if decoded.reduction == 1 => Some(Arc::clone(&decoded.rgb)),
            true => Some(Arc::new(frame.image.to_rgb().map_err(|e| failed(e, t))?)),
        };
        let decode_ns = t.elapsed_ns();
        let stack = trajectory_stack(
            &self.models.trajectory_card,
            &self.cache,
            &decoded.rgb,
            frame,
            corruption,
            share_context,
            covering,
        );
        let mut events: Vec<Event> = decoded
            .warning
            .map(|w| {
                Event::new(
                    EventKind::Recording,
                    format!("damaged JPEG, decoded past: {w}"),
                )
            })
            .into_iter()
            .collect();
        events.extend(stack.events);
        Ok(Decoded {
            rgb: decoded.rgb,
            full,
            trajectory_frames: stack.frames,
            events,
            decode_ns: decode_ns + stack.decode_ns,
            resize_ns: stack.resize_ns,
        })
    }

    /// The smallest frame that still covers every model's input (A's and B's), in pixels.
    fn model_input_px(&self) -> (u32, u32) {
        let pairs = std::iter::once(&self.models).chain(self.compare.as_ref().map(|b| &b.models));
        pairs.fold((1, 1), |(w, h), m| {
            let (t, c) = (&m.trajectory_card, &m.confidence_card);
            (w.max(t.width).max(c.width), h.max(t.height).max(c.height))
        })
    }
}

/// A trajectory model's frames: the context and this frame resized to its card.
struct Stack {
    /// Oldest first, this frame last.
    frames: Vec<Arc<RgbImage>>,
    /// Context frames that could not be decoded (this frame stands in for them).
    events: Vec<Event>,
    decode_ns: u64,
    resize_ns: u64,
}

/// The frames a trajectory model of `card` takes: `rgb` (the decoded frame) and its context,
/// resized once and shared between workers through `cache` when `share_context`.
fn trajectory_stack(
    card: &TrajectoryCard,
    cache: &ContextCache,
    rgb: &RgbImage,
    frame: &Frame,
    corruption: Option<(Corruption, Severity, u64)>,
    share_context: bool,
    covering: (u32, u32),
) -> Stack {
    let mut decode_ns = 0;
    let (w, h) = (card.width, card.height);
    // A video frame decoded at the model's size (by the decoding thread, for the context of
    // later frames): used as it is. (Under a corruption it is corrupted at that size, not at
    // the frame's: made afresh.)
    let at_model_size = |pixels: &Option<Arc<RgbImage>>| {
        pixels
            .as_ref()
            .filter(|p| corruption.is_none() && p.dimensions() == (w, h))
            .cloned()
    };
    let t = ThreadCpu::start();
    let current = at_model_size(&frame.context_pixels)
        .unwrap_or_else(|| Arc::new(resize_bilinear(rgb, w, h)));
    let mut resize_ns = t.elapsed_ns();
    if share_context {
        cache.insert(frame.log_time_ns, Arc::clone(&current));
    }
    let frames = card.frames;
    let mut events = Vec::new();
    let mut stack: Vec<Arc<RgbImage>> = Vec::with_capacity(frames);
    for ctx in frame
        .context
        .iter()
        .rev()
        .take(frames.saturating_sub(1))
        .rev()
    {
        if let Some(cached) = share_context.then(|| cache.get(ctx.log_time_ns)).flatten() {
            stack.push(cached);
            continue;
        }
        if let Some(pixels) = at_model_size(&ctx.pixels) {
            if share_context {
                cache.insert(ctx.log_time_ns, Arc::clone(&pixels));
            }
            stack.push(pixels);
            continue;
        }
        let d = ThreadCpu::start();
        let decoded = decode_image(
            &ctx.image,
            ctx.pixels.as_ref(),
            ctx.log_time_ns,
            corruption,
            covering,
        );
        decode_ns += d.elapsed_ns();
        match decoded {
            Ok(img) => {
                let r = ThreadCpu::start();
                let resized = Arc::new(resize_bilinear(&img.rgb, w, h));
                resize_ns += r.elapsed_ns();
                if share_context {
                    cache.insert(ctx.log_time_ns, Arc::clone(&resized));
                }
                stack.push(resized);
            }
            Err(e) => {
                events.push(Event::new(
                    EventKind::Decode,
                    format!("context frame at {} ns not decoded: {e}", ctx.log_time_ns),
                ));
                stack.push(Arc::clone(&current));
            }
        }
    }
    // Too few context frames: the earliest one is repeated.
    while stack.len() + 1 < frames {
        let earliest = stack.first().unwrap_or(&current).clone();
        stack.insert(0, earliest);
    }
    stack.push(current);
    Stack {
        frames: stack,
        events,
        decode_ns,
        resize_ns,
    }
}

/// Stage 2: the confidence model on the frame.
fn run_confidence(models: &mut ModelPair, rgb: &RgbImage) -> ConfidenceOut {
    let card = &models.confidence_card;
    let t = ThreadCpu::start();
    let input = resize_bilinear(rgb, card.width, card.height);
    let tensor = planes_of(
        std::iter::once(&input),
        card.width,
        card.height,
        &card.normalization,
    );
    let preprocess_ns = t.elapsed_ns();
    let t = ThreadCpu::start();
    let (map, event) = match models.confidence.run(&tensor) {
        Ok(values) => (
            Some(PredictedMap {
                width: card.width,
                height: card.height,
                values,
                scale: card.scale,
            }),
            None,
        ),
        Err(e) => (None, Some(model_event("confidence", &e))),
    };
    ConfidenceOut {
        map,
        input,
        event,
        preprocess_ns,
        infer_ns: t.elapsed_ns(),
    }
}

/// Stage 3: the trajectory model on the stacked frames; the points mapped to image pixels.
fn run_trajectory(models: &mut ModelPair, stack: &[Arc<RgbImage>], frame: &Frame) -> TrajectoryOut {
    let card = &models.trajectory_card;
    let t = ThreadCpu::start();
    let tensor = planes_of(
        stack.iter().map(|f| f.as_ref()),
        card.width,
        card.height,
        &card.normalization,
    );
    let preprocess_ns = t.elapsed_ns();
    let t = ThreadCpu::start();
    let (points_px, event) = match models.trajectory.run(&tensor) {
        Ok(values) => {
            let pts: Vec<PointPx> = values
                .chunks_exact(2)
                .map(|p| [f64::from(p[0]), f64::from(p[1])])
                .collect();
            let px = to_image_px(&pts, card.width, card.height, frame.width, frame.height);
            (Some(px), None)
        }
        Err(e) => (None, Some(model_event("trajectory", &e))),
    };
    TrajectoryOut {
        points_px,
        event,
        preprocess_ns,
        infer_ns: t.elapsed_ns(),
    }
}

/// Stage 4: the ground truth at the confidence model's resolution (`card`), and the
/// annotation's problems (found once, when the frame was assembled) as events.
fn ground_truth(frame: &Frame, card: &ConfidenceCard, gt: &GtOptions) -> GroundTruthOut {
    let t = ThreadCpu::start();
    let events = frame
        .annotation_problems
        .iter()
        .map(|p| Event::new(EventKind::Annotation, p.to_string()))
        .collect();
    let found = frame_ground_truth(
        frame.annotation.as_deref(),
        || frame.gt_confidence.as_deref().and_then(|m| m.to_rgb().ok()),
        card.width,
        card.height,
        gt,
        RenderOn::ThisThread,
    );
    let (map, source) = found.map_or((None, None), |(m, s)| (Some(m), Some(s)));
    GroundTruthOut {
        map,
        source,
        events,
        gt_ns: t.elapsed_ns(),
    }
}

/// Stage 5: the metrics of both models against the ground truth, the confidence at the knife
/// tip, and the events of the thresholds.
fn check(
    opts: &FrameOptions,
    frame: &FrameResult,
    confidence: &ConfidenceOut,
    trajectory: &TrajectoryOut,
    gt: &GroundTruthOut,
) -> Checks {
    let t = ThreadCpu::start();
    let mut events = Vec::new();
    let trajectory_metrics = match (&trajectory.points_px, &frame.annotation) {
        (Some(pred), Some(ann)) => {
            trajectory_metrics(pred, &ann.trajectories, frame.width, frame.height).ok()
        }
        _ => None,
    };
    if let (Some(m), Some(limit)) = (&trajectory_metrics, opts.fail_ade_px)
        && m.image_px.ade > limit
    {
        events.push(
            Event::new(
                EventKind::AdeOverThreshold,
                format!("ADE {:.1} px > {limit} px", m.image_px.ade),
            )
            .with_value(m.image_px.ade),
        );
    }
    let confidence_metrics = match (&confidence.map, &gt.map) {
        (Some(pred), Some(gt)) => {
            confidence_errors(&pred.values, pred.width, pred.height, pred.scale, gt).ok()
        }
        _ => None,
    };
    if let (Some(c), Some(limit)) = (&confidence_metrics, opts.fail_mae)
        && c.mae > limit
    {
        events.push(
            Event::new(
                EventKind::MaeOverThreshold,
                format!("MAE {:.1} > {limit}", c.mae),
            )
            .with_value(c.mae),
        );
    }
    let mut tip_confidence = None;
    if let Some(tip) = frame.tip_right_px {
        if let Some(pred) = &confidence.map {
            tip_confidence = sample_map(pred, tip, frame.width, frame.height);
            if let Some(c) = tip_confidence
                && c < opts.tip_min_confidence
            {
                events.push(
                    Event::new(
                        EventKind::TipLowConfidence,
                        format!("knife tip confidence {c:.2} < {}", opts.tip_min_confidence),
                    )
                    .with_value(c),
                );
            }
        }
        if let Some(ann) = &frame.annotation
            && !ann.safety_margins.is_empty()
            && !inside_any(tip, &ann.safety_margins)
        {
            events.push(Event::new(
                EventKind::TipOutsideMargin,
                format!(
                    "knife tip ({:.0}, {:.0}) is outside the safety margin",
                    tip[0], tip[1]
                ),
            ));
        }
    }
    Checks {
        trajectory: trajectory_metrics,
        confidence: confidence_metrics,
        tip_confidence,
        events,
        metrics_ns: t.elapsed_ns(),
    }
}

/// A frame's pixels for the models (`covering`: the smallest size that covers their inputs): a
/// video frame as the reader decoded it, a JPEG at its DCT reduction; under a corruption, the
/// full frame corrupted (the protocol corrupts at the image's own size), reduction 1. The
/// corruption is seeded by the image's own log time (so a frame gets the same noise as the
/// current frame and as another frame's context).
fn decode_image(
    image: &ImageMsg,
    pixels: Option<&Arc<RgbImage>>,
    log_time_ns: u64,
    corruption: Option<(Corruption, Severity, u64)>,
    covering: (u32, u32),
) -> Result<ModelFrame, PixelError> {
    let corrupted = |rgb: &RgbImage, (c, s, seed): (Corruption, Severity, u64)| {
        Arc::new(corrupt(
            rgb,
            c,
            s,
            seed ^ log_time_ns.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        ))
    };
    let whole = |rgb: Arc<RgbImage>| ModelFrame {
        rgb,
        reduction: 1,
        warning: None,
    };
    Ok(match (pixels, corruption) {
        (Some(p), None) => whole(Arc::clone(p)),
        (Some(p), Some(c)) => whole(corrupted(p, c)),
        (None, None) => {
            let r = image.to_rgb_covering(covering.0, covering.1)?;
            ModelFrame {
                rgb: Arc::new(r.rgb),
                reduction: r.reduction,
                warning: r.warning,
            }
        }
        (None, Some(c)) => whole(corrupted(&image.to_rgb()?, c)),
    })
}

/// [`decode_image`]'s frame: the pixels, their reduction from the frame's size, libjpeg's warning.
struct ModelFrame {
    rgb: Arc<RgbImage>,
    reduction: u32,
    warning: Option<String>,
}

/// The instrument tips projected with the frame's camera model (left = grasper, right = knife).
fn project_tips(frame: &Frame) -> (Option<PointPx>, Option<PointPx>) {
    let Some(camera) = &frame.camera else {
        return (None, None);
    };
    let project = |tip: &Option<esd_recording::messages::TipPoseMsg>| {
        tip.as_ref()
            .and_then(|t| camera.project_to_image_px(t.position_m))
    };
    (project(&frame.tip_left), project(&frame.tip_right))
}

fn model_event(which: &str, e: &InferenceError) -> Event {
    Event::new(EventKind::Model, format!("{which} model: {e}"))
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
