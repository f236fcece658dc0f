//! The dataset view of many per-recording reports (`esd-replay merge`): the figures per
//! recording, per clip and over the dataset computed exactly from every report's per-frame
//! values (never means of means), the failures and damaged recordings, and its pure serialisers
//! (JSON, long-format CSV, markdown, terminal tables); robustness tables merged per condition
//! from their per-frame records into one table (the robustness table's own serialisers).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use super::report::{
    MeansRow, TABLE_METRICS, distribution_table, fmt, header, markdown_means, means_table,
};
use crate::{Error, Result};
use esd_core::corrupt::{Corruption, Severity};
use esd_core::metrics::{
    ClipSummary, ConfidenceErrors, FrameRecord, Metric, Summary, TrajectoryErrors,
    TrajectoryMetrics, summarize, summarize_metrics, worst_k,
};
use esd_pipeline::robustness::{ConditionRecords, RobustnessOptions, RobustnessTable};

/// How the dataset is summarised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergeOptions {
    /// The metric the worst frames are ranked by.
    pub worst_by: Metric,
    /// How many worst frames are listed.
    pub worst_k: usize,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions {
            worst_by: Metric::Ade128,
            worst_k: 10,
        }
    }
}

impl MergeOptions {
    pub fn with_worst_by(mut self, metric: Metric) -> Self {
        self.worst_by = metric;
        self
    }

    pub fn with_worst_k(mut self, k: usize) -> Self {
        self.worst_k = k;
        self
    }
}

/// A metric as a report writes it: JSON has no NaN, so a NaN metric is `null`.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[derive(Deserialize)]
struct ErrorsJson {
    #[serde(deserialize_with = "nan_if_null")]
    ade: f64,
    #[serde(deserialize_with = "nan_if_null")]
    fde: f64,
    #[serde(deserialize_with = "nan_if_null")]
    frechet: f64,
}

impl From<ErrorsJson> for TrajectoryErrors {
    fn from(e: ErrorsJson) -> Self {
        TrajectoryErrors {
            ade: e.ade,
            fde: e.fde,
            frechet: e.frechet,
        }
    }
}

#[derive(Deserialize)]
struct TrajectoryJson {
    image_px: ErrorsJson,
    model_128: ErrorsJson,
    #[serde(default)]
    gt_index: usize,
}

#[derive(Deserialize)]
struct ConfidenceJson {
    #[serde(deserialize_with = "nan_if_null")]
    mae: f64,
    #[serde(deserialize_with = "nan_if_null")]
    mse: f64,
    #[serde(deserialize_with = "nan_if_null")]
    iou: f64,
}

/// A report's frame: its [`FrameRecord`] as JSON (NaN metrics as `null`).
#[derive(Deserialize)]
struct FrameJson {
    frame: u64,
    #[serde(default)]
    clip: Option<String>,
    #[serde(default)]
    trajectory: Option<TrajectoryJson>,
    #[serde(default)]
    confidence: Option<ConfidenceJson>,
}

impl FrameJson {
    /// The record, without the ground-truth points (the dataset does not need them).
    fn into_record(self) -> FrameRecord {
        FrameRecord {
            frame: self.frame,
            clip: self.clip,
            trajectory: self.trajectory.map(|t| TrajectoryMetrics {
                image_px: t.image_px.into(),
                model_128: t.model_128.into(),
                gt_index: t.gt_index,
                gt_points: Vec::new(),
            }),
            confidence: self.confidence.map(|c| ConfidenceErrors {
                mae: c.mae,
                mse: c.mse,
                iou: c.iou,
            }),
        }
    }
}

/// What the dataset reads of an `eval --json` / `replay --report` report.
#[derive(Deserialize)]
struct ReportJson {
    tool: String,
    recordings: Vec<String>,
    backend: String,
    trajectory_model: String,
    confidence_model: String,
    #[serde(default)]
    interrupted: bool,
    frames_total: u64,
    frames_failed: u64,
    #[serde(default)]
    frames_annotated: u64,
    #[serde(default)]
    events: serde_json::Value,
    /// Frames with an event per kind (the counts; `events` lists the episodes since #13).
    #[serde(default)]
    event_frames: Option<BTreeMap<String, u64>>,
    #[serde(default)]
    problems: BTreeMap<String, u64>,
    frames: Vec<FrameJson>,
}

