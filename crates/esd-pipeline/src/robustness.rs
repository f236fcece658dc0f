//! The robustness protocol (the paper's Table I): every annotated frame under each corruption at
//! each severity, both models, metrics against the ground truth — the loop over the run's frames,
//! the per-frame records of every condition (metrics only, no images), their aggregation per
//! corruption and severity, and the pure serialisers of the table (terminal, markdown, JSON, CSV).

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use strum::VariantArray as _;

use comfy_table::{Table, presets::UTF8_FULL_CONDENSED};
use serde::Serialize;

use crate::error::Error;
use crate::{FrameResult, Prepared, RunConfig, RunOutcome};
use esd_core::corrupt::{Corruption, Group, Severity};
use esd_core::image::Jpeg;
use esd_core::metrics::{FrameRecord, Metric, Summary, summarize_metrics};

/// One condition a frame is run under: `None` for the clean frame.
pub type Condition = Option<(Corruption, Severity)>;

/// Which corruptions, severities and seed; whether the workers keep each condition's frame.
#[derive(Debug, Clone)]
pub struct RobustnessOptions {
    pub corruptions: Vec<Corruption>,
    pub severities: Vec<Severity>,
    pub seed: u64,
    /// Keep each condition's (corrupted) frame as a JPEG at this scale, encoded in the workers
    /// (for the robustness recording).
    pub keep_frames: Option<f32>,
}

impl RobustnessOptions {
    pub fn new(corruptions: Vec<Corruption>, severities: Vec<Severity>) -> RobustnessOptions {
        RobustnessOptions {
            corruptions,
            severities,
            seed: 0,
            keep_frames: None,
        }
    }

    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Keep each condition's frame as a JPEG at `scale` (see [`ConditionFrame::jpeg`]).
    pub fn with_keep_frames(mut self, scale: Option<f32>) -> Self {
        self.keep_frames = scale;
        self
    }

    /// What the run must keep of each frame for this protocol (the decoded frame, to re-encode
    /// it): call before preparing the run.
    pub fn configure(&self, config: &mut RunConfig) {
        config.frame.keep_rgb |= self.keep_frames.is_some();
    }

    /// Every condition one frame is run under: clean first, then each corruption at each severity.
    pub fn conditions(&self) -> Vec<Condition> {
        let mut out = vec![None];
        for c in &self.corruptions {
            out.extend(self.severities.iter().map(|s| Some((*c, *s))));
        }
        out
    }
}

/// One frame under one condition, as the workers hand it to the caller.
#[derive(Debug, Clone)]
pub struct ConditionFrame {
    pub condition: Condition,
    pub result: FrameResult,
    /// The (corrupted) frame, with [`RobustnessOptions::keep_frames`].
    pub jpeg: Option<Jpeg>,
}

/// What the protocol did.
#[derive(Debug, Clone)]
pub struct RobustnessRun {
    pub table: RobustnessTable,
    /// Frame runs (a frame under one condition) that could not be processed.
    pub failed: u64,
    pub outcome: RunOutcome,
}

/// Runs every annotated frame of `prepared` under every condition in the worker pool;
/// `on_frame` gets each frame's conditions, in frame order. Only the per-frame metrics are kept.
pub fn run<E: From<Error> + Send>(
    prepared: &Prepared,
    options: &RobustnessOptions,
    stop: &AtomicBool,
    mut on_frame: impl FnMut(Vec<ConditionFrame>) -> std::result::Result<(), E>,
) -> std::result::Result<RobustnessRun, E> {
    if options.keep_frames.is_some() && !prepared.config.frame.keep_rgb {
        return Err(Error::internal(
            "robustness: keeping the frames needs RobustnessOptions::configure before the run is prepared",
        )
        .into());
    }
    let conditions = options.conditions();
    let started = Instant::now();
    let mut records = ConditionRecords::default();
    let mut failed = 0u64;
    let outcome = prepared.run_frames(
        stop,
        |_| {},
        |f| f.annotation.is_some() || f.gt_confidence.is_some(),
        |p, frame| {
            conditions
                .iter()
                .map(|c| {
                    let mut result =
                        p.process_with(frame.clone(), c.map(|(c, s)| (c, s, options.seed)), false);
                    let rgb = result.rgb.take();
                    let jpeg = options
                        .keep_frames
                        .zip(rgb)
                        .and_then(|(scale, rgb)| Jpeg::encode(&rgb, scale).ok());
                    ConditionFrame {
                        condition: *c,
                        result,
                        jpeg,
                    }
                })
                .collect::<Vec<_>>()
        },
        |frames: Vec<ConditionFrame>| {
            for f in &frames {
                failed += u64::from(f.result.failed());
                records.push(f.condition, f.result.record.clone());
            }
            on_frame(frames)
        },
    )?;
    let mut table = RobustnessTable::build(records, options, started.elapsed().as_secs_f64());
    table.recordings = prepared
        .config
        .recordings
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    Ok(RobustnessRun {
        table,
        failed,
        outcome,
    })
}

