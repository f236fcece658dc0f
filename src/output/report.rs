//! The run report and its pure serialisers: JSON (`--report`, `--json`), per-frame CSV, the
//! terminal tables and the markdown summary logged into the recording.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use comfy_table::{Table, presets::UTF8_FULL_CONDENSED};
use serde::Serialize;

use crate::metrics::{FrameRecord, Metric, RunSummary, Summary, summarize};
use crate::pipeline::{Event, EventKind, FrameResult, RunTotals};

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
}

impl FrameReport {
    pub fn of(r: &FrameResult) -> FrameReport {
        FrameReport {
            record: r.record.clone(),
            log_time_ns: r.log_time_ns,
            tip_confidence: r.tip_confidence,
            events: r.events.clone(),
        }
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
    pub stage_ms_per_frame: StageMs,
    /// The most results that waited in the reorder buffer for an earlier frame.
    pub reorder_buffer_max: usize,
    /// The process's peak resident memory so far (Linux), MiB.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_mib: Option<f64>,
    pub events: BTreeMap<EventKind, u64>,
    /// Damage found while reading the recordings, by kind.
    pub problems: BTreeMap<String, u64>,
    pub summary: RunSummary,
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
            reorder_buffer_max: totals.pool.max_reordered,
            peak_rss_mib: peak_rss_mib(),
            events: totals.events.clone(),
            problems: totals
                .problems
                .counts
                .iter()
                .map(|(k, v)| (format!("{k:?}"), *v))
                .collect(),
            summary: summarize(&with_metrics, Metric::Ade128, 5),
            frames,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the report serialises")
    }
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

pub(crate) fn header(m: Metric) -> &'static str {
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
    out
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
    if !report.events.is_empty() {
        let _ = writeln!(md, "\n## Events\n");
        for (kind, n) in &report.events {
            let _ = writeln!(md, "* {kind:?}: {n}");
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
