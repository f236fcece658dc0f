//! A/B comparison of two model pairs on the same frames (issue #13 item 3): the per-frame
//! deltas (B − A) of ADE/FDE in the paper's 128 x 128 frame, MAE and IoU; the table per clip
//! and over the run of A, B and the delta; the frames where B is worse by more than the
//! regression thresholds; and the verdict.

use serde::Serialize;

use esd_core::metrics::{FrameRecord, Metric};

/// The metrics an A/B comparison reports, in order.
pub const AB_METRICS: [Metric; 4] = [Metric::Ade128, Metric::Fde128, Metric::Mae, Metric::Iou];

/// The A/B metrics of a frame (B − A) or of a set of frames (means); `None` where a value is
/// missing or not finite.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AbValues {
    pub ade_128: Option<f64>,
    pub fde_128: Option<f64>,
    pub mae: Option<f64>,
    pub iou: Option<f64>,
}

/// B − A of one frame.
pub type FrameDelta = AbValues;
/// Means over frames.
pub type AbMeans = AbValues;

impl AbValues {
    fn from_fn(f: impl Fn(Metric) -> Option<f64>) -> AbValues {
        AbValues {
            ade_128: f(Metric::Ade128),
            fde_128: f(Metric::Fde128),
            mae: f(Metric::Mae),
            iou: f(Metric::Iou),
        }
    }

    /// B − A of one frame.
    pub fn of(a: &FrameRecord, b: &FrameRecord) -> AbValues {
        AbValues::from_fn(|m| match (m.of(a), m.of(b)) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(y - x),
            _ => None,
        })
    }

    pub fn get(&self, m: Metric) -> Option<f64> {
        match m {
            Metric::Ade128 => self.ade_128,
            Metric::Fde128 => self.fde_128,
            Metric::Mae => self.mae,
            Metric::Iou => self.iou,
            _ => None,
        }
    }

    /// The means of `value(frame, metric)` over the frames (finite values only).
    fn mean_of<'a>(
        frames: &[&'a AbFrame<'a>],
        value: impl Fn(&AbFrame<'a>, Metric) -> Option<f64>,
    ) -> AbMeans {
        AbValues::from_fn(|m: Metric| {
            let v: Vec<f64> = frames
                .iter()
                .filter(|f| f.delta.get(m).is_some())
                .filter_map(|f| value(f, m))
                .filter(|x| x.is_finite())
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
    }
}

/// One row of the A/B table: A, B and the mean delta, over the frames both have.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AbRow {
    /// `None`: frames without a clip (or the run's row, in `run`).
    pub clip: Option<String>,
    /// Frames with at least one delta.
    pub frames: usize,
    pub a: AbMeans,
    pub b: AbMeans,
    pub delta: AbMeans,
}

/// A frame B is worse on by more than a threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Regression {
    pub frame: u64,
    pub log_time_ns: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    pub delta_ade_128: Option<f64>,
    pub delta_mae: Option<f64>,
}

/// The comparison's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Some clip's mean ΔADE (128) or ΔMAE is over its threshold.
    Worse,
    /// No clip is worse, and the run's mean ΔADE (128) and ΔMAE are both ≤ 0.
    Better,
    Mixed,
}

/// The thresholds of the regressions and the verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Thresholds {
    /// ΔADE in the paper's 128 x 128 frame (pixels).
    pub regression_ade: f64,
    /// ΔMAE on 0..255.
    pub regression_mae: f64,
}

/// Everything an A/B run reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub trajectory_model_b: String,
    pub confidence_model_b: String,
    pub thresholds: Thresholds,
    pub clips: Vec<AbRow>,
    pub run: AbRow,
    pub regressions: Vec<Regression>,
    pub verdict: Verdict,
}

/// One frame of both runs.
#[derive(Debug, Clone)]
pub struct AbFrame<'a> {
    pub a: &'a FrameRecord,
    pub b: &'a FrameRecord,
    pub log_time_ns: u64,
    pub delta: FrameDelta,
}