/// The records of every frame under each condition, in frame order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ConditionRecords(HashMap<Condition, Vec<FrameRecord>>);

impl ConditionRecords {
    pub fn push(&mut self, condition: Condition, record: FrameRecord) {
        self.0.entry(condition).or_default().push(record);
    }

    /// Appends every record of `other`, condition by condition.
    pub fn extend(&mut self, other: &ConditionRecords) {
        for (condition, records) in &other.0 {
            self.0
                .entry(*condition)
                .or_default()
                .extend(records.iter().cloned());
        }
    }

    fn take(&mut self, condition: Condition) -> Vec<FrameRecord> {
        self.0.remove(&condition).unwrap_or_default()
    }
}

/// The metrics of one corruption at one severity (or of the clean frames).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// `None` for the clean frames.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corruption: Option<Corruption>,
    /// 0 for the clean frames.
    pub severity: u8,
    pub frames: usize,
    pub metrics: BTreeMap<Metric, Summary>,
    /// Every frame's metrics under this condition, in frame order (reports of several
    /// recordings merge exactly from these).
    pub per_frame: Vec<FrameRecord>,
}

/// One corruption: its severities and their mean (the paper's number).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CorruptionRow {
    pub corruption: Corruption,
    pub group: Group,
    pub per_severity: Vec<Cell>,
    /// Mean over severities of each metric's per-severity mean.
    pub mean_over_severities: BTreeMap<Metric, f64>,
}

/// The whole table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessTable {
    /// The recordings whose frames the table holds (what a merge refuses to count twice).
    pub recordings: Vec<String>,
    pub frames: usize,
    pub seed: u64,
    pub clean: Cell,
    pub corruptions: Vec<CorruptionRow>,
    /// Mean over the corruptions of `mean_over_severities` (the paper's last column).
    pub mean: BTreeMap<Metric, f64>,
    pub elapsed_s: f64,
}

/// The metrics the table reports (confidence first, the paper's Table I; then the trajectory).
pub const TABLE_METRICS: [Metric; 6] = [
    Metric::Mae,
    Metric::Mse,
    Metric::Iou,
    Metric::Ade128,
    Metric::Fde128,
    Metric::Frechet128,
];

