//! The one metric table (docs/design.md#metrics): every metric a frame can carry, declared once
//! with its report key, CSV column, table header, unit, which way is better, its place in the
//! paper's tables and the A/B comparison, its Rerun curve, and the function that reads it from a
//! [`FrameRecord`]. Reports, tables, the Rerun layout, the A/B comparison, `merge` and the Python
//! checks (through [`table_json`]) follow it: adding a metric is one row here plus its function.

use std::sync::LazyLock;

use serde::Serialize;

use super::FrameRecord;

/// Which way a metric improves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Better {
    Lower,
    Higher,
}

/// A metric's curve in the Rerun recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Series {
    /// Entity path of the per-frame curve.
    pub path: &'static str,
    /// The series' name in the viewer.
    pub name: &'static str,
    /// The title of the plot it is drawn in (one plot per unit, the title names it).
    pub panel: &'static str,
}

/// The plot of the 0..1 curves (the margin IoU and the knife-tip confidence).
pub const UNIT_INTERVAL_PANEL: &str = "Margin IoU, knife-tip confidence (0..1)";

/// One row of the metric table.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MetricSpec {
    #[serde(skip)]
    pub metric: Metric,
    /// The report's key and the command line's name (`ade_128`).
    pub key: &'static str,
    /// The per-frame CSV's column.
    pub csv_column: &'static str,
    /// The header of table columns (`ADE (128)`).
    pub header: &'static str,
    /// The unit and scale of its values.
    pub unit: &'static str,
    pub better: Better,
    /// One of the paper's six (Table I and II): the worst frames, the markdown means and the
    /// robustness table list these.
    pub paper: bool,
    /// Compared in an A/B run (B − A per frame, per clip and over the run).
    pub ab: bool,
    /// Its per-frame curve, when the recording has one.
    pub series: Option<Series>,
    /// The colour of its curves (its own and its A/B delta).
    pub rgb: [u8; 3],
    /// Place in tables (columns left to right).
    pub rank: u8,
    /// Where a report's frame holds it (JSON keys from the frame down).
    pub frame_path: &'static [&'static str],
    #[serde(skip)]
    pub value: fn(&FrameRecord) -> Option<f64>,
}