/// One recording's report, as the dataset needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingReport {
    /// Where the report came from (its path).
    pub source: String,
    /// The recordings replayed (several files of one procedure).
    pub recordings: Vec<String>,
    pub setup: Setup,
    pub interrupted: bool,
    pub frames_total: u64,
    pub frames_failed: u64,
    pub frames_annotated: u64,
    /// The report's `events`, as written (its episodes; counts per kind in older reports),
    /// passed through with its recording.
    pub events: serde_json::Value,
    /// Frames with an event per kind (`event_frames`, or the counts of an older report's
    /// `events`), added up over the dataset.
    pub event_frames: BTreeMap<String, u64>,
    /// Damage found while reading the recordings, by kind.
    pub problems: BTreeMap<String, u64>,
    /// The frames with at least one metric, in order.
    pub records: Vec<FrameRecord>,
}

/// The models and engine of a run.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct Setup {
    pub backend: String,
    pub trajectory_model: String,
    pub confidence_model: String,
}

impl RecordingReport {
    /// Parses the JSON of an `eval --json` or `replay --report` report read from `path`.
    pub fn parse(path: &Path, json: &str) -> Result<RecordingReport> {
        let bad = |message: String| Error::Report {
            path: path.to_path_buf(),
            message,
        };
        let r: ReportJson = serde_json::from_str(json).map_err(|e| {
            bad(format!(
                "not a report of `esd-replay eval --json` or `replay --report`: {e}"
            ))
        })?;
        if r.tool != "esd-replay" {
            return Err(bad(format!("written by {:?}, not esd-replay", r.tool)));
        }
        if r.recordings.is_empty() {
            return Err(bad("names no recording".into()));
        }
        Ok(RecordingReport {
            source: path.display().to_string(),
            recordings: r.recordings,
            setup: Setup {
                backend: r.backend,
                trajectory_model: r.trajectory_model,
                confidence_model: r.confidence_model,
            },
            interrupted: r.interrupted,
            frames_total: r.frames_total,
            frames_failed: r.frames_failed,
            frames_annotated: r.frames_annotated,
            event_frames: r.event_frames.unwrap_or_else(|| {
                r.events
                    .as_object()
                    .into_iter()
                    .flatten()
                    .filter_map(|(kind, n)| Some((kind.clone(), n.as_u64()?)))
                    .collect()
            }),
            events: r.events,
            problems: r.problems,
            records: r
                .frames
                .into_iter()
                .filter(|f| f.trajectory.is_some() || f.confidence.is_some())
                .map(FrameJson::into_record)
                .collect(),
        })
    }

    /// The recording's name in the dataset: its files joined by `;` (a manifest line).
    pub fn name(&self) -> String {
        self.recordings.join(";")
    }
}

/// A recording or procedure without a usable result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// The report file, or the procedure that gave none.
    pub source: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recordings: Vec<String>,
    pub error: String,
}

/// One of the dataset's worst frames.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetWorstFrame {
    pub recording: String,
    pub frame: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    pub value: f64,
}

/// One recording in the dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingEntry {
    /// Its files joined by `;`.
    pub recording: String,
    /// The report it was read from.
    pub report: String,
    pub interrupted: bool,
    pub frames_total: u64,
    pub frames_failed: u64,
    pub frames_annotated: u64,
    /// Frames with at least one metric.
    pub frames: usize,
    pub metrics: BTreeMap<Metric, Summary>,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub problems: BTreeMap<String, u64>,
    #[serde(skip_serializing_if = "serde_json::Value::is_null")]
    pub events: serde_json::Value,
}

/// One clip of one recording (clip ids are only unique within a recording).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipEntry {
    pub recording: String,
    #[serde(flatten)]
    pub summary: ClipSummary,
}

/// A model pair and engine, and how many reports used it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetupUse {
    #[serde(flatten)]
    pub setup: Setup,
    pub reports: usize,
}

