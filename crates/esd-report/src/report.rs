//! The run report and its pure serialisers: JSON (`--report`, `--json`), per-frame CSV, the
//! terminal tables and the markdown summary logged into the recording.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::export::Export;
use crate::table::{TableModel, fmt};
use esd_core::metrics::{
    Better, ConfidenceErrors, FrameRecord, Metric, RunSummary, Summary, TrajectoryMetrics,
    ab_metrics, in_table_order, paper_metrics, summarize, worst_k,
};
use esd_pipeline::compare::{
    AbFrame, Comparison, FrameDelta, MIN_CLIPS, Thresholds, VERDICT_METRICS, Verdict, compare,
};
use esd_pipeline::{Episode, Event, EventKind, FrameResult, RunTotals};
use esd_recording::source::problems::FramesLost;

/// One frame in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    #[serde(flatten)]
    pub record: FrameRecord,
    pub log_time_ns: u64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<Event>,
    /// Model pair B's metrics and the deltas, in an A/B comparison.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compare: Option<FrameCompare>,
}

/// Model pair B on one frame: its metrics, and B − A.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameCompare {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryMetrics>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confidence: Option<ConfidenceErrors>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_confidence: Option<f64>,
    pub delta: FrameDelta,
}

impl FrameReport {
    pub fn of(r: &FrameResult) -> FrameReport {
        FrameReport {
            record: r.record.clone(),
            log_time_ns: r.log_time_ns,
            events: r.events.clone(),
            compare: r.compare.as_ref().map(|b| FrameCompare {
                trajectory: b.record.trajectory.clone(),
                confidence: b.record.confidence,
                tip_confidence: b.record.tip_confidence,
                delta: FrameDelta::of(&r.record, &b.record),
            }),
        }
    }

    /// Model pair B's record of the frame, in an A/B comparison.
    pub fn b_record(&self) -> Option<FrameRecord> {
        self.compare.as_ref().map(|c| FrameRecord {
            frame: self.record.frame,
            clip: self.record.clip.clone(),
            trajectory: c.trajectory.clone(),
            confidence: c.confidence,
            tip_confidence: c.tip_confidence,
        })
    }
}

/// Milliseconds per frame of each stage (worker stages summed over workers, per processed frame).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageMs {
    pub read: f64,
    pub decode: f64,
    pub preprocess: f64,
    pub trajectory: f64,
    pub confidence: f64,
    pub gt: f64,
    pub metrics: f64,
    /// Logging (Rerun encoding) and everything else the ordered sink does.
    pub sink: f64,
}

impl StageMs {
    pub fn of(t: &RunTotals) -> StageMs {
        let n = t.frames.max(1) as f64;
        let ms = |ns: u64| ns as f64 / 1e6 / n;
        StageMs {
            read: ms(t.pool.read_ns),
            decode: ms(t.stages.decode_ns),
            preprocess: ms(t.stages.preprocess_ns),
            trajectory: ms(t.stages.trajectory_ns),
            confidence: ms(t.stages.confidence_ns),
            gt: ms(t.stages.gt_ns),
            metrics: ms(t.stages.metrics_ns),
            sink: ms(t.pool.sink_ns),
        }
    }
}

/// The model and engine a run used.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSetup {
    pub recordings: Vec<String>,
    pub backend: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onnxruntime: Option<String>,
    /// Each recording's SHA-256, in the order of `recordings`.
    pub recording_sha256: Vec<String>,
    pub trajectory_model: String,
    pub confidence_model: String,
    /// The model files' SHA-256 (the ONNX files the cards load).
    pub trajectory_model_sha256: String,
    pub confidence_model_sha256: String,
    pub workers: usize,
    pub intra_threads: usize,
}

