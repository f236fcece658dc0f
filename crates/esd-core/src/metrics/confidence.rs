//! Confidence-map metrics: MAE and MSE on the 0..255 scale, and the IoU of the margin masks.

use serde::{Deserialize, Serialize};

use super::MetricsError;
use crate::ground_truth::ConfidenceMap;

/// Mask threshold, as a fraction of full confidence: a pixel is in the margin when its
/// confidence is above it (prediction above `0.5 · 255`, ground truth above `0.5`).
pub const IOU_THRESHOLD: f64 = 0.5;

/// Errors of a predicted confidence map against the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConfidenceErrors {
    /// Mean absolute error, 0..255 scale.
    #[serde(deserialize_with = "super::nan_if_null")]
    pub mae: f64,
    /// Mean squared error, 0..255 scale.
    #[serde(deserialize_with = "super::nan_if_null")]
    pub mse: f64,
    /// Intersection over union of the masks `pred > 0.5·255` and `gt > 0.5`; 1 when both masks
    /// are empty (they agree perfectly).
    #[serde(deserialize_with = "super::nan_if_null")]
    pub iou: f64,
}

/// Compares a raw predicted map (`width` x `height`, row-major, on the model card's 0..`scale`
/// range and not clamped: the paper evaluates the raw regression output) with the ground truth at
/// the same resolution (values in [0, 1]). Both are compared on the 0..255 scale: the prediction
/// is multiplied by `255 / scale`, the ground truth by 255.
///
/// A non-finite predicted value makes all three metrics NaN (the frame counts as skipped in
/// the aggregates).
pub fn confidence_errors(
    pred: &[f32],
    width: u32,
    height: u32,
    scale: f32,
    gt: &ConfidenceMap,
) -> Result<ConfidenceErrors, MetricsError> {
    let expected = width as usize * height as usize;
    if pred.len() != expected {
        return Err(MetricsError::BadLength {
            what: "prediction",
            len: pred.len(),
            width,
            height,
            expected,
        });
    }
    if (width, height) != (gt.width, gt.height) {
        return Err(MetricsError::DimensionMismatch {
            pred_width: width,
            pred_height: height,
            gt_width: gt.width,
            gt_height: gt.height,
        });
    }
    if gt.values.len() != expected {
        return Err(MetricsError::BadLength {
            what: "ground truth",
            len: gt.values.len(),
            width,
            height,
            expected,
        });
    }
    if expected == 0 {
        return Err(MetricsError::EmptyFrame { width, height });
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(MetricsError::BadScale { scale });
    }
    let to_255 = 255.0 / f64::from(scale);
    if !pred.iter().all(|v| v.is_finite()) {
        return Ok(ConfidenceErrors {
            mae: f64::NAN,
            mse: f64::NAN,
            iou: f64::NAN,
        });
    }
    let (mut abs, mut sq) = (0.0f64, 0.0f64);
    let (mut inter, mut union) = (0usize, 0usize);
    let pred_cut = IOU_THRESHOLD * 255.0;
    for (&p, &g) in pred.iter().zip(&gt.values) {
        let p = f64::from(p) * to_255;
        let g = f64::from(g);
        let e = p - 255.0 * g;
        abs += e.abs();
        sq += e * e;
        let (in_p, in_g) = (p > pred_cut, g > IOU_THRESHOLD);
        inter += usize::from(in_p && in_g);
        union += usize::from(in_p || in_g);
    }
    let n = expected as f64;
    Ok(ConfidenceErrors {
        mae: abs / n,
        mse: sq / n,
        iou: if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        },
    })
}