/// The dataset: every report's frames together.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Dataset {
    pub tool: &'static str,
    pub version: &'static str,
    /// Reports merged.
    pub reports: usize,
    pub frames_total: u64,
    pub frames_failed: u64,
    pub frames_annotated: u64,
    /// Frames with at least one metric.
    pub frames: usize,
    /// Over every frame of every recording.
    pub metrics: BTreeMap<Metric, Summary>,
    pub worst_by: Metric,
    pub worst: Vec<DatasetWorstFrame>,
    /// The model pairs and engines used (more than one: the figures mix models).
    pub setups: Vec<SetupUse>,
    /// The reports' event counts per kind, added up.
    pub events: BTreeMap<String, u64>,
    /// The recordings' damage by kind, added up.
    pub problems: BTreeMap<String, u64>,
    pub recordings: Vec<RecordingEntry>,
    pub clips: Vec<ClipEntry>,
    /// Recordings with damage found while reading them.
    pub damaged: Vec<String>,
    /// Reports that could not be read, recordings without a frame, with failed frames or
    /// interrupted, and the procedures that gave no report.
    pub failures: Vec<Failure>,
}

impl Dataset {
    /// Merges `reports` (in this order); `failures` are listed as they are, before those found
    /// in the reports. Two reports of the same recordings are an error (their frames would count
    /// twice).
    pub fn build(
        reports: &[RecordingReport],
        mut failures: Vec<Failure>,
        options: MergeOptions,
    ) -> Result<Dataset> {
        let mut seen: BTreeMap<&[String], &str> = BTreeMap::new();
        for r in reports {
            if let Some(first) = seen.insert(r.recordings.as_slice(), &r.source) {
                return Err(Error::invalid(format!(
                    "{} and {} are reports of the same recordings ({}): their frames would count twice",
                    first,
                    r.source,
                    r.name()
                )));
            }
        }

        // Every frame with a metric, numbered across the dataset so that `worst_k` ranks them
        // all at once (ties: earlier report, then earlier frame).
        let mut all: Vec<FrameRecord> = Vec::new();
        let mut origin: Vec<(usize, u64)> = Vec::new();
        for (i, r) in reports.iter().enumerate() {
            for rec in &r.records {
                origin.push((i, rec.frame));
                all.push(FrameRecord {
                    frame: all.len() as u64,
                    ..rec.clone()
                });
            }
        }
        let worst = worst_k(&all, options.worst_by, options.worst_k)
            .into_iter()
            .map(|w| {
                let (i, frame) = origin[w.frame as usize];
                DatasetWorstFrame {
                    recording: reports[i].name(),
                    frame,
                    clip: w.clip,
                    value: w.value,
                }
            })
            .collect();

        let mut setups: BTreeMap<&Setup, usize> = BTreeMap::new();
        let mut events: BTreeMap<String, u64> = BTreeMap::new();
        let mut problems: BTreeMap<String, u64> = BTreeMap::new();
        let mut damaged = Vec::new();
        let mut recordings = Vec::new();
        let mut clips = Vec::new();
        for r in reports {
            *setups.entry(&r.setup).or_default() += 1;
            for (kind, n) in &r.event_frames {
                *events.entry(kind.clone()).or_default() += n;
            }
            for (kind, n) in &r.problems {
                *problems.entry(kind.clone()).or_default() += n;
            }
            if !r.problems.is_empty() {
                damaged.push(r.name());
            }
            if r.frames_total == 0 && !r.interrupted {
                let damage: Vec<String> =
                    r.problems.iter().map(|(k, n)| format!("{k} {n}")).collect();
                failures.push(Failure {
                    source: r.source.clone(),
                    recordings: r.recordings.clone(),
                    error: if damage.is_empty() {
                        "no frame could be read".into()
                    } else {
                        format!("no frame could be read (damage: {})", damage.join(", "))
                    },
                });
            }
            if r.frames_failed > 0 {
                failures.push(Failure {
                    source: r.source.clone(),
                    recordings: r.recordings.clone(),
                    error: format!(
                        "{} of {} frames could not be processed",
                        r.frames_failed, r.frames_total
                    ),
                });
            }
            if r.interrupted {
                failures.push(Failure {
                    source: r.source.clone(),
                    recordings: r.recordings.clone(),
                    error: format!(
                        "interrupted: the report holds the {} frames done before the stop",
                        r.frames_total
                    ),
                });
            }
            let summary = summarize(&r.records, options.worst_by, 0);
            clips.extend(summary.clips.into_iter().map(|c| ClipEntry {
                recording: r.name(),
                summary: c,
            }));
            recordings.push(RecordingEntry {
                recording: r.name(),
                report: r.source.clone(),
                interrupted: r.interrupted,
                frames_total: r.frames_total,
                frames_failed: r.frames_failed,
                frames_annotated: r.frames_annotated,
                frames: summary.frames,
                metrics: summary.metrics,
                problems: r.problems.clone(),
                events: r.events.clone(),
            });
        }
        Ok(Dataset {
            tool: "esd-replay",
            version: env!("CARGO_PKG_VERSION"),
            reports: reports.len(),
            frames_total: reports.iter().map(|r| r.frames_total).sum(),
            frames_failed: reports.iter().map(|r| r.frames_failed).sum(),
            frames_annotated: reports.iter().map(|r| r.frames_annotated).sum(),
            frames: all.len(),
            metrics: summarize_metrics(&all),
            worst_by: options.worst_by,
            worst,
            setups: setups
                .into_iter()
                .map(|(setup, reports)| SetupUse {
                    setup: setup.clone(),
                    reports,
                })
                .collect(),
            events,
            problems,
            recordings,
            clips,
            damaged,
            failures,
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the dataset serialises")
    }

    /// Every summary in long form: one row per scope (dataset, recording, clip) and metric.
    pub fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "scope",
            "recording",
            "clip",
            "frames",
            "metric",
            "count",
            "skipped",
            "mean",
            "median",
            "p90",
            "max",
        ])
        .expect("writing to memory");
        let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let mut write = |scope: &str,
                         recording: &str,
                         clip: &str,
                         frames: usize,
                         metrics: &BTreeMap<Metric, Summary>| {
            for (m, s) in metrics {
                w.write_record([
                    scope.to_string(),
                    recording.to_string(),
                    clip.to_string(),
                    frames.to_string(),
                    m.name().to_string(),
                    s.count.to_string(),
                    s.skipped.to_string(),
                    num(s.mean),
                    num(s.median),
                    num(s.p90),
                    num(s.max),
                ])
                .expect("writing to memory");
            }
        };
        write("dataset", "", "", self.frames, &self.metrics);
        for r in &self.recordings {
            write("recording", &r.recording, "", r.frames, &r.metrics);
        }
        for c in &self.clips {
            let s = &c.summary;
            write(
                "clip",
                &c.recording,
                s.clip.as_deref().unwrap_or_default(),
                s.frames,
                &s.metrics,
            );
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
    }

