//! The dataset view of many per-recording reports (`esd-replay merge`): the figures per
//! recording, per clip and over the dataset computed exactly from every report's per-frame
//! values (never means of means), the failures and damaged recordings, and its pure serialisers
//! (JSON, long-format CSV, markdown, terminal tables); robustness tables merged per condition
//! from their per-frame records into one table (the robustness table's own serialisers).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::export::Export;
use crate::report::{
    MeansRow, Report, ab_clip_table, ab_run_table, distribution_table, means_table, verdict_reason,
};
use crate::table::{TableModel, fmt};
use crate::{Error, Result};
use esd_core::metrics::{
    ClipSummary, FrameRecord, Metric, Summary, in_table_order, paper_metrics, summarize,
    summarize_metrics, worst_k,
};
use esd_corrupt::{Corruption, Severity};
use esd_pipeline::compare::{AbFrame, Comparison, Thresholds, compare};
use esd_pipeline::robustness::{ConditionRecords, RobustnessOptions, RobustnessTable};
use esd_pipeline::{Episode, EventKind};
use esd_recording::source::problems::FramesLost;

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

/// One recording's report, as the dataset needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingReport {
    /// Where the report came from (its path).
    pub source: String,
    /// The recordings replayed (several files of one procedure).
    pub recordings: Vec<String>,
    /// The Rerun recording's id (a catalog's segment id), when the run wrote one.
    pub recording_id: Option<String>,
    pub setup: Setup,
    pub interrupted: bool,
    pub frames_total: u64,
    pub frames_failed: u64,
    pub frames_lost: FramesLost,
    pub frames_annotated: u64,
    /// The report's episodes, passed through with its recording.
    pub events: Vec<Episode>,
    /// Frames with an event per kind, added up over the dataset.
    pub event_frames: BTreeMap<EventKind, u64>,
    /// Damage found while reading the recordings, by kind.
    pub problems: BTreeMap<String, u64>,
    /// The frames with at least one metric, in order.
    pub records: Vec<FrameRecord>,
    /// Model pair B's side of an A/B report.
    pub ab: Option<AbRecords>,
}