/// Everything a run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub tool: String,
    pub version: String,
    /// The Rerun recording's id (a catalog's segment id), when the run wrote one: made from the
    /// recordings' and models' contents and the command line but its output options, so a
    /// replay run again keeps it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording_id: Option<String>,
    #[serde(flatten)]
    pub setup: RunSetup,
    pub interrupted: bool,
    /// Frames replayed.
    pub frames_total: u64,
    /// Frames with a decode or model failure (the exit code is non-zero when any).
    pub frames_failed: u64,
    /// Image samples of the selection that gave no frame (a damaged, unsupported or undecodable
    /// stream), by cause; those before a video's first keyframe apart. Any but those fails the
    /// run as a failed frame does.
    pub frames_lost: FramesLost,
    /// Frames with a ground truth.
    pub frames_annotated: u64,
    /// The first frame's size, `[width, height]` pixels.
    pub frame_px: Option<[u32; 2]>,
    /// Recorded time from the first frame to the last, seconds.
    pub duration_s: f64,
    /// Frames written to the recording (`--log-every`), when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub logged_frames: Option<u64>,
    pub log_every: u32,
    /// What the Rerun view did with recorded video other than pass it through, when it had to
    /// (B-frames: encoded again).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video_note: Option<String>,
    /// `replay --deidentify`: what the recordings replayed were made of (de-identified whole
    /// first; docs/design.md#de-identified-clips).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deidentified: Option<String>,
    /// The decoder that decoded the recorded video (`openh264`, `ffmpeg hevc (libavcodec
    /// 59.37.100)`); none for image recordings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video_decoder: Option<String>,
    pub elapsed_s: f64,
    pub frames_per_s: f64,
    /// CPU time of the thread that ran each stage, per frame (worker stages summed over workers;
    /// with more than one intra-op thread, ONNX Runtime's own threads are not in the model stages).
    pub stage_ms_per_frame: StageMs,
    /// CPU time of the whole process while the frames ran, per frame: the stages plus what no
    /// stage holds (Rerun's batcher and file writer, the channels, the progress bar).
    pub process_cpu_ms_per_frame: f64,
    /// The most results that waited in the reorder buffer for an earlier frame.
    pub reorder_buffer_max: usize,
    /// The process's peak resident memory so far (Linux), MiB.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_mib: Option<f64>,
    /// The frames' events joined into episodes (consecutive frames of one condition), by start.
    pub events: Vec<Episode>,
    /// Frames with an event, per kind.
    pub event_frames: BTreeMap<EventKind, u64>,
    /// The worst frames of each of the paper's metrics (worst first), with their times.
    pub worst_frames: BTreeMap<Metric, Vec<WorstAt>>,
    /// Damage found while reading the recordings, by kind.
    pub problems: BTreeMap<String, u64>,
    pub summary: RunSummary,
    /// The A/B comparison (model pair B against A), when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compare: Option<Comparison>,
    pub frames: Vec<FrameReport>,
}

impl Report {
    pub fn new(
        setup: RunSetup,
        totals: &RunTotals,
        frames: Vec<FrameReport>,
        log_every: u32,
        logged_frames: Option<u64>,
    ) -> Report {
        let with_metrics: Vec<FrameRecord> = frames
            .iter()
            .filter(|f| f.record.has_metrics())
            .map(|f| f.record.clone())
            .collect();
        Report {
            tool: "esd-replay".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            recording_id: None,
            setup,
            interrupted: totals.interrupted,
            frames_total: totals.frames,
            frames_failed: totals.failed,
            frames_lost: totals.lost.clone(),
            frames_annotated: totals.annotated,
            frame_px: totals.frame_px,
            duration_s: totals.duration_s(),
            logged_frames,
            log_every,
            video_note: None,
            deidentified: None,
            video_decoder: totals.video_decoder.clone(),
            elapsed_s: totals.elapsed.as_secs_f64(),
            frames_per_s: totals.frames_per_s(),
            stage_ms_per_frame: StageMs::of(totals),
            process_cpu_ms_per_frame: totals.process_cpu_ns as f64
                / 1e6
                / totals.frames.max(1) as f64,
            reorder_buffer_max: totals.pool.max_reordered,
            peak_rss_mib: peak_rss_mib(),
            events: totals.episodes.clone(),
            event_frames: totals.events.clone(),
            worst_frames: worst_frames(&frames, WORST_K),
            problems: totals
                .problems
                .counts
                .iter()
                .map(|(k, v)| (format!("{k:?}"), *v))
                .collect(),
            summary: summarize(&with_metrics, Metric::Ade128, WORST_K),
            compare: None,
            frames,
        }
    }

