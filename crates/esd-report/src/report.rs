//! The run report and its pure serialisers: JSON (`--report`, `--json`), per-frame CSV, the
//! terminal tables and the markdown summary logged into the recording.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use comfy_table::{Table, presets::UTF8_FULL_CONDENSED};
use serde::Serialize;

use esd_core::metrics::{
    ConfidenceErrors, FrameRecord, Metric, RunSummary, Summary, TrajectoryMetrics, summarize,
    worst_k,
};
use esd_pipeline::compare::{
    AB_METRICS, AbFrame, AbMeans, Comparison, FrameDelta, Thresholds, compare,
};
use esd_pipeline::{Episode, Event, EventKind, FrameResult, RunTotals};

/// One frame in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameReport {
    #[serde(flatten)]
    pub record: FrameRecord,
    pub log_time_ns: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_confidence: Option<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<Event>,
    /// Model pair B's metrics and the deltas, in an A/B comparison.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compare: Option<FrameCompare>,
}

/// Model pair B on one frame: its metrics, and B − A.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
            tip_confidence: r.tip_confidence,
            events: r.events.clone(),
            compare: r.compare.as_ref().map(|b| FrameCompare {
                trajectory: b.record.trajectory.clone(),
                confidence: b.record.confidence,
                tip_confidence: b.tip_confidence,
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
        })
    }
}

/// Milliseconds per frame of each stage (worker stages summed over workers, per processed frame).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSetup {
    pub recordings: Vec<String>,
    pub backend: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onnxruntime: Option<String>,
    pub trajectory_model: String,
    pub confidence_model: String,
    pub workers: usize,
    pub intra_threads: usize,
}

/// Everything a run reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub tool: &'static str,
    pub version: &'static str,
    #[serde(flatten)]
    pub setup: RunSetup,
    pub interrupted: bool,
    /// Frames replayed.
    pub frames_total: u64,
    /// Frames with a decode or model failure (the exit code is non-zero when any).
    pub frames_failed: u64,
    /// Frames with a ground truth.
    pub frames_annotated: u64,
    /// Frames written to the recording (`--log-every`), when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub logged_frames: Option<u64>,
    pub log_every: u32,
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
            .filter(|f| f.record.trajectory.is_some() || f.record.confidence.is_some())
            .map(|f| f.record.clone())
            .collect();
        Report {
            tool: "esd-replay",
            version: env!("CARGO_PKG_VERSION"),
            setup,
            interrupted: totals.interrupted,
            frames_total: totals.frames,
            frames_failed: totals.failed,
            frames_annotated: totals.annotated,
            logged_frames,
            log_every,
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
            .filter_map(|(f, b)| {
                let b = b.as_ref()?;
                Some(AbFrame {
                    a: &f.record,
                    b,
                    log_time_ns: f.log_time_ns,
                    delta: FrameDelta::of(&f.record, b),
                })
            })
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

/// The metrics whose worst frames the summary lists: the paper's six.
pub fn worst_metrics() -> &'static [Metric] {
    &TABLE_METRICS[..6]
}

