//! One run over recordings: open them, resolve the engine, load the models (a clear error before
//! any frame), assemble frames, process them in the pool and hand each result, in order, to the
//! caller; then the run's records, stage times, counts and reading problems.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::episodes::{DEFAULT_EPISODE_GAP_S, Episode, EpisodeTracker, sort_episodes};
use super::frame::{
    ComparePair, ContextCache, EventKind, FrameOptions, FrameResult, Processor, StageTimes,
};
use crate::error::{Error, Result};
use esd_core::cpu_clock::process_cpu_ns;
use esd_core::pool::{PoolOptions, PoolStats, default_workers, run_pool};
use esd_model::{Engine, EngineOptions, ModelPair, ModelPaths};
use esd_recording::assemble::{AssembleOptions, Frame, Frames, context_window_ns};
use esd_recording::source::problems::{FramesLost, ProblemKind, ProblemLog};
use esd_recording::stream::Recording;

/// A validated run configuration (what `replay`, `eval` and `robustness` share).
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub recordings: Vec<PathBuf>,
    pub assemble: AssembleOptions,
    pub models: ModelPaths,
    pub engine: EngineOptions,
    pub workers: usize,
    pub frame: FrameOptions,
    /// Pace the delivery to the recorded time divided by this speed.
    pub realtime: Option<f64>,
    /// Frames of a condition seen on every frame this close (seconds) join one episode.
    pub episode_gap_s: f64,
    /// Model pair B of an A/B comparison, run on every frame beside `models`.
    pub compare: Option<ModelPaths>,
}

impl RunConfig {
    pub fn new(recordings: Vec<PathBuf>, models: ModelPaths) -> RunConfig {
        RunConfig {
            recordings,
            assemble: AssembleOptions::default(),
            models,
            engine: EngineOptions::default(),
            workers: default_workers(),
            frame: FrameOptions::default(),
            realtime: None,
            episode_gap_s: DEFAULT_EPISODE_GAP_S,
            compare: None,
        }
    }
}

/// A run that is ready to go: recording open, engine resolved, models checked.
pub struct Prepared {
    pub config: RunConfig,
    pub recording: Recording,
    pub engine: Engine,
    /// Every worker's models, loaded here: a bad model fails before any frame, and the run's
    /// clock does not count the loading.
    models: Mutex<Vec<ModelPair>>,
    /// Model pair B of every worker (A/B comparison), loaded here like A's.
    compare_models: Mutex<Vec<ModelPair>>,
    /// B's model names (trajectory, confidence), when comparing.
    pub compare_names: Option<(String, String)>,
    /// Said once on stderr by the caller: the backend fallback, CUDA unavailable.
    pub notes: Vec<String>,
    pub trajectory_name: String,
    pub confidence_name: String,
    /// The trajectory model's card (its input frames name the `--log-inputs` entities).
    pub trajectory_card: esd_model::card::TrajectoryCard,
    /// The confidence model's card (what `eval --dump-inputs` normalises with).
    pub confidence_card: esd_model::card::ConfidenceCard,
    /// The model files (trajectory, confidence) the cards load.
    pub model_files: (PathBuf, PathBuf),
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunTotals {
    pub frames: u64,
    pub failed: u64,
    pub annotated: u64,
    /// Frames with an event, per kind.
    pub events: std::collections::BTreeMap<EventKind, u64>,
    /// The frames' events joined into episodes, by start frame.
    pub episodes: Vec<Episode>,
    pub stages: StageTimes,
    pub pool: PoolStats,
    pub elapsed: Duration,
    /// CPU time of the whole process while the frames ran (every thread), ns.
    pub process_cpu_ns: u64,
    pub problems: ProblemLog,
    /// Frames of the selection the recordings' damage cost (a failure as a failed frame is).
    pub lost: FramesLost,
    /// The decoder that decoded the video (`openh264`, `ffmpeg hevc (libavcodec …)`).
    pub video_decoder: Option<String>,
    pub interrupted: bool,
    /// The first frame's size, `[width, height]` pixels.
    pub frame_px: Option<[u32; 2]>,
    /// The log times of the first and the last frame, ns.
    pub span_ns: Option<(u64, u64)>,
}

impl RunTotals {
    /// Recorded time from the first frame to the last, seconds (0 for one frame or none).
    pub fn duration_s(&self) -> f64 {
        self.span_ns
            .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 / 1e9)
    }

    pub fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }
}