    /// Adds the A/B comparison of the frames' model pair B (named `names`: trajectory,
    /// confidence) against A.
    pub fn with_comparison(mut self, thresholds: Thresholds, names: (String, String)) -> Report {
        let b: Vec<Option<FrameRecord>> = self.frames.iter().map(FrameReport::b_record).collect();
        let frames: Vec<AbFrame<'_>> = self
            .frames
            .iter()
            .zip(&b)
            .filter_map(|(f, b)| Some(AbFrame::new(&f.record, b.as_ref()?, f.log_time_ns)))
            .collect();
        let comparison = compare(&frames, thresholds, names.0, names.1);
        self.compare = Some(comparison);
        self
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the report serialises")
    }
}

/// How many worst frames per metric the summary lists.
pub const WORST_K: usize = 5;

/// One of the worst frames of a metric, with its time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstAt {
    pub frame: u64,
    pub log_time_ns: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    pub value: f64,
}

/// The `k` worst frames of each of the paper's six metrics (worst first).
pub fn worst_frames(frames: &[FrameReport], k: usize) -> BTreeMap<Metric, Vec<WorstAt>> {
    let records: Vec<FrameRecord> = frames.iter().map(|f| f.record.clone()).collect();
    let time_of = |frame: u64| {
        frames
            .binary_search_by_key(&frame, |f| f.record.frame)
            .map_or(0, |i| frames[i].log_time_ns)
    };
    paper_metrics()
        .iter()
        .map(|&m| {
            let worst = worst_k(&records, m, k)
                .into_iter()
                .map(|w| WorstAt {
                    frame: w.frame,
                    log_time_ns: time_of(w.frame),
                    clip: w.clip,
                    value: w.value,
                })
                .collect::<Vec<_>>();
            (m, worst)
        })
        .filter(|(_, w)| !w.is_empty())
        .collect()
}

/// Seconds of `ns` since the run's first frame.
pub fn run_time_s(report: &Report, ns: u64) -> f64 {
    let t0 = report.frames.first().map_or(0, |f| f.log_time_ns);
    ns.saturating_sub(t0) as f64 / 1e9
}

/// `VmHWM` of `/proc/self/status`, in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}

/// The per-frame metrics as CSV (one row per frame with a ground truth, its events in the last
/// column), every metric of the table by its CSV column, the paper's units beside pixels.
pub fn frames_csv(frames: &[FrameReport]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["frame", "log_time_ns", "clip"];
    header.extend(Metric::all().map(|m| m.spec().csv_column));
    header.push("events");
    w.write_record(header).expect("writing to memory");
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for f in frames.iter().filter(|f| f.record.has_metrics()) {
        let events: Vec<String> = f.events.iter().map(|e| e.message.clone()).collect();
        let mut row = vec![
            f.record.frame.to_string(),
            f.log_time_ns.to_string(),
            f.record.clip.clone().unwrap_or_default(),
        ];
        row.extend(Metric::all().map(|m| num(m.of(&f.record))));
        row.push(events.join("; "));
        w.write_record(row).expect("writing to memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
}

fn mean(s: Option<&Summary>) -> Option<f64> {
    s.and_then(|s| s.mean)
}

/// One row of a table of means: its name, its frames and their metrics.
pub(crate) type MeansRow<'a> = (String, usize, &'a BTreeMap<Metric, Summary>);

/// The mean of each of `metrics` per row (`first` names the first column).
pub(crate) fn means_table<'a>(
    first: &str,
    metrics: &[Metric],
    rows: impl IntoIterator<Item = MeansRow<'a>>,
) -> TableModel {
    let mut t = TableModel::new([first, "frames"]);
    t.header
        .extend(metrics.iter().map(|m| m.header().to_string()));
    for (name, frames, values) in rows {
        let mut row = vec![name, frames.to_string()];
        row.extend(metrics.iter().map(|m| fmt(mean(values.get(m)))));
        t.push(row);
    }
    t
}

