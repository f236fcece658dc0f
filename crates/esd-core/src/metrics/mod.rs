//! The paper's evaluation metrics (docs/design.md#metrics): trajectory ADE / FDE / discrete Fréchet distance,
//! confidence-map MAE / MSE / margin IoU, and their aggregates per clip and per run.
//!
//! Everything here is a pure function of its inputs with serde-serialisable results. Invalid
//! shapes (empty inputs, mismatched sizes) are [`MetricsError`]s; a non-finite prediction is not
//! an error but gives NaN metrics, which the aggregates skip and count.

mod aggregate;
mod confidence;
mod table;
mod trajectory;

pub use aggregate::{
    ClipSummary, FrameRecord, RunSummary, Summary, WorstFrame, percentile, severity_order,
    summarize, summarize_metrics, worst_k,
};
pub use confidence::{ConfidenceErrors, IOU_THRESHOLD, confidence_errors};
pub use table::{
    Better, METRICS, Metric, MetricSpec, Series, UNIT_INTERVAL_PANEL, UnknownMetric, ab_metrics,
    in_table_order, paper_metrics, table_json,
};
pub use trajectory::{
    MODEL_FRAME, PAPER_POINTS, TrajectoryErrors, TrajectoryMetrics, resample_by_arc_length,
    scale_points, trajectory_errors, trajectory_metrics,
};

/// Reads a metric as a report writes it: JSON has no NaN, so serde_json writes a NaN metric as
/// `null`, read back as NaN.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Why a metric could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("the prediction has no points")]
    EmptyPrediction,
    #[error("no ground-truth trajectory has a finite point")]
    NoGroundTruth,
    #[error("{predicted} predicted points against {ground_truth} ground-truth points")]
    PointCountMismatch {
        predicted: usize,
        ground_truth: usize,
    },
    #[error("the model's output scale {scale} is not a positive number")]
    BadScale { scale: f32 },
    #[error("frame {width}x{height} has no pixels")]
    EmptyFrame { width: u32, height: u32 },
    #[error("{what} holds {len} values, {width}x{height} needs {expected}")]
    BadLength {
        what: &'static str,
        len: usize,
        width: u32,
        height: u32,
        expected: usize,
    },
    #[error(
        "prediction is {pred_width}x{pred_height} but the ground truth is {gt_width}x{gt_height}"
    )]
    DimensionMismatch {
        pred_width: u32,
        pred_height: u32,
        gt_width: u32,
        gt_height: u32,
    },
}