/// The table: one row per metric, each row `Variant = "key" { fields }`, in the order of the
/// report's JSON keys; `rank` orders the columns of tables.
macro_rules! metric_table {
    ($($(#[doc = $doc:literal])* $variant:ident = $key:literal { $($field:ident: $value:expr),* $(,)? })*) => {
        /// Every metric a frame can carry, named as in the reports and on the command line
        /// (`ade_128`); see [`MetricSpec`] for each one's row.
        #[derive(
            Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash,
            serde::Serialize, serde::Deserialize,
        )]
        pub enum Metric {
            $($(#[doc = $doc])* #[serde(rename = $key)] $variant,)*
        }

        /// The rows, in the order of [`Metric`]'s variants.
        pub const METRICS: &[MetricSpec] = &[
            $(MetricSpec { metric: Metric::$variant, key: $key, $($field: $value),* },)*
        ];
    };
}

const fn series(path: &'static str, name: &'static str, panel: &'static str) -> Option<Series> {
    Some(Series { path, name, panel })
}

metric_table! {
    /// ADE in image pixels.
    Ade = "ade" {
        frame_path: &["trajectory", "image_px", "ade"],
        csv_column: "ade_px", header: "ADE (px)", unit: "px", better: Better::Lower,
        paper: false, ab: false, rank: 6,
        series: series("metrics/trajectory/ade", "ADE (px)", "Trajectory error (px)"), rgb: [230, 80, 60],
        value: |r| r.trajectory.as_ref().map(|t| t.image_px.ade),
    }
    /// FDE in image pixels.
    Fde = "fde" {
        frame_path: &["trajectory", "image_px", "fde"],
        csv_column: "fde_px", header: "FDE (px)", unit: "px", better: Better::Lower,
        paper: false, ab: false, rank: 7,
        series: series("metrics/trajectory/fde", "FDE (px)", "Trajectory error (px)"), rgb: [240, 170, 40],
        value: |r| r.trajectory.as_ref().map(|t| t.image_px.fde),
    }
    /// Discrete Fréchet distance in image pixels.
    Frechet = "frechet" {
        frame_path: &["trajectory", "image_px", "frechet"],
        csv_column: "frechet_px", header: "FD (px)", unit: "px", better: Better::Lower,
        paper: false, ab: false, rank: 8,
        series: series("metrics/trajectory/frechet", "Fréchet (px)", "Trajectory error (px)"), rgb: [150, 90, 220],
        value: |r| r.trajectory.as_ref().map(|t| t.image_px.frechet),
    }
    /// ADE in the paper's 128 x 128 frame (Table II).
    Ade128 = "ade_128" {
        frame_path: &["trajectory", "model_128", "ade"],
        csv_column: "ade_128", header: "ADE (128)", unit: "px at 128 x 128", better: Better::Lower,
        paper: true, ab: true, rank: 0, series: None, rgb: [230, 80, 60],
        value: |r| r.trajectory.as_ref().map(|t| t.model_128.ade),
    }
    /// FDE in the paper's 128 x 128 frame.
    Fde128 = "fde_128" {
        frame_path: &["trajectory", "model_128", "fde"],
        csv_column: "fde_128", header: "FDE (128)", unit: "px at 128 x 128", better: Better::Lower,
        paper: true, ab: true, rank: 1, series: None, rgb: [240, 170, 40],
        value: |r| r.trajectory.as_ref().map(|t| t.model_128.fde),
    }
    /// Fréchet distance in the paper's 128 x 128 frame.
    Frechet128 = "frechet_128" {
        frame_path: &["trajectory", "model_128", "frechet"],
        csv_column: "frechet_128", header: "FD (128)", unit: "px at 128 x 128",
        better: Better::Lower, paper: true, ab: true, rank: 2, series: None, rgb: [150, 90, 220],
        value: |r| r.trajectory.as_ref().map(|t| t.model_128.frechet),
    }
    /// Confidence-map MAE on the 0..255 scale (Table I).
    Mae = "mae" {
        frame_path: &["confidence", "mae"],
        csv_column: "mae", header: "MAE", unit: "0..255", better: Better::Lower,
        paper: true, ab: true, rank: 3,
        series: series("metrics/confidence/mae", "MAE (0..255)", "Confidence MAE (0..255)"), rgb: [40, 150, 230],
        value: |r| r.confidence.as_ref().map(|c| c.mae),
    }
    /// Confidence-map MSE on the 0..255 scale.
    Mse = "mse" {
        frame_path: &["confidence", "mse"],
        csv_column: "mse", header: "MSE", unit: "0..255²", better: Better::Lower,
        paper: true, ab: true, rank: 4,
        series: series("metrics/confidence/mse", "MSE (0..255²)", "Confidence MSE (0..255²)"), rgb: [20, 90, 160],
        value: |r| r.confidence.as_ref().map(|c| c.mse),
    }
    /// Safety-margin IoU.
    Iou = "iou" {
        frame_path: &["confidence", "iou"],
        csv_column: "iou", header: "IoU", unit: "0..1", better: Better::Higher,
        paper: true, ab: true, rank: 5,
        series: series("metrics/confidence/iou", "margin IoU", UNIT_INTERVAL_PANEL), rgb: [60, 180, 90],
        value: |r| r.confidence.as_ref().map(|c| c.iou),
    }
    /// The predicted confidence (0..1) at the knife tip: where the knife went, how sure the
    /// safety-margin model was (no ground truth needed; a frame has it wherever a tip projects).
    TipConfidence = "tip_confidence" {
        frame_path: &["tip_confidence"],
        csv_column: "tip_confidence", header: "Tip conf.", unit: "0..1", better: Better::Higher,
        paper: false, ab: true, rank: 9,
        series: series("metrics/tip_confidence", "knife-tip confidence", UNIT_INTERVAL_PANEL), rgb: [220, 60, 160],
        value: |r| r.tip_confidence,
    }
}

static IN_TABLE_ORDER: LazyLock<Vec<Metric>> = LazyLock::new(|| {
    let mut v: Vec<&MetricSpec> = METRICS.iter().collect();
    v.sort_by_key(|s| s.rank);
    v.into_iter().map(|s| s.metric).collect()
});

static PAPER: LazyLock<Vec<Metric>> = LazyLock::new(|| {
    in_table_order()
        .iter()
        .copied()
        .filter(|m| m.spec().paper)
        .collect()
});

static AB: LazyLock<Vec<Metric>> = LazyLock::new(|| {
    in_table_order()
        .iter()
        .copied()
        .filter(|m| m.spec().ab)
        .collect()
});

/// Every metric, in the order of table columns.
pub fn in_table_order() -> &'static [Metric] {
    &IN_TABLE_ORDER
}

/// The paper's six, in the order of table columns.
pub fn paper_metrics() -> &'static [Metric] {
    &PAPER
}