/// One of the worst frames of a metric, with its time.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    worst_metrics()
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
/// column), the paper's units beside pixels.
pub fn frames_csv(frames: &[FrameReport]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = [
        "frame",
        "log_time_ns",
        "clip",
        "ade_px",
        "fde_px",
        "frechet_px",
        "ade_128",
        "fde_128",
        "frechet_128",
        "mae",
        "mse",
        "iou",
        "tip_confidence",
        "events",
    ];
    w.write_record(header).expect("writing to memory");
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for f in frames {
        let has = f.record.trajectory.is_some() || f.record.confidence.is_some();
        if !has {
            continue;
        }
        let m = |metric: Metric| num(metric.of(&f.record));
        let events: Vec<String> = f.events.iter().map(|e| e.message.clone()).collect();
        w.write_record([
            f.record.frame.to_string(),
            f.log_time_ns.to_string(),
            f.record.clip.clone().unwrap_or_default(),
            m(Metric::Ade),
            m(Metric::Fde),
            m(Metric::Frechet),
            m(Metric::Ade128),
            m(Metric::Fde128),
            m(Metric::Frechet128),
            m(Metric::Mae),
            m(Metric::Mse),
            m(Metric::Iou),
            num(f.tip_confidence),
            events.join("; "),
        ])
        .expect("writing to memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
}

/// The metrics of the paper's tables, in its units: Table II (ADE/FDE/FD at 128 x 128), Table I
/// (MAE/MSE on 0..255), then IoU and the image-pixel trajectory errors.
pub const TABLE_METRICS: [Metric; 9] = [
    Metric::Ade128,
    Metric::Fde128,
    Metric::Frechet128,
    Metric::Mae,
    Metric::Mse,
    Metric::Iou,
    Metric::Ade,
    Metric::Fde,
    Metric::Frechet,
];

pub fn header(m: Metric) -> &'static str {
    match m {
        Metric::Ade128 => "ADE (128)",
        Metric::Fde128 => "FDE (128)",
        Metric::Frechet128 => "FD (128)",
        Metric::Mae => "MAE",
        Metric::Mse => "MSE",
        Metric::Iou => "IoU",
        Metric::Ade => "ADE (px)",
        Metric::Fde => "FDE (px)",
        Metric::Frechet => "FD (px)",
    }
}

pub(crate) fn fmt(v: Option<f64>) -> String {
    match v {
        Some(v) if v.abs() >= 100.0 => format!("{v:.1}"),
        Some(v) => format!("{v:.2}"),
        None => "-".into(),
    }
}

fn mean(s: Option<&Summary>) -> Option<f64> {
    s.and_then(|s| s.mean)
}

/// One row of a table of means: its name, its frames and their metrics.
pub(crate) type MeansRow<'a> = (String, usize, &'a BTreeMap<Metric, Summary>);

/// Each metric's mean per row (`first` names the first column).
pub(crate) fn means_table<'a>(first: &str, rows: impl IntoIterator<Item = MeansRow<'a>>) -> Table {
    let mut t = Table::new();
    t.load_preset(UTF8_FULL_CONDENSED);
    let mut head = vec![first.to_string(), "frames".to_string()];
    head.extend(TABLE_METRICS.iter().map(|m| header(*m).to_string()));
    t.set_header(head);
    for (name, frames, metrics) in rows {
        let mut row = vec![name, frames.to_string()];
        row.extend(TABLE_METRICS.iter().map(|m| fmt(mean(metrics.get(m)))));
        t.add_row(row);
    }
    t
}

/// Each metric's distribution: count, skipped, mean, median, p90, max.
pub(crate) fn distribution_table(metrics: &BTreeMap<Metric, Summary>) -> Table {
    let mut dist = Table::new();
    dist.load_preset(UTF8_FULL_CONDENSED);
    dist.set_header(["metric", "count", "skipped", "mean", "median", "p90", "max"]);
    for m in TABLE_METRICS {
        if let Some(v) = metrics.get(&m) {
            dist.add_row([
                header(m).to_string(),
                v.count.to_string(),
                v.skipped.to_string(),
                fmt(v.mean),
                fmt(v.median),
                fmt(v.p90),
                fmt(v.max),
            ]);
        }
    }
    dist
}

/// The markdown table of the paper's six metrics' means per row.
pub(crate) fn markdown_means<'a>(
    md: &mut String,
    first: &str,
    rows: impl IntoIterator<Item = MeansRow<'a>>,
) {
    let cols: Vec<&str> = TABLE_METRICS[..6].iter().map(|m| header(*m)).collect();
    let _ = writeln!(md, "| {first} | frames | {} |", cols.join(" | "));
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(cols.len()));
    for (name, n, metrics) in rows {
        let vals: Vec<String> = TABLE_METRICS[..6]
            .iter()
            .map(|m| fmt(mean(metrics.get(m))))
            .collect();
        let _ = writeln!(md, "| {name} | {n} | {} |", vals.join(" | "));
    }
}