    fn recording_rows(&self) -> impl Iterator<Item = MeansRow<'_>> {
        self.recordings
            .iter()
            .map(|r| (short_name(&r.recording), r.frames, &r.metrics))
    }

    fn worst_line(&self) -> Option<String> {
        if self.worst.is_empty() {
            return None;
        }
        let worst: Vec<String> = self
            .worst
            .iter()
            .map(|w| {
                format!(
                    "{} frame {} ({:.2})",
                    short_name(&w.recording),
                    w.frame,
                    w.value
                )
            })
            .collect();
        Some(format!(
            "Worst frames by {}: {}",
            header(self.worst_by),
            worst.join(", ")
        ))
    }

    /// The counts, the per-recording means and the dataset's row, its distribution of each
    /// metric, the worst frames, failures and damaged recordings.
    pub fn terminal(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "{}", self.headline());
        let table = means_table(
            "recording",
            self.recording_rows().chain(std::iter::once((
                "dataset".to_string(),
                self.frames,
                &self.metrics,
            ))),
        );
        let _ = writeln!(
            out,
            "Mean per recording and over the dataset (frames with a ground truth):\n{table}"
        );
        let _ = writeln!(out, "Dataset:\n{}", distribution_table(&self.metrics));
        if let Some(line) = self.worst_line() {
            let _ = writeln!(out, "{line}");
        }
        if self.setups.len() > 1 {
            let _ = writeln!(
                out,
                "warning: the reports used {} different model pairs or engines",
                self.setups.len()
            );
        }
        if !self.damaged.is_empty() {
            let _ = writeln!(out, "Damaged recordings: {}", self.damaged.join(", "));
        }
        failure_lines(&mut out, &self.failures, "failed: ");
        out
    }

    fn headline(&self) -> String {
        format!(
            "{} recordings, {} frames ({} with ground truth, {} failed), {} failures",
            self.reports,
            self.frames_total,
            self.frames_annotated,
            self.frames_failed,
            self.failures.len()
        )
    }

    /// The dataset as a markdown document.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(md, "# esd-replay {}: dataset\n", self.version);
        let _ = writeln!(md, "{}\n", self.headline());
        let _ = writeln!(md, "| models | reports |\n|---|---|");
        for s in &self.setups {
            let _ = writeln!(
                md,
                "| {} + {} on {} | {} |",
                s.setup.trajectory_model, s.setup.confidence_model, s.setup.backend, s.reports
            );
        }
        let _ = writeln!(
            md,
            "\n## Dataset (every frame with a ground truth; trajectory in the 128 x 128 frame)\n"
        );
        let _ = writeln!(
            md,
            "| metric | count | skipped | mean | median | p90 | max |\n|---|---|---|---|---|---|---|"
        );
        for (m, s) in TABLE_METRICS
            .iter()
            .filter_map(|m| self.metrics.get(m).map(|s| (m, s)))
        {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                header(*m),
                s.count,
                s.skipped,
                fmt(s.mean),
                fmt(s.median),
                fmt(s.p90),
                fmt(s.max)
            );
        }
        if let Some(line) = self.worst_line() {
            let _ = writeln!(md, "\n{line}");
        }
        let _ = writeln!(md, "\n## Mean per recording\n");
        markdown_means(
            &mut md,
            "recording",
            self.recordings
                .iter()
                .map(|r| (r.recording.clone(), r.frames, &r.metrics))
                .chain(std::iter::once((
                    "**dataset**".to_string(),
                    self.frames,
                    &self.metrics,
                ))),
        );
        let _ = writeln!(md, "\n## Mean per clip\n");
        markdown_means(
            &mut md,
            "clip",
            self.clips.iter().map(|c| {
                let s = &c.summary;
                (
                    format!(
                        "{} / {}",
                        short_name(&c.recording),
                        s.clip.as_deref().unwrap_or("(none)")
                    ),
                    s.frames,
                    &s.metrics,
                )
            }),
        );
        if !self.events.is_empty() {
            let _ = writeln!(md, "\n## Events\n");
            for (kind, n) in &self.events {
                let _ = writeln!(md, "* {kind}: {n}");
            }
        }
        if !self.damaged.is_empty() {
            let _ = writeln!(md, "\n## Damaged recordings\n");
            for r in self.recordings.iter().filter(|r| !r.problems.is_empty()) {
                let kinds: Vec<String> = r
                    .problems
                    .iter()
                    .map(|(k, n)| format!("{k}: {n}"))
                    .collect();
                let _ = writeln!(md, "* {}: {}", r.recording, kinds.join(", "));
            }
        }
        markdown_failures(&mut md, &self.failures);
        md
    }
}