/// The metrics an A/B comparison reports, in the order of table columns.
pub fn ab_metrics() -> &'static [Metric] {
    &AB
}

/// The table as JSON (in table order), for tools outside the crate: `tests/python/check_rrd.py`
/// reads it.
pub fn table_json() -> String {
    let rows: Vec<&MetricSpec> = in_table_order().iter().map(|m| m.spec()).collect();
    serde_json::to_string_pretty(&rows).expect("the metric table serialises")
}

impl Metric {
    /// Every metric, in the order of its variants (and of the report's JSON keys).
    pub fn all() -> impl Iterator<Item = Metric> {
        METRICS.iter().map(|s| s.metric)
    }

    /// The metric's row of the table.
    pub fn spec(self) -> &'static MetricSpec {
        &METRICS[self as usize]
    }

    /// The name used in reports and on the command line (the serde name).
    pub fn name(self) -> &'static str {
        self.spec().key
    }

    /// The header of its table columns.
    pub fn header(self) -> &'static str {
        self.spec().header
    }

    /// Whether a larger value is a worse frame.
    pub fn higher_is_worse(self) -> bool {
        self.spec().better == Better::Lower
    }

    /// The metric's value in `rec`; `None` when the frame has no such metric (it may be NaN).
    pub fn of(self, rec: &FrameRecord) -> Option<f64> {
        (self.spec().value)(rec)
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no metric's key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no metric is named {name:?} (one of: {known})")]
pub struct UnknownMetric {
    pub name: String,
    pub known: String,
}

impl std::str::FromStr for Metric {
    type Err = UnknownMetric;

    fn from_str(s: &str) -> Result<Metric, UnknownMetric> {
        Metric::all()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMetric {
                name: s.to_string(),
                known: Metric::all()
                    .map(Metric::name)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_is_its_variants_and_names_are_unique() {
        // Catches: a row out of the variants' order (`spec()` indexes by variant), two metrics
        // sharing a key, column, header or rank.
        for (i, s) in METRICS.iter().enumerate() {
            assert_eq!(s.metric as usize, i, "{}", s.key);
        }
        for pick in [
            |s: &MetricSpec| s.key.to_string(),
            |s: &MetricSpec| s.csv_column.to_string(),
            |s: &MetricSpec| s.header.to_string(),
            |s: &MetricSpec| s.rank.to_string(),
        ] {
            let mut v: Vec<String> = METRICS.iter().map(pick).collect();
            v.sort();
            v.dedup();
            assert_eq!(v.len(), METRICS.len());
        }
        assert_eq!(paper_metrics().len(), 6);
    }

    #[test]
    fn each_frame_path_leads_to_the_value_the_metric_reads() {
        // Catches: a `frame_path` (what the Python checks read from reports) that points at
        // another metric than the row's own function.
        use crate::metrics::{ConfidenceErrors, TrajectoryErrors, TrajectoryMetrics};
        let errors = |base: f64| TrajectoryErrors {
            ade: base + 1.0,
            fde: base + 2.0,
            frechet: base + 3.0,
        };
        let rec = FrameRecord {
            frame: 0,
            clip: None,
            trajectory: Some(TrajectoryMetrics {
                image_px: errors(10.0),
                model_128: errors(20.0),
                gt_index: 0,
                gt_points: Vec::new(),
            }),
            confidence: Some(ConfidenceErrors {
                mae: 31.0,
                mse: 32.0,
                iou: 0.33,
            }),
            tip_confidence: Some(0.44),
        };
        let json = serde_json::to_value(&rec).unwrap();
        for s in METRICS {
            let at = s.frame_path.iter().fold(&json, |v, k| &v[*k]);
            assert_eq!(at.as_f64(), (s.value)(&rec), "{}", s.key);
        }
    }
}