/// Each metric's distribution: count, skipped, mean, median, p90, max.
pub(crate) fn distribution_table(metrics: &BTreeMap<Metric, Summary>) -> TableModel {
    let mut t = TableModel::new(["metric", "count", "skipped", "mean", "median", "p90", "max"]);
    for m in in_table_order() {
        if let Some(v) = metrics.get(m) {
            t.push([
                m.header().to_string(),
                v.count.to_string(),
                v.skipped.to_string(),
                fmt(v.mean),
                fmt(v.median),
                fmt(v.p90),
                fmt(v.max),
            ]);
        }
    }
    t
}

/// The per-clip rows and the run's row (named `run`) of the summary.
fn clip_rows<'a>(s: &'a RunSummary, run: &str) -> impl Iterator<Item = MeansRow<'a>> {
    s.clips
        .iter()
        .map(|c| {
            (
                c.clip.clone().unwrap_or_else(|| "(none)".into()),
                c.frames,
                &c.metrics,
            )
        })
        .chain(std::iter::once((run.to_string(), s.frames, &s.metrics)))
}

/// The run and per-clip tables (means), and the run's distribution of each metric.
pub fn terminal_tables(report: &Report) -> String {
    let mut out = String::new();
    let s = &report.summary;
    let clips = means_table("clip", in_table_order(), clip_rows(s, "run"));
    let _ = writeln!(
        out,
        "Mean per clip and over the run (frames with a ground truth):\n{}",
        clips.terminal()
    );
    let _ = writeln!(out, "Run:\n{}", distribution_table(&s.metrics).terminal());
    if !s.worst.is_empty() {
        let worst: Vec<String> = s
            .worst
            .iter()
            .map(|w| format!("frame {} ({:.2})", w.frame, w.value))
            .collect();
        let _ = writeln!(
            out,
            "Worst frames by {}: {}",
            s.worst_by.header(),
            worst.join(", ")
        );
    }
    if !report.events.is_empty() {
        let _ = writeln!(
            out,
            "Episodes:\n{}",
            episodes_text(report, EPISODE_ROWS, TableModel::terminal, "report")
        );
    }
    if let Some(c) = &report.compare {
        let _ = writeln!(out, "{}", ab_text(report, c));
    }
    out
}

/// The A/B table over the run: per A/B metric A, B, the mean delta with its bootstrap interval
/// over clips, the Wilcoxon test of the clips' deltas, and which way is better.
pub(crate) fn ab_run_table(c: &Comparison) -> TableModel {
    let mut t = TableModel::new([
        "metric",
        "A",
        "B",
        "Δ (B − A)",
        "95% CI (clips)",
        "Wilcoxon p",
        "clips",
        "better",
    ]);
    for &m in ab_metrics() {
        let s = c.stats.get(&m);
        t.push([
            m.header().to_string(),
            fmt(c.run.a.get(m)),
            fmt(c.run.b.get(m)),
            fmt(c.run.delta.get(m)),
            s.and_then(|s| s.interval).map_or("-".into(), |i| {
                format!("[{}, {}]", fmt(Some(i.low)), fmt(Some(i.high)))
            }),
            s.and_then(|s| s.wilcoxon)
                .map_or("-".into(), |w| format!("{:.3}", w.p_value)),
            s.map_or(0, |s| s.clips).to_string(),
            match m.spec().better {
                Better::Lower => "lower",
                Better::Higher => "higher",
            }
            .to_string(),
        ]);
    }
    t
}