impl Prepared {
    pub fn new(config: RunConfig) -> Result<Prepared> {
        let engine = config.engine.resolve()?;
        let recording = Recording::open(&config.recordings)?;
        let models = ModelPair::load(&config.models, &engine)?;
        let mut notes: Vec<String> = engine.note.iter().cloned().collect();
        notes.extend(models.warnings.iter().cloned());
        // A card's name, else its model's path.
        let name = |card_name: &str, m: &esd_model::Model| match card_name {
            "" => m.path.display().to_string(),
            n => n.to_owned(),
        };
        let trajectory_name = name(&models.trajectory_card.name, &models.trajectory);
        let confidence_name = name(&models.confidence_card.name, &models.confidence);
        let trajectory_card = models.trajectory_card.clone();
        let model_files = (
            models.trajectory.path.clone(),
            models.confidence.path.clone(),
        );
        let confidence_card = models.confidence_card.clone();
        let mut all = vec![models];
        for _ in 1..config.workers.max(1) {
            all.push(ModelPair::load(&config.models, &engine)?);
        }
        let mut compare_models = Vec::new();
        let mut compare_names = None;
        if let Some(paths) = &config.compare {
            for _ in 0..config.workers.max(1) {
                compare_models.push(ModelPair::load(paths, &engine)?);
            }
            let b = &compare_models[0];
            let (a_s, b_s) = (
                trajectory_card.frame_interval_s,
                b.trajectory_card.frame_interval_s,
            );
            if trajectory_card.frames > 1 && b.trajectory_card.frames > 1 && a_s != b_s {
                return Err(Error::CompareContext {
                    card: paths.trajectory.clone(),
                    a_interval_s: a_s,
                    b_interval_s: b_s,
                });
            }
            compare_names = Some((
                name(&b.trajectory_card.name, &b.trajectory),
                name(&b.confidence_card.name, &b.confidence),
            ));
        }
        Ok(Prepared {
            compare_models: Mutex::new(compare_models),
            compare_names,
            trajectory_card,
            confidence_card,
            model_files,
            trajectory_name,
            confidence_name,
            config,
            recording,
            engine,
            models: Mutex::new(all),
            notes,
        })
    }

    /// Runs every selected frame; `on_start` gets the number of frames the summaries promise
    /// (if known), `on_frame` the results in frame order. `E`: the error of the caller's
    /// `on_frame` (an output's, from a crate above this one), which this crate's errors become.
    pub fn run<E: From<Error> + Send>(
        &self,
        stop: &AtomicBool,
        on_start: impl FnOnce(Option<u64>),
        mut on_frame: impl FnMut(&FrameResult) -> std::result::Result<(), E>,
    ) -> std::result::Result<RunTotals, E> {
        let mut totals = RunTotals::default();
        let realtime = self.config.realtime;
        let mut pace: Option<(Instant, u64)> = None;
        let mut episodes = EpisodeTracker::new(self.config.episode_gap_s);
        let outcome = self.run_frames(
            stop,
            on_start,
            |_| true,
            |p, frame| p.process(frame),
            |result: FrameResult| {
                if let Some(speed) = realtime {
                    let (wall0, t0) = *pace.get_or_insert((Instant::now(), result.log_time_ns));
                    let due = Duration::from_secs_f64(
                        result.log_time_ns.saturating_sub(t0) as f64 / 1e9 / speed,
                    );
                    if let Some(wait) = due.checked_sub(wall0.elapsed()) {
                        std::thread::sleep(wait);
                    }
                }
                totals.count(&result);
                totals.episodes.extend(episodes.push(&result));
                on_frame(&result)
            },
        )?;
        totals.episodes.extend(episodes.finish());
        sort_episodes(&mut totals.episodes);
        totals.finish(outcome);
        Ok(totals)
    }