/// The run and per-clip tables (means), and the run's distribution of each metric.
pub fn terminal_tables(report: &Report) -> String {
    let mut out = String::new();
    let s = &report.summary;
    let clips = means_table(
        "clip",
        s.clips
            .iter()
            .map(|c| {
                (
                    c.clip.clone().unwrap_or_else(|| "(none)".into()),
                    c.frames,
                    &c.metrics,
                )
            })
            .chain(std::iter::once(("run".to_string(), s.frames, &s.metrics))),
    );
    let _ = writeln!(
        out,
        "Mean per clip and over the run (frames with a ground truth):\n{clips}"
    );
    let _ = writeln!(out, "Run:\n{}", distribution_table(&s.metrics));
    if !s.worst.is_empty() {
        let worst: Vec<String> = s
            .worst
            .iter()
            .map(|w| format!("frame {} ({:.2})", w.frame, w.value))
            .collect();
        let _ = writeln!(
            out,
            "Worst frames by {}: {}",
            header(s.worst_by),
            worst.join(", ")
        );
    }
    if !report.events.is_empty() {
        let _ = writeln!(out, "Episodes:\n{}", episodes_table(report, EPISODE_ROWS));
    }
    if let Some(c) = &report.compare {
        let _ = writeln!(out, "{}", ab_text(report, c));
    }
    out
}

/// The A/B rows (per clip, then the run): for each metric A, B and B − A.
fn ab_rows(c: &Comparison) -> Vec<(String, usize, Vec<String>)> {
    let cells = |a: &AbMeans, b: &AbMeans, d: &AbMeans| {
        AB_METRICS
            .iter()
            .flat_map(|m| [fmt(a.get(*m)), fmt(b.get(*m)), fmt(d.get(*m))])
            .collect::<Vec<_>>()
    };
    c.clips
        .iter()
        .map(|r| {
            (
                r.clip.clone().unwrap_or_else(|| "(none)".into()),
                r.frames,
                cells(&r.a, &r.b, &r.delta),
            )
        })
        .chain(std::iter::once((
            "run".to_string(),
            c.run.frames,
            cells(&c.run.a, &c.run.b, &c.run.delta),
        )))
        .collect()
}

fn ab_header() -> Vec<String> {
    let mut head = vec!["clip".to_string(), "frames".to_string()];
    for m in AB_METRICS {
        let h = header(m);
        head.extend([format!("{h} A"), format!("{h} B"), format!("Δ{h}")]);
    }
    head
}

/// Regressions the terminal lists (the report has them all).
const REGRESSION_ROWS: usize = 10;

/// The A/B table, the regressions and the verdict.
pub fn ab_text(report: &Report, c: &Comparison) -> String {
    let mut t = Table::new();
    t.load_preset(UTF8_FULL_CONDENSED);
    t.set_header(ab_header());
    for (name, n, cells) in ab_rows(c) {
        let mut row = vec![name, n.to_string()];
        row.extend(cells);
        t.add_row(row);
    }
    let mut out = format!(
        "A/B: B = {} + {} against A = {} + {} (B − A; lower ADE/FDE/MAE and higher IoU are better):\n{t}\n",
        c.trajectory_model_b,
        c.confidence_model_b,
        report.setup.trajectory_model,
        report.setup.confidence_model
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
    let _ = write!(out, "Verdict: {}", verdict_name(c));
    out
}

fn verdict_name(c: &Comparison) -> &'static str {
    match c.verdict {
        esd_pipeline::compare::Verdict::Worse => "worse",
        esd_pipeline::compare::Verdict::Better => "better",
        esd_pipeline::compare::Verdict::Mixed => "mixed",
    }
}

/// Episodes the terminal table shows (the report has them all).
const EPISODE_ROWS: usize = 20;