/// The A/B deltas per clip (B − A of each A/B metric), then the run's.
pub(crate) fn ab_clip_table(c: &Comparison) -> TableModel {
    let mut t = TableModel::new(["clip", "frames"]);
    t.header
        .extend(ab_metrics().iter().map(|m| format!("Δ{}", m.header())));
    let rows = c
        .clips
        .iter()
        .map(|r| (r.clip.clone().unwrap_or_else(|| "(none)".into()), r))
        .chain(std::iter::once(("run".to_string(), &c.run)));
    for (name, r) in rows {
        let mut row = vec![name, r.frames.to_string()];
        row.extend(ab_metrics().iter().map(|m| fmt(r.delta.get(*m))));
        t.push(row);
    }
    t
}

/// Why the verdict is what it is, in one sentence.
pub(crate) fn verdict_reason(c: &Comparison) -> String {
    let clips = VERDICT_METRICS
        .iter()
        .filter_map(|m| c.stats.get(m).map(|s| s.clips))
        .min()
        .unwrap_or(0);
    match c.verdict {
        Verdict::TooFewClips => format!(
            "{clips} clips with ΔADE (128) and ΔMAE, fewer than the {MIN_CLIPS} a verdict needs"
        ),
        Verdict::NoChange => {
            "every 95% interval of ΔADE (128) and ΔMAE holds 0 and no clip is past a threshold"
                .into()
        }
        Verdict::Better => {
            "a 95% interval lies on the better side, none on the worse, no clip past a threshold"
                .into()
        }
        Verdict::Worse => {
            "a 95% interval lies on the worse side and a clip is past its regression threshold"
                .into()
        }
        Verdict::Mixed => "the intervals and the regression thresholds do not agree".into(),
    }
}

/// Regressions the terminal lists (the report has them all).
const REGRESSION_ROWS: usize = 10;

/// The A/B table, the regressions and the verdict.
pub fn ab_text(report: &Report, c: &Comparison) -> String {
    let mut out = format!(
        "A/B: B = {} + {} against A = {} + {} (B − A; 95% intervals from {} bootstrap resamples \
         of the clips, seed {}):\n{}\nPer clip:\n{}\n",
        c.trajectory_model_b,
        c.confidence_model_b,
        report.setup.trajectory_model,
        report.setup.confidence_model,
        c.bootstrap.resamples,
        c.bootstrap.seed,
        ab_run_table(c).terminal(),
        ab_clip_table(c).terminal()
    );
    let listed: Vec<String> = c
        .regressions
        .iter()
        .take(REGRESSION_ROWS)
        .map(|r| {
            format!(
                "frame {} ({:.1} s): ΔADE (128) {}, ΔMAE {}",
                r.frame,
                run_time_s(report, r.log_time_ns),
                fmt(r.delta_ade_128),
                fmt(r.delta_mae)
            )
        })
        .collect();
    let _ = writeln!(
        out,
        "Regressions (B worse by more than {} px ADE (128) or {} MAE): {} frames{}{}",
        c.thresholds.regression_ade,
        c.thresholds.regression_mae,
        c.regressions.len(),
        if listed.is_empty() { "" } else { ": " },
        listed.join("; ")
    );
    let _ = write!(out, "Verdict: {} ({})", c.verdict.name(), verdict_reason(c));
    out
}

/// Episodes the terminal table shows (the report has them all).
const EPISODE_ROWS: usize = 20;

/// The episodes, first `rows` of them: kind, frames, time, frame count, worst value.
fn episodes_table(report: &Report, rows: usize) -> TableModel {
    let mut t = TableModel::new(["event", "frames", "time (s)", "count", "worst"]);
    for e in report.events.iter().take(rows) {
        t.push([
            format!("{:?}", e.kind),
            format!("{}-{}", e.start_frame, e.end_frame),
            format!(
                "{:.1}-{:.1}",
                run_time_s(report, e.start_ns),
                run_time_s(report, e.end_ns)
            ),
            e.frames.to_string(),
            match e.worst {
                Some(w) => format!("{} (frame {})", fmt(Some(w)), e.worst_frame),
                None => "-".into(),
            },
        ]);
    }
    t
}