/// An A/B report's model pair B and its frames: A's record, B's record, the log time.
#[derive(Debug, Clone, PartialEq)]
pub struct AbRecords {
    pub trajectory_model_b: String,
    pub confidence_model_b: String,
    pub thresholds: Thresholds,
    pub frames: Vec<(FrameRecord, FrameRecord, u64)>,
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
        let mut de = serde_json::Deserializer::from_str(json);
        let r: Report = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let version = serde_json::from_str::<serde_json::Value>(json)
                .ok()
                .and_then(|v| v.get("version")?.as_str().map(str::to_string));
            bad(match version {
                Some(v) if v != env!("CARGO_PKG_VERSION") => format!(
                    "a report of esd-replay {v}, which this {} cannot read: {e}",
                    env!("CARGO_PKG_VERSION")
                ),
                _ => format!("not a report of `esd-replay eval --json` or `replay --report`: {e}"),
            })
        })?;
        if r.tool != "esd-replay" {
            return Err(bad(format!("written by {:?}, not esd-replay", r.tool)));
        }
        if r.setup.recordings.is_empty() {
            return Err(bad("names no recording".into()));
        }
        let ab = r.compare.as_ref().map(|c| AbRecords {
            trajectory_model_b: c.trajectory_model_b.clone(),
            confidence_model_b: c.confidence_model_b.clone(),
            thresholds: c.thresholds,
            frames: r
                .frames
                .iter()
                .filter_map(|f| Some((f.record.clone(), f.b_record()?, f.log_time_ns)))
                .collect(),
        });
        Ok(RecordingReport {
            source: path.display().to_string(),
            setup: Setup {
                backend: r.setup.backend,
                trajectory_model: r.setup.trajectory_model,
                confidence_model: r.setup.confidence_model,
            },
            recordings: r.setup.recordings,
            recording_id: r.recording_id,
            interrupted: r.interrupted,
            frames_total: r.frames_total,
            frames_failed: r.frames_failed,
            frames_lost: r.frames_lost,
            frames_annotated: r.frames_annotated,
            events: r.events,
            event_frames: r.event_frames,
            problems: r.problems,
            ab,
            records: r
                .frames
                .into_iter()
                .map(|f| f.record)
                .filter(FrameRecord::has_metrics)
                .map(|r| FrameRecord {
                    // the dataset does not need the ground-truth points
                    trajectory: r.trajectory.map(|t| esd_core::metrics::TrajectoryMetrics {
                        gt_points: Vec::new(),
                        ..t
                    }),
                    ..r
                })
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
    /// Its Rerun recording's id (the catalog's segment id), when the report names one: with
    /// `frame`, where a viewer opens it (`#when=frame@N`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_id: Option<String>,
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
    /// Its Rerun recording's id, when the report names one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_id: Option<String>,
    /// The report it was read from.
    pub report: String,
    pub interrupted: bool,
    pub frames_total: u64,
    pub frames_failed: u64,
    pub frames_lost: FramesLost,
    pub frames_annotated: u64,
    /// Frames with at least one metric.
    pub frames: usize,
    pub metrics: BTreeMap<Metric, Summary>,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub problems: BTreeMap<String, u64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<Episode>,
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
    pub tool: String,
    pub version: String,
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
    pub events: BTreeMap<EventKind, u64>,
    /// The recordings' damage by kind, added up.
    pub problems: BTreeMap<String, u64>,
    pub recordings: Vec<RecordingEntry>,
    pub clips: Vec<ClipEntry>,
    /// Recordings with damage found while reading them.
    pub damaged: Vec<String>,
    /// Reports that could not be read, recordings without a frame, with failed frames or
    /// interrupted, and the procedures that gave no report.
    pub failures: Vec<Failure>,
    /// The dataset's A/B comparison, when every report is one of the same model pair B: the
    /// clips of every recording pooled (their ids prefixed by the recording).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compare: Option<Comparison>,
}

/// The A/B comparison over every report's clips, when each report is an A/B report of the same
/// model pair B and thresholds (a report that differs is a failure).
fn pooled_comparison(
    reports: &[RecordingReport],
    failures: &mut Vec<Failure>,
) -> Option<Comparison> {
    let first = reports.first()?.ab.as_ref()?;
    let mut frames: Vec<(FrameRecord, FrameRecord, u64)> = Vec::new();
    for r in reports {
        let ab = r.ab.as_ref()?;
        if (
            &ab.trajectory_model_b,
            &ab.confidence_model_b,
            ab.thresholds,
        ) != (
            &first.trajectory_model_b,
            &first.confidence_model_b,
            first.thresholds,
        ) {
            failures.push(Failure {
                source: r.source.clone(),
                recordings: r.recordings.clone(),
                error: format!(
                    "compared against {} + {} (thresholds {:?}), the first report against {} + {} \
                     ({:?}): left out of the dataset's A/B comparison",
                    ab.trajectory_model_b,
                    ab.confidence_model_b,
                    ab.thresholds,
                    first.trajectory_model_b,
                    first.confidence_model_b,
                    first.thresholds
                ),
            });
            continue;
        }
        let prefixed = |rec: &FrameRecord| FrameRecord {
            clip: Some(format!(
                "{}/{}",
                short_name(&r.name()),
                rec.clip.as_deref().unwrap_or("(none)")
            )),
            ..rec.clone()
        };
        frames.extend(
            ab.frames
                .iter()
                .map(|(a, b, t)| (prefixed(a), prefixed(b), *t)),
        );
    }
    let ab_frames: Vec<AbFrame<'_>> = frames
        .iter()
        .map(|(a, b, t)| AbFrame::new(a, b, *t))
        .collect();
    Some(compare(
        &ab_frames,
        first.thresholds,
        first.trajectory_model_b.clone(),
        first.confidence_model_b.clone(),
    ))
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
                    recording_id: reports[i].recording_id.clone(),
                    frame,
                    clip: w.clip,
                    value: w.value,
                }
            })
            .collect();

        let mut setups: BTreeMap<&Setup, usize> = BTreeMap::new();
        let mut events: BTreeMap<EventKind, u64> = BTreeMap::new();
        let mut problems: BTreeMap<String, u64> = BTreeMap::new();
        let mut damaged = Vec::new();
        let mut recordings = Vec::new();
        let mut clips = Vec::new();
        for r in reports {
            *setups.entry(&r.setup).or_default() += 1;
            for (kind, n) in &r.event_frames {
                *events.entry(*kind).or_default() += n;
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
            if r.frames_lost.failures() > 0 {
                failures.push(Failure {
                    source: r.source.clone(),
                    recordings: r.recordings.clone(),
                    error: format!(
                        "{} frames lost to the recording's damage ({})",
                        r.frames_lost.failures(),
                        r.frames_lost.causes()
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
                recording_id: r.recording_id.clone(),
                report: r.source.clone(),
                interrupted: r.interrupted,
                frames_total: r.frames_total,
                frames_failed: r.frames_failed,
                frames_lost: r.frames_lost.clone(),
                frames_annotated: r.frames_annotated,
                frames: summary.frames,
                metrics: summary.metrics,
                problems: r.problems.clone(),
                events: r.events.clone(),
            });
        }
        let compare = pooled_comparison(reports, &mut failures);
        Ok(Dataset {
            tool: "esd-replay".into(),
            version: env!("CARGO_PKG_VERSION").into(),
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
            compare,
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the dataset serialises")
    }

    /// Every summary in long form: one row per scope (dataset, recording, clip) and metric; then
    /// the worst frames (scope `worst`, in rank order: the recording, its Rerun recording's id and
    /// the frame, where a viewer opens it).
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
            "recording_id",
            "rank",
            "frame",
            "value",
        ])
        .expect("writing to memory");
        let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let mut write = |scope: &str,
                         recording: &str,
                         recording_id: Option<&str>,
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
                    recording_id.unwrap_or_default().to_string(),
                    String::new(),
                    String::new(),
                    String::new(),
                ])
                .expect("writing to memory");
            }
        };
        write("dataset", "", None, "", self.frames, &self.metrics);
        for r in &self.recordings {
            write(
                "recording",
                &r.recording,
                r.recording_id.as_deref(),
                "",
                r.frames,
                &r.metrics,
            );
        }
        for c in &self.clips {
            let s = &c.summary;
            write(
                "clip",
                &c.recording,
                None,
                s.clip.as_deref().unwrap_or_default(),
                s.frames,
                &s.metrics,
            );
        }
        for (rank, f) in self.worst.iter().enumerate() {
            let mut row = vec![String::new(); 15];
            row[0] = "worst".into();
            row[1] = f.recording.clone();
            row[2] = f.clip.clone().unwrap_or_default();
            row[4] = self.worst_by.name().into();
            row[11] = f.recording_id.clone().unwrap_or_default();
            row[12] = (rank + 1).to_string();
            row[13] = f.frame.to_string();
            row[14] = format!("{}", f.value);
            w.write_record(&row).expect("writing to memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
    }

    /// The worst frames as a table: rank, recording, clip, frame, value, the recording's id.
    fn worst_table(&self) -> TableModel {
        let mut t = TableModel::new([
            "rank".to_string(),
            "recording".into(),
            "clip".into(),
            "frame".into(),
            self.worst_by.header().into(),
            "recording id".into(),
        ]);
        for (rank, f) in self.worst.iter().enumerate() {
            t.push([
                (rank + 1).to_string(),
                f.recording.clone(),
                f.clip.clone().unwrap_or_else(|| "-".into()),
                f.frame.to_string(),
                fmt(Some(f.value)),
                f.recording_id.clone().unwrap_or_else(|| "-".into()),
            ]);
        }
        t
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
            self.worst_by.header(),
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
            in_table_order(),
            self.recording_rows().chain(std::iter::once((
                "dataset".to_string(),
                self.frames,
                &self.metrics,
            ))),
        );
        let _ = writeln!(
            out,
            "Mean per recording and over the dataset (frames with a ground truth):\n{}",
            table.terminal()
        );
        let _ = writeln!(
            out,
            "Dataset:\n{}",
            distribution_table(&self.metrics).terminal()
        );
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
        if let Some(c) = &self.compare {
            let _ = writeln!(
                out,
                "A/B over the dataset's {} clips: B = {} + {} (B − A):\n{}\nVerdict: {} ({})",
                c.clips.len(),
                c.trajectory_model_b,
                c.confidence_model_b,
                ab_run_table(c).terminal(),
                c.verdict.name(),
                verdict_reason(c)
            );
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
        let mut setups = TableModel::new(["models", "reports"]);
        for s in &self.setups {
            setups.push([
                format!(
                    "{} + {} on {}",
                    s.setup.trajectory_model, s.setup.confidence_model, s.setup.backend
                ),
                s.reports.to_string(),
            ]);
        }
        let _ = writeln!(md, "{}", setups.markdown());
        let _ = writeln!(
            md,
            "\n## Dataset (every frame with a ground truth; trajectory in the 128 x 128 frame)\n"
        );
        let _ = writeln!(md, "{}", distribution_table(&self.metrics).markdown());
        if !self.worst.is_empty() {
            let _ = writeln!(
                md,
                "\n## Worst frames by {}\n\n{}",
                self.worst_by.header(),
                self.worst_table().markdown()
            );
        }
        let per_recording = means_table(
            "recording",
            paper_metrics(),
            self.recordings
                .iter()
                .map(|r| (r.recording.clone(), r.frames, &r.metrics))
                .chain(std::iter::once((
                    "**dataset**".to_string(),
                    self.frames,
                    &self.metrics,
                ))),
        );
        let _ = writeln!(
            md,
            "\n## Mean per recording\n\n{}",
            per_recording.markdown()
        );
        let per_clip = means_table(
            "clip",
            paper_metrics(),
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
        let _ = writeln!(md, "\n## Mean per clip\n\n{}", per_clip.markdown());
        if !self.events.is_empty() {
            let _ = writeln!(md, "\n## Events\n");
            for (kind, n) in &self.events {
                let _ = writeln!(md, "* {}: {n}", <&str>::from(*kind));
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
        if let Some(c) = &self.compare {
            let _ = writeln!(
                md,
                "\n## A/B over the dataset: B = {} + {}\n\nB − A over {} clips; verdict: **{}** \
                 ({}), {} regression frames.\n\n{}\n\nPer clip:\n\n{}",
                c.trajectory_model_b,
                c.confidence_model_b,
                c.clips.len(),
                c.verdict.name(),
                verdict_reason(c),
                c.regressions.len(),
                ab_run_table(c).markdown(),
                ab_clip_table(c).markdown()
            );
        }
        markdown_failures(&mut md, &self.failures);
        md
    }
}

impl Export for Dataset {
    fn json(&self) -> String {
        self.to_json()
    }

    fn csv(&self) -> String {
        Dataset::csv(self)
    }

    fn markdown(&self) -> String {
        Dataset::markdown(self)
    }

    fn terminal(&self) -> String {
        Dataset::terminal(self)
    }
}

/// One report of `esd-replay eval --json` / `replay --report` or `robustness --json`.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyReport {
    /// Boxed: a recording's report is several times the size of a robustness table's handle.
    Recording(Box<RecordingReport>),
    Robustness(RobustnessReport),
}

impl AnyReport {
    /// Parses the JSON of a report read from `path`: a robustness table (it has `clean` and
    /// `corruptions`) or an eval/replay report.
    pub fn parse(path: &Path, json: &str) -> Result<AnyReport> {
        let robustness = serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(json)
            .is_ok_and(|m| m.contains_key("clean") && m.contains_key("corruptions"));
        if robustness {
            RobustnessReport::parse(path, json).map(AnyReport::Robustness)
        } else {
            RecordingReport::parse(path, json).map(|r| AnyReport::Recording(Box::new(r)))
        }
    }

    /// Reads and parses a report file.
    pub fn read(path: &Path) -> Result<AnyReport> {
        let json = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        AnyReport::parse(path, &json)
    }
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
    /// Parses the JSON of a `robustness --json` table read from `path` (its summaries are
    /// recomputed from the per-frame records).
    pub fn parse(path: &Path, json: &str) -> Result<RobustnessReport> {
        let bad = |message: String| Error::Report {
            path: path.to_path_buf(),
            message,
        };
        let mut de = serde_json::Deserializer::from_str(json);
        let t: RobustnessTable = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            bad(format!(
                "not a robustness table of `esd-replay robustness --json` with per-frame \
                 metrics: {e}"
            ))
        })?;
        let severities_of = |cells: &[esd_pipeline::robustness::Cell]| {
            cells
                .iter()
                .map(|c| Severity::try_from(c.severity).map_err(|e| bad(e.to_string())))
                .collect::<Result<Vec<Severity>>>()
        };
        let corruptions: Vec<Corruption> = t.corruptions.iter().map(|r| r.corruption).collect();
        let severities: Vec<Severity> = match t.corruptions.first() {
            Some(r) => severities_of(&r.per_severity)?,
            None => Vec::new(),
        };
        let mut records = ConditionRecords::default();
        for f in t.clean.per_frame {
            records.push(None, f);
        }
        for row in t.corruptions {
            let row_severities = severities_of(&row.per_severity)?;
            if row_severities != severities {
                return Err(bad(format!(
                    "{} has severities {row_severities:?}, the table's first corruption {severities:?}",
                    row.corruption
                )));
            }
            for (c, severity) in row.per_severity.into_iter().zip(row_severities) {
                for f in c.per_frame {
                    records.push(Some((row.corruption, severity)), f);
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
    pub tool: String,
    pub version: String,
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
            tool: "esd-replay".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            reports: reports.iter().map(|r| r.source.clone()).collect(),
            failures,
            table,
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the merged table serialises")
    }

    pub fn csv(&self) -> String {
        crate::robustness::csv(&self.table)
    }

    pub fn terminal(&self) -> String {
        let mut out = format!(
            "{} robustness tables merged, {} failures\n{}",
            self.reports.len(),
            self.failures.len(),
            crate::robustness::terminal(&self.table)
        );
        failure_lines(&mut out, &self.failures, "failed: ");
        out
    }

    pub fn markdown(&self) -> String {
        let mut md = crate::robustness::markdown(&self.table);
        let _ = writeln!(md, "\n{} robustness tables merged.", self.reports.len());
        markdown_failures(&mut md, &self.failures);
        md
    }
}

/// What `esd-replay merge` makes of its reports: a dataset of eval/replay reports, or one
/// robustness table.
#[derive(Debug, Clone, PartialEq)]
pub enum Merged {
    Dataset(Box<Dataset>),
    Robustness(Box<RobustnessDataset>),
}

impl Merged {
    /// Merges `reports`, all of one kind (mixing eval/replay reports and robustness tables is
    /// an error: they measure different things). Without any report, an empty dataset.
    pub fn build(
        reports: Vec<AnyReport>,
        failures: Vec<Failure>,
        options: MergeOptions,
    ) -> Result<Merged> {
        let mut recordings = Vec::new();
        let mut robustness = Vec::new();
        for r in reports {
            match r {
                AnyReport::Recording(r) => recordings.push(*r),
                AnyReport::Robustness(r) => robustness.push(r),
            }
        }
        match (recordings.first(), robustness.first()) {
            (Some(rec), Some(rob)) => Err(Error::invalid(format!(
                "cannot merge robustness tables ({}) with eval/replay reports ({}): merge each \
                 kind on its own",
                rob.source, rec.source
            ))),
            (None, Some(_)) => RobustnessDataset::build(&robustness, failures)
                .map(|r| Merged::Robustness(Box::new(r))),
            _ => {
                Dataset::build(&recordings, failures, options).map(|d| Merged::Dataset(Box::new(d)))
            }
        }
    }

    pub fn failures(&self) -> &[Failure] {
        match self {
            Merged::Dataset(d) => &d.failures,
            Merged::Robustness(r) => &r.failures,
        }
    }
}

impl Export for Merged {
    fn json(&self) -> String {
        match self {
            Merged::Dataset(d) => d.to_json(),
            Merged::Robustness(r) => r.to_json(),
        }
    }

    fn csv(&self) -> String {
        match self {
            Merged::Dataset(d) => d.csv(),
            Merged::Robustness(r) => r.csv(),
        }
    }

    fn markdown(&self) -> String {
        match self {
            Merged::Dataset(d) => d.markdown(),
            Merged::Robustness(r) => r.markdown(),
        }
    }

    fn terminal(&self) -> String {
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