/// One report of `esd-replay eval --json` / `replay --report` or `robustness --json`.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    Recording(RecordingReport),
    Robustness(RobustnessReport),
}

impl Report {
    /// Parses the JSON of a report read from `path`: a robustness table (it has `clean` and
    /// `corruptions`) or an eval/replay report.
    pub fn parse(path: &Path, json: &str) -> Result<Report> {
        let robustness = serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(json)
            .is_ok_and(|m| m.contains_key("clean") && m.contains_key("corruptions"));
        if robustness {
            RobustnessReport::parse(path, json).map(Report::Robustness)
        } else {
            RecordingReport::parse(path, json).map(Report::Recording)
        }
    }

    /// Reads and parses a report file.
    pub fn read(path: &Path) -> Result<Report> {
        let json = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Report::parse(path, &json)
    }
}

/// A robustness table's cell as `robustness --json` writes it (its summaries are recomputed).
#[derive(Deserialize)]
struct CellJson {
    per_frame: Vec<FrameJson>,
}

#[derive(Deserialize)]
struct CorruptionRowJson {
    corruption: Corruption,
    per_severity: Vec<SeverityCellJson>,
}

#[derive(Deserialize)]
struct SeverityCellJson {
    severity: Severity,
    #[serde(flatten)]
    cell: CellJson,
}

