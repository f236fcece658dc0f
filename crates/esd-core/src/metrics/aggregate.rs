//! Aggregates of per-frame metrics: summaries (count, mean, median, p90, max) per clip and per
//! run, and the worst frames by a chosen metric. Non-finite values are skipped and counted.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{ConfidenceErrors, Metric, TrajectoryMetrics};

/// One frame's metrics, as the pipeline records them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Frame index in the run.
    pub frame: u64,
    /// Clip id of the frame's annotation, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryMetrics>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<ConfidenceErrors>,
    /// The predicted confidence (0..1) at the knife tip, on every frame with a projected tip
    /// (it needs no ground truth; the tables and the A/B compare it on the annotated frames).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_confidence: Option<f64>,
}

impl FrameRecord {
    /// Whether the frame has a metric (a ground truth to compare with).
    pub fn has_metrics(&self) -> bool {
        self.trajectory.is_some() || self.confidence.is_some()
    }
}

/// Summary statistics of one metric over a set of frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Finite values summarised.
    pub count: usize,
    /// Non-finite values (NaN, ±∞) left out.
    pub skipped: usize,
    /// `None` when `count` is 0.
    pub mean: Option<f64>,
    pub median: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    pub max: Option<f64>,
}

impl Summary {
    /// Summarises `values`, skipping (and counting) the non-finite ones. Median and p90 are
    /// linearly interpolated between order statistics (numpy's default `linear` method).
    pub fn from_values(values: impl IntoIterator<Item = f64>) -> Summary {
        let mut v = Vec::new();
        let mut skipped = 0;
        for x in values {
            if x.is_finite() {
                v.push(x);
            } else {
                skipped += 1;
            }
        }
        v.sort_by(f64::total_cmp);
        let count = v.len();
        Summary {
            count,
            skipped,
            mean: (count > 0).then(|| v.iter().sum::<f64>() / count as f64),
            median: percentile(&v, 0.5),
            p90: percentile(&v, 0.9),
            max: v.last().copied(),
        }
    }
}

/// The `q`-quantile (`q` in [0, 1], clamped) of ascending `sorted` values, linearly
/// interpolated at rank `q · (n - 1)`; `None` for no values.
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let q = if q.is_nan() { 0.5 } else { q.clamp(0.0, 1.0) };
    let rank = q * (n - 1) as f64;
    let lo = rank.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    let f = rank - lo as f64;
    Some(sorted[lo] + f * (sorted[hi] - sorted[lo]))
}

/// A summary of every metric that at least one of `records` carries.
pub fn summarize_metrics<'a>(
    records: impl IntoIterator<Item = &'a FrameRecord> + Clone,
) -> BTreeMap<Metric, Summary> {
    let mut out = BTreeMap::new();
    for m in Metric::all() {
        let values: Vec<f64> = records
            .clone()
            .into_iter()
            .filter_map(|r| m.of(r))
            .collect();
        if !values.is_empty() {
            out.insert(m, Summary::from_values(values));
        }
    }
    out
}

/// One of the worst frames by a metric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstFrame {
    pub frame: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    pub value: f64,
}

/// The order of [`worst_k`] on `(value, frame)` pairs: the worse value first (larger, or smaller
/// for IoU), then the earlier frame.
pub fn severity_order(metric: Metric, a: (f64, u64), b: (f64, u64)) -> std::cmp::Ordering {
    let by_value = if metric.higher_is_worse() {
        b.0.total_cmp(&a.0)
    } else {
        a.0.total_cmp(&b.0)
    };
    by_value.then(a.1.cmp(&b.1))
}

/// The `k` worst frames by `metric` (largest first, or smallest first for IoU), earlier frames
/// first on a tie. Frames without the metric or with a non-finite value are left out.
pub fn worst_k(records: &[FrameRecord], metric: Metric, k: usize) -> Vec<WorstFrame> {
    let mut v: Vec<(f64, &FrameRecord)> = records
        .iter()
        .filter_map(|r| metric.of(r).filter(|x| x.is_finite()).map(|x| (x, r)))
        .collect();
    v.sort_by(|a, b| severity_order(metric, (a.0, a.1.frame), (b.0, b.1.frame)));
    v.into_iter()
        .take(k)
        .map(|(value, r)| WorstFrame {
            frame: r.frame,
            clip: r.clip.clone(),
            value,
        })
        .collect()
}

/// The metrics of one clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipSummary {
    /// `None` for frames without a clip id.
    pub clip: Option<String>,
    pub frames: usize,
    pub metrics: BTreeMap<Metric, Summary>,
}

/// The metrics of a run: over all frames, per clip (in order of first appearance), and the
/// worst frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub frames: usize,
    pub metrics: BTreeMap<Metric, Summary>,
    pub clips: Vec<ClipSummary>,
    pub worst_by: Metric,
    pub worst: Vec<WorstFrame>,
}

/// Aggregates `records` per run and per clip, and lists the `k` worst frames by `worst_by`.
pub fn summarize(records: &[FrameRecord], worst_by: Metric, k: usize) -> RunSummary {
    let mut order: Vec<Option<&str>> = Vec::new();
    let mut groups: BTreeMap<Option<&str>, Vec<&FrameRecord>> = BTreeMap::new();
    for r in records {
        let key = r.clip.as_deref();
        groups
            .entry(key)
            .or_insert_with(|| {
                order.push(key);
                Vec::new()
            })
            .push(r);
    }
    let clips = order
        .into_iter()
        .map(|key| {
            let recs = &groups[&key];
            ClipSummary {
                clip: key.map(str::to_string),
                frames: recs.len(),
                metrics: summarize_metrics(recs.iter().copied()),
            }
        })
        .collect();
    RunSummary {
        frames: records.len(),
        metrics: summarize_metrics(records),
        clips,
        worst_by,
        worst: worst_k(records, worst_by, k),
    }
}
