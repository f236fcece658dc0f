//! The robustness protocol (the paper's Table I): every annotated frame under each corruption at
//! each severity, both models, metrics against the ground truth — the loop over the run's frames,
//! the per-frame records of every condition (metrics only, no images), their aggregation per
//! corruption and severity, and the pure serialisers of the table (terminal, markdown, JSON, CSV).

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use strum::VariantArray as _;

use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::{FrameResult, Prepared, RunConfig, RunOutcome};
use esd_core::metrics::{FrameRecord, Metric, Summary, paper_metrics, summarize_metrics};
use esd_corrupt::{Corruption, Group, Severity};
use esd_image::Jpeg;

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorruptionRow {
    pub corruption: Corruption,
    pub group: Group,
    pub per_severity: Vec<Cell>,
    /// Mean over severities of each metric's per-severity mean.
    pub mean_over_severities: BTreeMap<Metric, f64>,
}

/// The whole table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
                let mean_over_severities = paper_metrics()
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
        let mean = paper_metrics()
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

    /// The corruptions in the paper's order, grouped (Noise, Blur, Weather, Digital).
    pub fn ordered(&self) -> Vec<&CorruptionRow> {
        let mut rows: Vec<&CorruptionRow> = self.corruptions.iter().collect();
        rows.sort_by_key(|r| {
            (
                Group::VARIANTS.iter().position(|g| *g == r.group),
                Corruption::VARIANTS.iter().position(|c| *c == r.corruption),
            )
        });
        rows
    }
}