/// What the merge reads of a `robustness --json` table.
#[derive(Deserialize)]
struct RobustnessJson {
    #[serde(default)]
    recordings: Vec<String>,
    seed: u64,
    #[serde(default)]
    elapsed_s: f64,
    clean: CellJson,
    corruptions: Vec<CorruptionRowJson>,
}

/// One recording's robustness table, as the merge needs it: its conditions and every frame's
/// record under each.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustnessReport {
    /// Where the table came from (its path).
    pub source: String,
    /// The recordings the table holds (empty in tables that predate the field).
    pub recordings: Vec<String>,
    pub seed: u64,
    pub corruptions: Vec<Corruption>,
    pub severities: Vec<Severity>,
    pub elapsed_s: f64,
    pub records: ConditionRecords,
}

impl RobustnessReport {
    /// Parses the JSON of a `robustness --json` table read from `path`.
    pub fn parse(path: &Path, json: &str) -> Result<RobustnessReport> {
        let bad = |message: String| Error::Report {
            path: path.to_path_buf(),
            message,
        };
        let t: RobustnessJson = serde_json::from_str(json).map_err(|e| {
            bad(format!(
                "not a robustness table of `esd-replay robustness --json` with per-frame \
                 metrics: {e}"
            ))
        })?;
        let corruptions: Vec<Corruption> = t.corruptions.iter().map(|r| r.corruption).collect();
        let severities: Vec<Severity> = t.corruptions.first().map_or_else(Vec::new, |r| {
            r.per_severity.iter().map(|c| c.severity).collect()
        });
        let mut records = ConditionRecords::default();
        for f in t.clean.per_frame {
            records.push(None, f.into_record());
        }
        for row in t.corruptions {
            let row_severities: Vec<Severity> =
                row.per_severity.iter().map(|c| c.severity).collect();
            if row_severities != severities {
                return Err(bad(format!(
                    "{} has severities {row_severities:?}, the table's first corruption {severities:?}",
                    row.corruption
                )));
            }
            for c in row.per_severity {
                for f in c.cell.per_frame {
                    records.push(Some((row.corruption, c.severity)), f.into_record());
                }
            }
        }
        Ok(RobustnessReport {
            source: path.display().to_string(),
            recordings: t.recordings,
            seed: t.seed,
            corruptions,
            severities,
            elapsed_s: t.elapsed_s,
            records,
        })
    }
}

/// Many recordings' robustness tables as one: each cell (clean, every corruption at every
/// severity) summarised from the frames of every recording under that condition together.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessDataset {
    pub tool: &'static str,
    pub version: &'static str,
    /// The tables merged, in order.
    pub reports: Vec<String>,
    /// Tables that could not be read, and the procedures that gave none.
    pub failures: Vec<Failure>,
    /// `elapsed_s` is the sum of the tables' run times.
    #[serde(flatten)]
    pub table: RobustnessTable,
}