/// The episodes table rendered by `render`, with a line for those left out (all are in
/// `where_all`).
pub fn episodes_text(
    report: &Report,
    rows: usize,
    render: fn(&TableModel) -> String,
    where_all: &str,
) -> String {
    let t = render(&episodes_table(report, rows));
    let more = report.events.len().saturating_sub(rows);
    if more > 0 {
        format!("{t}\n... and {more} more (all in the {where_all})")
    } else {
        t
    }
}

/// The per-frame table (frames with a ground truth).
pub fn frames_table(report: &Report) -> String {
    let mut t = TableModel::new(["frame", "clip"]);
    t.header
        .extend(in_table_order().iter().map(|m| m.header().to_string()));
    for f in report.frames.iter().filter(|f| f.record.has_metrics()) {
        let mut row = vec![
            f.record.frame.to_string(),
            f.record.clip.clone().unwrap_or_default(),
        ];
        row.extend(in_table_order().iter().map(|m| fmt(m.of(&f.record))));
        t.push(row);
    }
    t.terminal()
}

/// Episodes the summary lists (the Events view has them all).
const MARKDOWN_EPISODES: usize = 50;

/// `, 7 lost (damaged_sample 1, after_damage 6), 5 before the first keyframe`: the frames the
/// recordings' damage cost, nothing when none.
pub fn lost_words(lost: &FramesLost) -> String {
    let mut out = String::new();
    if lost.failures() > 0 {
        let _ = write!(out, ", {} lost ({})", lost.failures(), lost.causes());
    }
    if lost.before_first_keyframe > 0 {
        let _ = write!(
            out,
            ", {} before the first keyframe",
            lost.before_first_keyframe
        );
    }
    out
}

/// The markdown document logged as the recording's `summary`.
pub fn markdown_summary(report: &Report) -> String {
    let mut md = String::new();
    let s = &report.setup;
    let _ = writeln!(md, "# esd-replay {}\n", report.version);
    if report.interrupted {
        let _ = writeln!(
            md,
            "**Interrupted** — this recording holds the frames done before the stop.\n"
        );
    }
    let backend = match &s.onnxruntime {
        Some(v) => format!("{} ({v})", s.backend),
        None => s.backend.clone(),
    };
    let mut setup = TableModel::new(["", ""]);
    setup.push(["recordings".to_string(), s.recordings.join(", ")]);
    setup.push(["trajectory model", s.trajectory_model.as_str()]);
    setup.push(["confidence model", s.confidence_model.as_str()]);
    setup.push([
        "backend".to_string(),
        format!(
            "{backend}, {} workers x {} threads",
            s.workers, s.intra_threads
        ),
    ]);
    setup.push([
        "frames".to_string(),
        format!(
            "{} replayed, {} with ground truth, {} failed{}",
            report.frames_total,
            report.frames_annotated,
            report.frames_failed,
            lost_words(&report.frames_lost)
        ),
    ]);
    setup.push([
        "speed".to_string(),
        format!(
            "{:.1} frames/s ({:.1} s)",
            report.frames_per_s, report.elapsed_s
        ),
    ]);
    if let Some(note) = &report.video_note {
        setup.push(["video", note.as_str()]);
    }
    if let Some(note) = &report.deidentified {
        setup.push(["de-identified", note.as_str()]);
    }
    let _ = writeln!(md, "{}\n", setup.markdown());
    let _ = writeln!(
        md,
        "## Metrics (mean per clip; trajectory in the paper's 128 x 128 frame)\n"
    );
    let means = means_table(
        "clip",
        paper_metrics(),
        clip_rows(&report.summary, "**run**"),
    );
    let _ = writeln!(md, "{}", means.markdown());
    if !report.worst_frames.is_empty() {
        let _ = writeln!(
            md,
            "\n## Worst frames\n\nClick a row of the *Worst frames* view to go to its frame, or pick \
             the `worst` timeline and step through it: each step shows one of these frames with \
             its overlays, metric by metric, worst first.\n"
        );
        for (m, worst) in &report.worst_frames {
            let list: Vec<String> = worst
                .iter()
                .map(|w| {
                    format!(
                        "frame {} ({:.1} s): {}",
                        w.frame,
                        run_time_s(report, w.log_time_ns),
                        fmt(Some(w.value))
                    )
                })
                .collect();
            let _ = writeln!(md, "* **{}**: {}", m.header(), list.join(", "));
        }
    }
    if !report.events.is_empty() {
        let _ = writeln!(
            md,
            "\n## Episodes\n\nEach is a row of the *Events* view at its start.\n"
        );
        let _ = writeln!(
            md,
            "{}",
            episodes_text(
                report,
                MARKDOWN_EPISODES,
                TableModel::markdown,
                "Events view"
            )
        );
    }
    if let Some(c) = &report.compare {
        let _ = writeln!(
            md,
            "\n## A/B: B = {} + {}\n\nB − A; verdict: **{}** ({}), {} regression frames; 95% \
             intervals from {} bootstrap resamples of the clips (seed {}).\n",
            c.trajectory_model_b,
            c.confidence_model_b,
            c.verdict.name(),
            verdict_reason(c),
            c.regressions.len(),
            c.bootstrap.resamples,
            c.bootstrap.seed
        );
        let _ = writeln!(
            md,
            "{}\n\nPer clip:\n\n{}",
            ab_run_table(c).markdown(),
            ab_clip_table(c).markdown()
        );
    }
    if !report.problems.is_empty() {
        let _ = writeln!(md, "\n## Recording problems\n");
        for (kind, n) in &report.problems {
            let _ = writeln!(md, "* {kind}: {n}");
        }
    }
    md
}