/// The episodes, first `rows` of them: kind, frames, time, frame count, worst value.
pub fn episodes_table(report: &Report, rows: usize) -> String {
    let mut t = Table::new();
    t.load_preset(UTF8_FULL_CONDENSED);
    t.set_header(["event", "frames", "time (s)", "count", "worst"]);
    for e in report.events.iter().take(rows) {
        t.add_row([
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
    let more = report.events.len().saturating_sub(rows);
    if more > 0 {
        format!("{t}\n... and {more} more (all in the report)")
    } else {
        t.to_string()
    }
}

/// The per-frame table (frames with a ground truth).
pub fn frames_table(report: &Report) -> String {
    let mut t = Table::new();
    t.load_preset(UTF8_FULL_CONDENSED);
    let mut head = vec!["frame".to_string(), "clip".to_string()];
    head.extend(TABLE_METRICS.iter().map(|m| header(*m).to_string()));
    t.set_header(head);
    for f in report
        .frames
        .iter()
        .filter(|f| f.record.trajectory.is_some() || f.record.confidence.is_some())
    {
        let mut row = vec![
            f.record.frame.to_string(),
            f.record.clip.clone().unwrap_or_default(),
        ];
        row.extend(TABLE_METRICS.iter().map(|m| fmt(m.of(&f.record))));
        t.add_row(row);
    }
    t.to_string()
}

/// Episodes the summary lists (the Events view has them all).
const MARKDOWN_EPISODES: usize = 50;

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
    let _ = writeln!(md, "| | |\n|---|---|");
    let _ = writeln!(md, "| recordings | {} |", s.recordings.join(", "));
    let _ = writeln!(md, "| trajectory model | {} |", s.trajectory_model);
    let _ = writeln!(md, "| confidence model | {} |", s.confidence_model);
    let backend = match &s.onnxruntime {
        Some(v) => format!("{} ({v})", s.backend),
        None => s.backend.clone(),
    };
    let _ = writeln!(
        md,
        "| backend | {backend}, {} workers x {} threads |",
        s.workers, s.intra_threads
    );
    let _ = writeln!(
        md,
        "| frames | {} replayed, {} with ground truth, {} failed |",
        report.frames_total, report.frames_annotated, report.frames_failed
    );
    let _ = writeln!(
        md,
        "| speed | {:.1} frames/s ({:.1} s) |\n",
        report.frames_per_s, report.elapsed_s
    );
    let _ = writeln!(
        md,
        "## Metrics (mean per clip; trajectory in the paper's 128 x 128 frame)\n"
    );
    let sum = &report.summary;
    let rows = sum
        .clips
        .iter()
        .map(|c| {
            (
                c.clip.clone().unwrap_or_else(|| "(none)".into()),
                c.frames,
                &c.metrics,
            )
        })
        .chain(std::iter::once((
            "**run**".to_string(),
            sum.frames,
            &sum.metrics,
        )));
    markdown_means(&mut md, "clip", rows);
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
            let _ = writeln!(md, "* **{}**: {}", header(*m), list.join(", "));
        }
    }
    if !report.events.is_empty() {
        let _ = writeln!(
            md,
            "\n## Episodes\n\nEach is a row of the *Events* view at its start.\n"
        );
        let _ = writeln!(md, "| event | frames | time (s) | count | worst |");
        let _ = writeln!(md, "|---|---|---|---|---|");
        for e in report.events.iter().take(MARKDOWN_EPISODES) {
            let _ = writeln!(
                md,
                "| {:?} | {}-{} | {:.1}-{:.1} | {} | {} |",
                e.kind,
                e.start_frame,
                e.end_frame,
                run_time_s(report, e.start_ns),
                run_time_s(report, e.end_ns),
                e.frames,
                e.worst.map_or_else(
                    || "-".into(),
                    |w| format!("{} (frame {})", fmt(Some(w)), e.worst_frame)
                )
            );
        }
        let more = report.events.len().saturating_sub(MARKDOWN_EPISODES);
        if more > 0 {
            let _ = writeln!(md, "\n... and {more} more (all in the Events view).");
        }
    }
    if let Some(c) = &report.compare {
        let _ = writeln!(
            md,
            "\n## A/B: B = {} + {}\n\nB − A; verdict: **{}**, {} regression frames.\n",
            c.trajectory_model_b,
            c.confidence_model_b,
            verdict_name(c),
            c.regressions.len()
        );
        let head = ab_header();
        let _ = writeln!(md, "| {} |", head.join(" | "));
        let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
        for (name, n, cells) in ab_rows(c) {
            let _ = writeln!(md, "| {name} | {n} | {} |", cells.join(" | "));
        }
    }
    if !report.problems.is_empty() {
        let _ = writeln!(md, "\n## Recording problems\n");
        for (kind, n) in &report.problems {
            let _ = writeln!(md, "* {kind}: {n}");
        }
    }
    md
}
