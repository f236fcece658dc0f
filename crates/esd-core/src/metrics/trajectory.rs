//! Trajectory metrics: arc-length resampling of the ground truth, ADE, FDE and the discrete
//! Fréchet distance, in image pixels and in the paper's 128 x 128 frame.

use geo::line_measures::FrechetDistance as _;
use geo::{Coord, Euclidean, LineString};
use serde::{Deserialize, Serialize};

use super::MetricsError;
use crate::annotation::PointPx;

/// Points the paper's trajectory model predicts (and the ground truth is resampled to).
pub const PAPER_POINTS: usize = 6;

/// Side of the paper's model frame, in which it reports ADE / FDE / FD.
pub const MODEL_FRAME: u32 = 128;

fn finite(p: &PointPx) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn dist(a: PointPx, b: PointPx) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// `n` points evenly spaced by arc length along `polyline`, both ends included.
///
/// Non-finite vertices are dropped first. With no vertex left, or `n == 0`, the result is
/// empty; with one vertex, or a polyline of zero length, it is `n` copies of the first vertex;
/// with `n == 1` it is the first vertex.
pub fn resample_by_arc_length(polyline: &[PointPx], n: usize) -> Vec<PointPx> {
    let pts: Vec<PointPx> = polyline.iter().copied().filter(finite).collect();
    let Some(&first) = pts.first() else {
        return Vec::new();
    };
    if n == 0 {
        return Vec::new();
    }
    // cumulative length at each vertex
    let mut cum = Vec::with_capacity(pts.len());
    let mut total = 0.0;
    cum.push(0.0);
    for w in pts.windows(2) {
        total += dist(w[0], w[1]);
        cum.push(total);
    }
    if n == 1 || total <= 0.0 || !total.is_finite() {
        return vec![first; n];
    }
    let last = pts[pts.len() - 1];
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for k in 0..n {
        if k == n - 1 {
            out.push(last);
            break;
        }
        let target = total * k as f64 / (n - 1) as f64;
        while seg + 1 < pts.len() - 1 && cum[seg + 1] < target {
            seg += 1;
        }
        let len = cum[seg + 1] - cum[seg];
        let f = if len > 0.0 {
            ((target - cum[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (pts[seg], pts[seg + 1]);
        out.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
    }
    out
}

/// `points` with x scaled by `sx` and y by `sy` (e.g. from model-input pixels to image pixels:
/// `sx = image_width / model_width`).
pub fn scale_points(points: &[PointPx], sx: f64, sy: f64) -> Vec<PointPx> {
    points.iter().map(|p| [p[0] * sx, p[1] * sy]).collect()
}

/// ADE, FDE and discrete Fréchet distance between a prediction and a ground truth of the same
/// number of points, in the points' unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryErrors {
    /// Mean L2 distance between corresponding points.
    #[serde(deserialize_with = "super::nan_if_null")]
    pub ade: f64,
    /// L2 distance between the last points.
    #[serde(deserialize_with = "super::nan_if_null")]
    pub fde: f64,
    /// Discrete Fréchet distance between the two point sequences.
    #[serde(deserialize_with = "super::nan_if_null")]
    pub frechet: f64,
}

impl TrajectoryErrors {
    const NAN: TrajectoryErrors = TrajectoryErrors {
        ade: f64::NAN,
        fde: f64::NAN,
        frechet: f64::NAN,
    };
}

/// The errors of `pred` against `gt`, point by point (both the same, non-zero length). A
/// non-finite coordinate in either gives NaN for all three.
pub fn trajectory_errors(
    pred: &[PointPx],
    gt: &[PointPx],
) -> Result<TrajectoryErrors, MetricsError> {
    if pred.is_empty() {
        return Err(MetricsError::EmptyPrediction);
    }
    if pred.len() != gt.len() {
        return Err(MetricsError::PointCountMismatch {
            predicted: pred.len(),
            ground_truth: gt.len(),
        });
    }
    if !pred.iter().chain(gt).all(finite) {
        return Ok(TrajectoryErrors::NAN);
    }
    let n = pred.len() as f64;
    let ade = pred.iter().zip(gt).map(|(p, g)| dist(*p, *g)).sum::<f64>() / n;
    let fde = dist(pred[pred.len() - 1], gt[gt.len() - 1]);
    let line = |pts: &[PointPx]| -> LineString<f64> {
        LineString::new(pts.iter().map(|p| Coord { x: p[0], y: p[1] }).collect())
    };
    let frechet = Euclidean.frechet_distance(&line(pred), &line(gt));
    Ok(TrajectoryErrors { ade, fde, frechet })
}

/// A predicted trajectory against the closest of a frame's ground-truth trajectories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryMetrics {
    /// In image pixels.
    pub image_px: TrajectoryErrors,
    /// In the paper's 128 x 128 frame (x scaled by 128 / width, y by 128 / height).
    pub model_128: TrajectoryErrors,
    /// Index of the ground-truth trajectory compared against (the closest by image-pixel ADE).
    #[serde(default)]
    pub gt_index: usize,
    /// That trajectory resampled to the prediction's number of points, in image pixels.
    #[serde(default)]
    pub gt_points: Vec<PointPx>,
}

/// Compares `pred` (image pixels: map model-input points with [`scale_points`] first) with the
/// ground-truth trajectories of a `image_width` x `image_height` frame.
///
/// Each ground truth is resampled by arc length to as many points as the prediction has (6 for
/// the paper's model), in image pixels; the one with the smallest ADE is kept (the first on a
/// tie). The 128-frame errors compare the same point pairs scaled to the 128 x 128 frame.
/// Ground truths with no finite point are ignored; a non-finite prediction gives NaN errors
/// (against the first usable ground truth).
pub fn trajectory_metrics(
    pred: &[PointPx],
    gt_trajectories: &[Vec<PointPx>],
    image_width: u32,
    image_height: u32,
) -> Result<TrajectoryMetrics, MetricsError> {
    if pred.is_empty() {
        return Err(MetricsError::EmptyPrediction);
    }
    if image_width == 0 || image_height == 0 {
        return Err(MetricsError::EmptyFrame {
            width: image_width,
            height: image_height,
        });
    }
    let mut best: Option<(usize, Vec<PointPx>, TrajectoryErrors)> = None;
    for (i, gt) in gt_trajectories.iter().enumerate() {
        let pts = resample_by_arc_length(gt, pred.len());
        if pts.is_empty() {
            continue;
        }
        let errs = trajectory_errors(pred, &pts)?;
        let better = match &best {
            None => true,
            Some((_, _, b)) => errs.ade < b.ade,
        };
        if better {
            best = Some((i, pts, errs));
        }
    }
    let (gt_index, gt_points, image_px) = best.ok_or(MetricsError::NoGroundTruth)?;
    let sx = f64::from(MODEL_FRAME) / f64::from(image_width);
    let sy = f64::from(MODEL_FRAME) / f64::from(image_height);
    let model_128 = trajectory_errors(
        &scale_points(pred, sx, sy),
        &scale_points(&gt_points, sx, sy),
    )?;
    Ok(TrajectoryMetrics {
        image_px,
        model_128,
        gt_index,
        gt_points,
    })
}