    /// The general form: `work` runs in the workers on every selected frame that `keep` keeps,
    /// `on_result` gets its results in frame order.
    pub fn run_frames<R: Send, E: From<Error> + Send>(
        &self,
        stop: &AtomicBool,
        on_start: impl FnOnce(Option<u64>),
        keep: impl Fn(&Frame) -> bool + Send,
        work: impl Fn(&mut Processor, Frame) -> R + Sync,
        on_result: impl FnMut(R) -> std::result::Result<(), E>,
    ) -> std::result::Result<RunOutcome, E> {
        let cfg = &self.config;
        // The hidden fault switch of the exit-code test: this run fails as a broken invariant
        // (a bug) would, exit 4 (tests/it/exit_codes.rs).
        if std::env::var_os("ESD_REPLAY_FAULT").is_some_and(|v| v == "internal") {
            return Err(Error::internal("injected by ESD_REPLAY_FAULT=internal").into());
        }
        let models = std::mem::take(
            &mut *self
                .models
                .lock()
                .map_err(|_| Error::internal("model lock poisoned"))?,
        );
        let compare = std::mem::take(
            &mut *self
                .compare_models
                .lock()
                .map_err(|_| Error::internal("model lock poisoned"))?,
        );
        // The context of the trajectory model of more frames (B's takes the same interval);
        // decoded video context frames are kept at the models' size when both take one size.
        let (offsets, context_size_px) = match models.first() {
            Some(m) => {
                let a = &m.trajectory_card;
                let offsets = compare
                    .first()
                    .map(|b| Processor::context_offsets_s(&b.trajectory_card))
                    .filter(|b| b.len() > a.frames.saturating_sub(1))
                    .unwrap_or_else(|| Processor::context_offsets_s(a));
                let size_px = compare
                    .first()
                    .is_none_or(|b| {
                        (b.trajectory_card.width, b.trajectory_card.height) == (a.width, a.height)
                    })
                    .then_some((a.width, a.height));
                (offsets, size_px)
            }
            None => return Err(Error::internal("a prepared run runs once").into()),
        };
        let models = Mutex::new(models);
        let compare = Mutex::new(compare);
        let cache = Arc::new(ContextCache::new(context_window_ns(&offsets)));
        let compare_cache = Arc::new(ContextCache::new(context_window_ns(&offsets)));
        let options = Arc::new(cfg.frame.clone());
        let mut frames = Frames::new(
            &self.recording,
            cfg.assemble
                .clone()
                .with_context_offsets_s(offsets)
                .with_context_size_px(context_size_px)
                .with_decode_workers(cfg.workers.max(1)),
        );
        frames.check_selection().map_err(Error::from)?;
        on_start(frames.expected_frames());
        let started = Instant::now();
        let cpu_started_ns = process_cpu_ns();
        let make_worker =
            |_w: usize| -> std::result::Result<Processor, E> {
                // Prepared::new loaded one pair per worker.
                let pair = models
                    .lock()
                    .ok()
                    .and_then(|mut m| m.pop())
                    .ok_or_else(|| E::from(Error::internal("more workers than loaded models")))?;
                let b =
                    match cfg.compare {
                        Some(_) => Some(ComparePair {
                            models: compare.lock().ok().and_then(|mut m| m.pop()).ok_or_else(
                                || E::from(Error::internal("more workers than loaded models")),
                            )?,
                            cache: Arc::clone(&compare_cache),
                        }),
                        None => None,
                    };
                Ok(Processor::new(pair, Arc::clone(&cache), Arc::clone(&options)).with_compare(b))
            };
        let mut on_result = on_result;
        let mut assembled = 0u64;
        let pool = run_pool(
            (&mut frames).inspect(|_| assembled += 1).filter(keep),
            PoolOptions::new(cfg.workers),
            make_worker,
            |p: &mut Processor, _i, frame| work(p, frame),
            |_i, r| on_result(r),
            stop,
        )?;
        if assembled == 0 && !pool.stopped {
            // Images read but none usable (e.g. a video format with no decoder): say why.
            let problems = frames.problems();
            let why = problems.first.iter().find(|p| {
                matches!(
                    p.kind,
                    ProblemKind::BadImage
                        | ProblemKind::UnsupportedVideo
                        | ProblemKind::BeforeKeyframe
                )
            });
            let lost = frames.frames_lost();
            let lost = if lost.failures() > 0 {
                format!(": {} frames lost ({})", lost.failures(), lost.causes())
            } else {
                String::new()
            };
            return Err(Error::from(frames.no_frames(&match why {
                Some(p) => format!(
                    "the selection holds no usable image frame ({}){lost}",
                    p.detail
                ),
                None => format!("the selection holds no image frame{lost}"),
            }))
            .into());
        }
        Ok(RunOutcome {
            pool,
            elapsed: started.elapsed(),
            process_cpu_ns: process_cpu_ns().saturating_sub(cpu_started_ns),
            problems: frames.problems(),
            lost: frames.frames_lost().clone(),
            video_decoder: frames.video_decoder(),
            video_decode_ns: frames.decode_threads_cpu_ns(),
        })
    }
}

/// What the pool and the reader report at the end of a run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub pool: PoolStats,
    pub elapsed: Duration,
    pub process_cpu_ns: u64,
    pub problems: ProblemLog,
    /// Frames of the selection the recordings' damage cost, by cause.
    pub lost: FramesLost,
    /// The decoder that decoded the video, when there was video.
    pub video_decoder: Option<String>,
    /// CPU time of the video's decoding threads, ns (the `decode` stage's share of video).
    pub video_decode_ns: u64,
}

impl RunTotals {
    /// Counts one frame's result.
    pub fn count(&mut self, result: &FrameResult) {
        self.frames += 1;
        self.failed += u64::from(result.failed());
        self.annotated += u64::from(result.gt_map.is_some());
        for e in &result.events {
            *self.events.entry(e.kind).or_insert(0) += 1;
        }
        self.stages.add(&result.times);
        if self.frame_px.is_none() && result.width > 0 && result.height > 0 {
            self.frame_px = Some([result.width, result.height]);
        }
        let t = result.log_time_ns;
        self.span_ns = Some(self.span_ns.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
    }

    pub fn finish(&mut self, outcome: RunOutcome) {
        self.pool = outcome.pool;
        self.interrupted = outcome.pool.stopped;
        self.elapsed = outcome.elapsed;
        self.process_cpu_ns = outcome.process_cpu_ns;
        self.problems = outcome.problems;
        self.lost = outcome.lost;
        self.video_decoder = outcome.video_decoder;
        self.stages.decode_ns += outcome.video_decode_ns;
    }
}