fn row(clip: Option<String>, frames: &[&AbFrame<'_>]) -> AbRow {
    let with_delta: Vec<&AbFrame<'_>> = frames
        .iter()
        .copied()
        .filter(|f| AB_METRICS.iter().any(|m| f.delta.get(*m).is_some()))
        .collect();
    AbRow {
        clip,
        frames: with_delta.len(),
        a: AbMeans::mean_of(&with_delta, |f, m| m.of(f.a)),
        b: AbMeans::mean_of(&with_delta, |f, m| m.of(f.b)),
        delta: AbMeans::mean_of(&with_delta, |f, m| f.delta.get(m)),
    }
}

/// Compares the frames (in order); the model names of B label the report.
pub fn compare(
    frames: &[AbFrame<'_>],
    thresholds: Thresholds,
    trajectory_model_b: String,
    confidence_model_b: String,
) -> Comparison {
    let mut order: Vec<Option<&str>> = Vec::new();
    for f in frames {
        let c = f.a.clip.as_deref();
        if !order.contains(&c) {
            order.push(c);
        }
    }
    let clips: Vec<AbRow> = order
        .iter()
        .map(|c| {
            let of_clip: Vec<&AbFrame<'_>> = frames
                .iter()
                .filter(|f| f.a.clip.as_deref() == *c)
                .collect();
            row(c.map(str::to_string), &of_clip)
        })
        .filter(|r| r.frames > 0)
        .collect();
    let all: Vec<&AbFrame<'_>> = frames.iter().collect();
    let run = row(None, &all);
    let regressions = frames
        .iter()
        .filter(|f| {
            f.delta
                .ade_128
                .is_some_and(|d| d > thresholds.regression_ade)
                || f.delta.mae.is_some_and(|d| d > thresholds.regression_mae)
        })
        .map(|f| Regression {
            frame: f.a.frame,
            log_time_ns: f.log_time_ns,
            clip: f.a.clip.clone(),
            delta_ade_128: f.delta.ade_128,
            delta_mae: f.delta.mae,
        })
        .collect();
    let verdict = verdict(&clips, &run, thresholds);
    Comparison {
        trajectory_model_b,
        confidence_model_b,
        thresholds,
        clips,
        run,
        regressions,
        verdict,
    }
}

/// *worse* when any clip's mean ΔADE (128) or ΔMAE exceeds its threshold, *better* when no clip
/// is worse and the run's mean ΔADE and ΔMAE are both ≤ 0 (a missing one does not count against
/// it, but one of them must be there), else *mixed*.
pub fn verdict(clips: &[AbRow], run: &AbRow, t: Thresholds) -> Verdict {
    let worse = clips.iter().any(|c| {
        c.delta.ade_128.is_some_and(|d| d > t.regression_ade)
            || c.delta.mae.is_some_and(|d| d > t.regression_mae)
    });
    if worse {
        return Verdict::Worse;
    }
    let (ade, mae) = (run.delta.ade_128, run.delta.mae);
    let at_most_zero = |d: Option<f64>| d.is_none_or(|d| d <= 0.0);
    if (ade.is_some() || mae.is_some()) && at_most_zero(ade) && at_most_zero(mae) {
        Verdict::Better
    } else {
        Verdict::Mixed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use esd_core::metrics::{ConfidenceErrors, TrajectoryErrors, TrajectoryMetrics};

    fn rec(frame: u64, clip: &str, ade: f64, mae: f64) -> FrameRecord {
        let t = TrajectoryErrors {
            ade,
            fde: ade,
            frechet: ade,
        };
        FrameRecord {
            frame,
            clip: Some(clip.into()),
            trajectory: Some(TrajectoryMetrics {
                image_px: t,
                model_128: t,
                gt_index: 0,
                gt_points: Vec::new(),
            }),
            confidence: Some(ConfidenceErrors {
                mae,
                mse: mae,
                iou: 0.5,
            }),
        }
    }

    fn run(a: &[FrameRecord], b: &[FrameRecord], t: Thresholds) -> Comparison {
        let frames: Vec<AbFrame<'_>> = a
            .iter()
            .zip(b)
            .map(|(a, b)| AbFrame {
                a,
                b,
                log_time_ns: a.frame,
                delta: FrameDelta::of(a, b),
            })
            .collect();
        compare(&frames, t, "b".into(), "b".into())
    }

    const T: Thresholds = Thresholds {
        regression_ade: 1.0,
        regression_mae: 2.0,
    };

    #[test]
    fn the_verdict_follows_the_rule() {
        // The bug: a verdict from the run's mean alone (a clip much worse hidden by another
        // much better), or "better" when B is worse by less than the threshold.
        let a = [rec(0, "c1", 5.0, 10.0), rec(1, "c2", 5.0, 10.0)];
        // c1 worse by 1.5 px (over 1.0), c2 better by 3 px: run mean better, verdict worse
        let b = [rec(0, "c1", 6.5, 10.0), rec(1, "c2", 2.0, 10.0)];
        let c = run(&a, &b, T);
        assert_eq!(c.verdict, Verdict::Worse);
        assert_eq!(c.run.delta.ade_128, Some(-0.75));
        assert_eq!(c.regressions.len(), 1);
        assert_eq!(c.regressions[0].frame, 0);
        // both clips slightly worse (under the thresholds): not worse, not better: mixed
        let b = [rec(0, "c1", 5.5, 10.0), rec(1, "c2", 5.5, 10.0)];
        assert_eq!(run(&a, &b, T).verdict, Verdict::Mixed);
        // better on ADE, equal MAE: better
        let b = [rec(0, "c1", 4.0, 10.0), rec(1, "c2", 4.0, 9.0)];
        let c = run(&a, &b, T);
        assert_eq!(c.verdict, Verdict::Better);
        assert_eq!(c.clips.len(), 2);
        assert_eq!(c.clips[1].delta.mae, Some(-1.0));
        assert!(c.regressions.is_empty());
    }

    #[test]
    fn a_model_against_itself_gives_zero() {
        let a = [rec(0, "c1", 5.0, 10.0), rec(1, "c1", 7.0, 3.0)];
        let c = run(&a, &a, T);
        for m in AB_METRICS {
            assert_eq!(c.run.delta.get(m), Some(0.0), "{m:?}");
        }
        assert_eq!(c.verdict, Verdict::Better);
    }
}