impl RobustnessDataset {
    /// Merges `reports` (in this order); they must share their corruptions, severities and seed
    /// (else their cells would not be the same conditions).
    pub fn build(
        reports: &[RobustnessReport],
        failures: Vec<Failure>,
    ) -> Result<RobustnessDataset> {
        let mut seen: BTreeMap<&[String], &str> = BTreeMap::new();
        for r in reports.iter().filter(|r| !r.recordings.is_empty()) {
            if let Some(first) = seen.insert(r.recordings.as_slice(), &r.source) {
                return Err(Error::invalid(format!(
                    "{first} and {} are robustness tables of the same recordings ({}): their \
                     frames would count twice",
                    r.source,
                    r.recordings.join(";")
                )));
            }
        }
        let mut records = ConditionRecords::default();
        let options = match reports.first() {
            Some(first) => {
                for r in &reports[1..] {
                    if (&r.corruptions, &r.severities, r.seed)
                        != (&first.corruptions, &first.severities, first.seed)
                    {
                        return Err(Error::invalid(format!(
                            "{} and {} are robustness tables of different conditions (corruptions, \
                             severities or seed): their cells cannot be merged",
                            first.source, r.source
                        )));
                    }
                }
                RobustnessOptions::new(first.corruptions.clone(), first.severities.clone())
                    .with_seed(first.seed)
            }
            None => RobustnessOptions::new(Vec::new(), Vec::new()),
        };
        for r in reports {
            records.extend(&r.records);
        }
        let elapsed_s = reports.iter().map(|r| r.elapsed_s).sum();
        let mut table = RobustnessTable::build(records, &options, elapsed_s);
        table.recordings = reports
            .iter()
            .flat_map(|r| r.recordings.iter().cloned())
            .collect();
        Ok(RobustnessDataset {
            tool: "esd-replay",
            version: env!("CARGO_PKG_VERSION"),
            reports: reports.iter().map(|r| r.source.clone()).collect(),
            failures,
            table,
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the merged table serialises")
    }

    pub fn csv(&self) -> String {
        self.table.csv()
    }

    pub fn terminal(&self) -> String {
        let mut out = format!(
            "{} robustness tables merged, {} failures\n{}",
            self.reports.len(),
            self.failures.len(),
            self.table.terminal()
        );
        failure_lines(&mut out, &self.failures, "failed: ");
        out
    }

    pub fn markdown(&self) -> String {
        let mut md = self.table.markdown();
        let _ = writeln!(md, "\n{} robustness tables merged.", self.reports.len());
        markdown_failures(&mut md, &self.failures);
        md
    }
}

/// What `esd-replay merge` makes of its reports: a dataset of eval/replay reports, or one
/// robustness table.
#[derive(Debug, Clone, PartialEq)]
pub enum Merged {
    Dataset(Dataset),
    Robustness(RobustnessDataset),
}

impl Merged {
    /// Merges `reports`, all of one kind (mixing eval/replay reports and robustness tables is
    /// an error: they measure different things). Without any report, an empty dataset.
    pub fn build(
        reports: Vec<Report>,
        failures: Vec<Failure>,
        options: MergeOptions,
    ) -> Result<Merged> {
        let mut recordings = Vec::new();
        let mut robustness = Vec::new();
        for r in reports {
            match r {
                Report::Recording(r) => recordings.push(r),
                Report::Robustness(r) => robustness.push(r),
            }
        }
        match (recordings.first(), robustness.first()) {
            (Some(rec), Some(rob)) => Err(Error::invalid(format!(
                "cannot merge robustness tables ({}) with eval/replay reports ({}): merge each \
                 kind on its own",
                rob.source, rec.source
            ))),
            (None, Some(_)) => {
                RobustnessDataset::build(&robustness, failures).map(Merged::Robustness)
            }
            _ => Dataset::build(&recordings, failures, options).map(Merged::Dataset),
        }
    }

    pub fn failures(&self) -> &[Failure] {
        match self {
            Merged::Dataset(d) => &d.failures,
            Merged::Robustness(r) => &r.failures,
        }
    }

    pub fn to_json(&self) -> String {
        match self {
            Merged::Dataset(d) => d.to_json(),
            Merged::Robustness(r) => r.to_json(),
        }
    }

    pub fn csv(&self) -> String {
        match self {
            Merged::Dataset(d) => d.csv(),
            Merged::Robustness(r) => r.csv(),
        }
    }

    pub fn markdown(&self) -> String {
        match self {
            Merged::Dataset(d) => d.markdown(),
            Merged::Robustness(r) => r.markdown(),
        }
    }

    pub fn terminal(&self) -> String {
        match self {
            Merged::Dataset(d) => d.terminal(),
            Merged::Robustness(r) => r.terminal(),
        }
    }
}

/// The markdown section of the failures, if any.
fn markdown_failures(md: &mut String, failures: &[Failure]) {
    if !failures.is_empty() {
        let _ = writeln!(md, "\n## Failures\n");
        failure_lines(md, failures, "* ");
    }
}

/// One line per failure (`{prefix}{source}: {error}`).
fn failure_lines(out: &mut String, failures: &[Failure], prefix: &str) {
    for f in failures {
        let _ = writeln!(out, "{prefix}{}: {}", f.source, f.error);
    }
}

/// A recording's name for a table: its first file's stem, and how many more files it has.
fn short_name(recording: &str) -> String {
    let files: Vec<&str> = recording.split(';').collect();
    let stem = Path::new(files[0]).file_stem().map_or_else(
        || files[0].to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    match files.len() {
        1 => stem,
        n => format!("{stem} (+{})", n - 1),
    }
}