fn mean_of(values: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl RobustnessTable {
    /// Aggregates the per-frame records of every condition.
    pub fn build(
        mut records: ConditionRecords,
        options: &RobustnessOptions,
        elapsed_s: f64,
    ) -> RobustnessTable {
        let mut cell = |condition: Condition| {
            let per_frame = records.take(condition);
            Cell {
                corruption: condition.map(|(c, _)| c),
                severity: condition.map_or(0, |(_, s)| s.get()),
                frames: per_frame.len(),
                metrics: summarize_metrics(&per_frame),
                per_frame,
            }
        };
        let clean = cell(None);
        let corruptions: Vec<CorruptionRow> = options
            .corruptions
            .iter()
            .map(|c| {
                let per_severity: Vec<Cell> = options
                    .severities
                    .iter()
                    .map(|s| cell(Some((*c, *s))))
                    .collect();
                let mean_over_severities = TABLE_METRICS
                    .iter()
                    .filter_map(|m| {
                        mean_of(
                            per_severity
                                .iter()
                                .filter_map(|cell| cell.metrics.get(m)?.mean),
                        )
                        .map(|v| (*m, v))
                    })
                    .collect();
                CorruptionRow {
                    corruption: *c,
                    group: c.group(),
                    per_severity,
                    mean_over_severities,
                }
            })
            .collect();
        let mean = TABLE_METRICS
            .iter()
            .filter_map(|m| {
                mean_of(
                    corruptions
                        .iter()
                        .filter_map(|r| r.mean_over_severities.get(m).copied()),
                )
                .map(|v| (*m, v))
            })
            .collect();
        RobustnessTable {
            recordings: Vec::new(),
            frames: clean.frames,
            seed: options.seed,
            clean,
            corruptions,
            mean,
            elapsed_s,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the table serialises")
    }

    /// The columns in the paper's order, grouped (Noise, Blur, Weather, Digital).
    fn ordered(&self) -> Vec<&CorruptionRow> {
        let mut rows: Vec<&CorruptionRow> = self.corruptions.iter().collect();
        rows.sort_by_key(|r| {
            (
                Group::VARIANTS.iter().position(|g| *g == r.group),
                Corruption::VARIANTS.iter().position(|c| *c == r.corruption),
            )
        });
        rows
    }

    fn value(v: Option<f64>) -> String {
        match v {
            Some(v) if v.abs() >= 100.0 => format!("{v:.0}"),
            Some(v) => format!("{v:.2}"),
            None => "-".into(),
        }
    }

    /// Rows: metrics; columns: clean, each corruption (grouped), the mean. Values averaged over
    /// severities — the layout of the paper's Table I.
    fn table_rows(&self) -> (Vec<String>, Vec<String>, Vec<Vec<String>>) {
        let rows = self.ordered();
        let groups: Vec<String> = std::iter::once(String::new())
            .chain(std::iter::once(String::new()))
            .chain(rows.iter().map(|r| r.group.name().to_string()))
            .chain(std::iter::once(String::new()))
            .collect();
        let header: Vec<String> = std::iter::once("metric".to_string())
            .chain(std::iter::once("clean".to_string()))
            .chain(rows.iter().map(|r| r.corruption.name().to_string()))
            .chain(std::iter::once("mean".to_string()))
            .collect();
        let body = TABLE_METRICS
            .iter()
            .map(|m| {
                std::iter::once(m.name().to_string())
                    .chain(std::iter::once(Self::value(
                        self.clean.metrics.get(m).and_then(|s| s.mean),
                    )))
                    .chain(
                        rows.iter()
                            .map(|r| Self::value(r.mean_over_severities.get(m).copied())),
                    )
                    .chain(std::iter::once(Self::value(self.mean.get(m).copied())))
                    .collect()
            })
            .collect();
        (groups, header, body)
    }

    /// The per-severity MAE (and ADE in the 128 frame) of each corruption.
    fn severity_rows(&self, metric: Metric) -> (Vec<String>, Vec<Vec<String>>) {
        let severities: Vec<u8> = self.corruptions.first().map_or_else(Vec::new, |r| {
            r.per_severity.iter().map(|c| c.severity).collect()
        });
        let header = std::iter::once(format!("{} by severity", metric.name()))
            .chain(severities.iter().map(|s| s.to_string()))
            .chain(std::iter::once("mean".to_string()))
            .collect();
        let body = self
            .ordered()
            .iter()
            .map(|r| {
                std::iter::once(r.corruption.name().to_string())
                    .chain(
                        r.per_severity
                            .iter()
                            .map(|c| Self::value(c.metrics.get(&metric).and_then(|s| s.mean))),
                    )
                    .chain(std::iter::once(Self::value(
                        r.mean_over_severities.get(&metric).copied(),
                    )))
                    .collect()
            })
            .collect();
        (header, body)
    }

    pub fn terminal(&self) -> String {
        let mut out = String::new();
        let (groups, header, body) = self.table_rows();
        let mut t = Table::new();
        t.load_preset(UTF8_FULL_CONDENSED);
        t.set_header(header.iter().zip(&groups).map(|(h, g)| {
            if g.is_empty() {
                h.clone()
            } else {
                format!("{g}\n{h}")
            }
        }));
        for row in body {
            t.add_row(row);
        }
        let _ = writeln!(
            out,
            "Robustness ({} annotated frames, seed {}): mean over severities per corruption\n{t}",
            self.frames, self.seed
        );
        for metric in [Metric::Mae, Metric::Ade128] {
            let (header, body) = self.severity_rows(metric);
            let mut t = Table::new();
            t.load_preset(UTF8_FULL_CONDENSED);
            t.set_header(header);
            for row in body {
                t.add_row(row);
            }
            let _ = writeln!(out, "{t}");
        }
        out
    }

    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let (groups, header, body) = self.table_rows();
        let _ = writeln!(
            md,
            "# Robustness ({} annotated frames, seed {})\n",
            self.frames, self.seed
        );
        let _ = writeln!(
            md,
            "Mean over severities per corruption (the layout of the paper's Table I).\n"
        );
        let _ = writeln!(
            md,
            "| {} |",
            groups
                .iter()
                .map(|g| if g.is_empty() {
                    " ".to_string()
                } else {
                    g.clone()
                })
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(md, "|{}", "---|".repeat(groups.len()));
        let _ = writeln!(md, "| {} |", header.join(" | "));
        for row in body {
            let _ = writeln!(md, "| {} |", row.join(" | "));
        }
        for metric in [Metric::Mae, Metric::Ade128] {
            let (header, body) = self.severity_rows(metric);
            let _ = writeln!(
                md,
                "\n| {} |\n|{}",
                header.join(" | "),
                "---|".repeat(header.len())
            );
            for row in body {
                let _ = writeln!(md, "| {} |", row.join(" | "));
            }
        }
        md
    }

    /// One row per corruption and severity (clean as severity 0), every metric's mean.
    pub fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut header = vec![
            "corruption".to_string(),
            "group".to_string(),
            "severity".to_string(),
            "frames".to_string(),
        ];
        header.extend(TABLE_METRICS.iter().map(|m| m.name().to_string()));
        w.write_record(&header).expect("in memory");
        let mut write = |name: &str, group: &str, cell: &Cell| {
            let mut row = vec![
                name.to_string(),
                group.to_string(),
                cell.severity.to_string(),
                cell.frames.to_string(),
            ];
            row.extend(TABLE_METRICS.iter().map(|m| {
                cell.metrics
                    .get(m)
                    .and_then(|s| s.mean)
                    .map_or(String::new(), |v| v.to_string())
            }));
            w.write_record(&row).expect("in memory");
        };
        write("clean", "", &self.clean);
        for r in self.ordered() {
            for cell in &r.per_severity {
                write(r.corruption.name(), r.group.name(), cell);
            }
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
    }
}