impl Export for Report {
    fn json(&self) -> String {
        self.to_json()
    }

    fn csv(&self) -> String {
        frames_csv(&self.frames)
    }

    fn markdown(&self) -> String {
        markdown_summary(self)
    }

    fn terminal(&self) -> String {
        terminal_tables(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use esd_core::metrics::{ConfidenceErrors, TrajectoryErrors};
    use esd_pipeline::{EventKind, RunTotals};

    #[test]
    fn a_report_reads_back_as_written() {
        // Catches: a field `merge` cannot read back (an empty list left out of the JSON without
        // a default, a NaN metric written as null), which made every report unmergeable.
        let nan = TrajectoryErrors {
            ade: f64::NAN,
            fde: 1.0,
            frechet: 2.0,
        };
        let frame = |frame: u64, events: Vec<Event>| FrameReport {
            record: FrameRecord {
                frame,
                clip: Some("c".into()),
                trajectory: Some(TrajectoryMetrics {
                    image_px: nan,
                    model_128: nan,
                    gt_index: 0,
                    gt_points: vec![[1.0, 2.0]],
                }),
                confidence: Some(ConfidenceErrors {
                    mae: 3.0,
                    mse: 9.0,
                    iou: 0.5,
                }),
                tip_confidence: None,
            },
            log_time_ns: frame,
            events,
            compare: None,
        };
        let frames = vec![
            frame(0, Vec::new()),
            frame(1, vec![Event::new(EventKind::Model, "m".into())]),
        ];
        let setup = RunSetup {
            recordings: vec!["r.mcap".into()],
            recording_sha256: vec!["0".repeat(64)],
            backend: "mock".into(),
            onnxruntime: None,
            trajectory_model: "t".into(),
            confidence_model: "c".into(),
            trajectory_model_sha256: "1".repeat(64),
            confidence_model_sha256: "2".repeat(64),
            workers: 1,
            intra_threads: 1,
        };
        let report = Report::new(setup, &RunTotals::default(), frames, 1, None);
        let back: Report = serde_json::from_str(&report.to_json()).unwrap();
        assert_eq!(back.to_json(), report.to_json());
        assert!(
            back.frames[0]
                .record
                .trajectory
                .as_ref()
                .unwrap()
                .image_px
                .ade
                .is_nan()
        );
        assert_eq!(back.frames[1].events.len(), 1);
    }
}
