//! A/B comparison of two model pairs on the same frames (docs/design.md#metrics): the
//! per-frame deltas (B − A) of the metric table's A/B metrics; the table per clip and over the
//! run of A, B and the delta; per metric, a 95% bootstrap interval of the mean delta over clips
//! and a Wilcoxon signed-rank test of the clips' deltas; the frames where B is worse by more than
//! the regression thresholds; and the verdict.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use esd_core::metrics::{Better, FrameRecord, Metric, ab_metrics};
use esd_core::stats::{
    BootstrapOptions, ClipDeltas, Interval, Wilcoxon, bootstrap_interval, wilcoxon,
};

/// The A/B metrics (the metric table's `ab` rows) of a frame (B − A) or of a set of frames
/// (means); `None` where a value is missing or not finite. Serialised as an object keyed by the
/// metrics' names (`{"ade_128": .., "mae": ..}`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct AbValues(BTreeMap<Metric, Option<f64>>);

/// B − A of one frame.
pub type FrameDelta = AbValues;
/// Means over frames.
pub type AbMeans = AbValues;

impl AbValues {
    fn from_fn(f: impl Fn(Metric) -> Option<f64>) -> AbValues {
        AbValues(ab_metrics().iter().map(|&m| (m, f(m))).collect())
    }

    /// B − A of one frame.
    pub fn of(a: &FrameRecord, b: &FrameRecord) -> AbValues {
        AbValues::from_fn(|m| match (m.of(a), m.of(b)) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(y - x),
            _ => None,
        })
    }

    pub fn get(&self, m: Metric) -> Option<f64> {
        self.0.get(&m).copied().flatten()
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Regression {
    pub frame: u64,
    pub log_time_ns: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
    pub delta_ade_128: Option<f64>,
    pub delta_mae: Option<f64>,
}

/// The comparison's verdict, from ΔADE (128) and ΔMAE (see [`verdict`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// B is worse: an interval wholly on the worse side, and a clip past its regression
    /// threshold; no metric better.
    Worse,
    /// B is better: an interval wholly on the better side, none on the worse side, and no clip
    /// past a regression threshold.
    Better,
    /// No interval excludes zero and no clip is past a threshold: within noise.
    NoChange,
    /// Anything else: one metric better and one worse, worse but within the thresholds, a clip
    /// past a threshold without the interval agreeing.
    Mixed,
    /// Fewer than [`MIN_CLIPS`] clips: no verdict can be sure.
    TooFewClips,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Worse => "worse",
            Verdict::Better => "better",
            Verdict::NoChange => "no_change",
            Verdict::Mixed => "mixed",
            Verdict::TooFewClips => "too_few_clips",
        }
    }
}

/// The fewest clips a verdict needs: with 6 the exact two-sided Wilcoxon p-value can reach
/// 2 / 2^6 = 0.031 (with 5 no lower than 0.0625, with 3 no lower than 0.25, where a bootstrap
/// has only 10 distinct resamples).
pub const MIN_CLIPS: usize = 6;

/// The metrics the verdict is drawn from.
pub const VERDICT_METRICS: [Metric; 2] = [Metric::Ade128, Metric::Mae];

const ZERO: Interval = Interval {
    low: 0.0,
    high: 0.0,
};

/// A metric's A/B statistics over clips.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MetricStats {
    /// Clips with the metric on both sides.
    pub clips: usize,
    /// Mean B − A over their frames (the run's row).
    pub mean_delta: Option<f64>,
    /// The bootstrap interval of `mean_delta`, resampling clips.
    pub interval: Option<Interval>,
    /// The signed-rank test of the clips' mean deltas (`None`: every clip's delta is 0).
    pub wilcoxon: Option<Wilcoxon>,
}

impl MetricStats {
    /// Whether the interval lies wholly on the side where `metric` is worse (`+1`) or better
    /// (`-1`); 0 when it holds zero.
    pub fn side(&self, metric: Metric) -> i8 {
        let Some(i) = self.interval.filter(Interval::excludes_zero) else {
            return 0;
        };
        let up = i.low > 0.0;
        match (metric.spec().better, up) {
            (Better::Lower, true) | (Better::Higher, false) => 1,
            _ => -1,
        }
    }
}

/// The thresholds of the regressions and the verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// ΔADE in the paper's 128 x 128 frame (pixels).
    pub regression_ade: f64,
    /// ΔMAE on 0..255.
    pub regression_mae: f64,
}

/// Everything an A/B run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub trajectory_model_b: String,
    pub confidence_model_b: String,
    pub thresholds: Thresholds,
    pub clips: Vec<AbRow>,
    pub run: AbRow,
    /// How the intervals were drawn (fixed seed: the same report every time).
    pub bootstrap: BootstrapOptions,
    /// Per A/B metric, its statistics over clips.
    pub stats: BTreeMap<Metric, MetricStats>,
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

impl<'a> AbFrame<'a> {
    /// Both runs' records of a frame, with B − A.
    pub fn new(a: &'a FrameRecord, b: &'a FrameRecord, log_time_ns: u64) -> AbFrame<'a> {
        AbFrame {
            a,
            b,
            log_time_ns,
            delta: FrameDelta::of(a, b),
        }
    }
}

fn row(clip: Option<String>, frames: &[&AbFrame<'_>]) -> AbRow {
    let with_delta: Vec<&AbFrame<'_>> = frames
        .iter()
        .copied()
        .filter(|f| ab_metrics().iter().any(|m| f.delta.get(*m).is_some()))
        .collect();
    AbRow {
        clip,
        frames: with_delta.len(),
        a: AbMeans::mean_of(&with_delta, |f, m| m.of(f.a)),
        b: AbMeans::mean_of(&with_delta, |f, m| m.of(f.b)),
        delta: AbMeans::mean_of(&with_delta, |f, m| f.delta.get(m)),
    }
}

/// Compares the frames (in order) with a ground truth (the knife-tip confidence, which every
/// frame has, is compared where the other metrics are: on the clips' annotated frames); the model
/// names of B label the report.
pub fn compare(
    frames: &[AbFrame<'_>],
    thresholds: Thresholds,
    trajectory_model_b: String,
    confidence_model_b: String,
) -> Comparison {
    let frames: Vec<&AbFrame<'_>> = frames
        .iter()
        .filter(|f| f.a.has_metrics() || f.b.has_metrics())
        .collect();
    let mut order: Vec<Option<&str>> = Vec::new();
    for f in &frames {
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
                .copied()
                .filter(|f| f.a.clip.as_deref() == *c)
                .collect();
            row(c.map(str::to_string), &of_clip)
        })
        .filter(|r| r.frames > 0)
        .collect();
    let run = row(None, &frames);
    let regressions = frames
        .iter()
        .filter(|f| {
            f.delta
                .get(Metric::Ade128)
                .is_some_and(|d| d > thresholds.regression_ade)
                || f.delta
                    .get(Metric::Mae)
                    .is_some_and(|d| d > thresholds.regression_mae)
        })
        .map(|f| Regression {
            frame: f.a.frame,
            log_time_ns: f.log_time_ns,
            clip: f.a.clip.clone(),
            delta_ade_128: f.delta.get(Metric::Ade128),
            delta_mae: f.delta.get(Metric::Mae),
        })
        .collect();
    let bootstrap = BootstrapOptions::default();
    let stats = ab_metrics()
        .iter()
        .map(|&m| {
            let per_clip: Vec<ClipDeltas> = order
                .iter()
                .map(|c| {
                    let d: Vec<f64> = frames
                        .iter()
                        .filter(|f| f.a.clip.as_deref() == *c)
                        .filter_map(|f| f.delta.get(m))
                        .collect();
                    ClipDeltas {
                        sum: d.iter().sum(),
                        frames: d.len(),
                    }
                })
                .filter(|c| c.frames > 0)
                .collect();
            let means: Vec<f64> = per_clip.iter().map(ClipDeltas::mean).collect();
            let s = MetricStats {
                clips: per_clip.len(),
                mean_delta: run.delta.get(m),
                interval: bootstrap_interval(&per_clip, &bootstrap),
                wilcoxon: wilcoxon(&means),
            };
            (m, s)
        })
        .collect();
    let verdict = verdict(&clips, &stats, thresholds);
    Comparison {
        trajectory_model_b,
        confidence_model_b,
        thresholds,
        clips,
        run,
        bootstrap,
        stats,
        regressions,
        verdict,
    }
}

/// The verdict from ΔADE (128) and ΔMAE ([`VERDICT_METRICS`], those present): *no change* when
/// every clip's delta is exactly 0; *too few clips* below [`MIN_CLIPS`]; *worse* when an interval lies on the worse side, a clip's mean delta is
/// past its regression threshold and no interval lies on the better side; *better* when an
/// interval lies on the better side, none on the worse side and no clip is past a threshold;
/// *no change* when every interval holds zero and no clip is past a threshold; else *mixed*.
pub fn verdict(clips: &[AbRow], stats: &BTreeMap<Metric, MetricStats>, t: Thresholds) -> Verdict {
    let present: Vec<(Metric, &MetricStats)> = VERDICT_METRICS
        .iter()
        .filter_map(|m| Some((*m, stats.get(m).filter(|s| s.mean_delta.is_some())?)))
        .collect();
    let identical = present.iter().all(|(_, s)| {
        s.mean_delta == Some(0.0) && s.wilcoxon.is_none() && s.interval.is_some_and(|i| i == ZERO)
    });
    if !present.is_empty() && identical {
        // every clip's delta exactly 0: B is A on these frames, however few
        return Verdict::NoChange;
    }
    if present.is_empty() || present.iter().any(|(_, s)| s.clips < MIN_CLIPS) {
        return Verdict::TooFewClips;
    }
    let past_threshold = clips.iter().any(|c| {
        c.delta
            .get(Metric::Ade128)
            .is_some_and(|d| d > t.regression_ade)
            || c.delta
                .get(Metric::Mae)
                .is_some_and(|d| d > t.regression_mae)
    });
    let worse = present.iter().any(|(m, s)| s.side(*m) > 0);
    let better = present.iter().any(|(m, s)| s.side(*m) < 0);
    match (worse, better, past_threshold) {
        (true, false, true) => Verdict::Worse,
        (false, true, false) => Verdict::Better,
        (false, false, false) => Verdict::NoChange,
        _ => Verdict::Mixed,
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
            tip_confidence: Some(0.5),
        }
    }

    fn run(a: &[FrameRecord], b: &[FrameRecord], t: Thresholds) -> Comparison {
        let frames: Vec<AbFrame<'_>> = a
            .iter()
            .zip(b)
            .map(|(a, b)| AbFrame::new(a, b, a.frame))
            .collect();
        compare(&frames, t, "b".into(), "b".into())
    }

    const T: Thresholds = Thresholds {
        regression_ade: 1.0,
        regression_mae: 2.0,
    };

    /// One frame per clip `c0`, `c1`, ...: A's ADE (128) and MAE, and B's as A's plus the
    /// clip's deltas.
    fn clips(deltas: &[(f64, f64)], t: Thresholds) -> Comparison {
        let a: Vec<FrameRecord> = (0..deltas.len())
            .map(|i| rec(i as u64, &format!("c{i}"), 5.0 + i as f64, 10.0))
            .collect();
        let b: Vec<FrameRecord> = deltas
            .iter()
            .enumerate()
            .map(|(i, (ade, mae))| {
                rec(i as u64, &format!("c{i}"), 5.0 + i as f64 + ade, 10.0 + mae)
            })
            .collect();
        run(&a, &b, t)
    }

    #[test]
    fn the_verdict_follows_the_rule() {
        // Catches: a verdict from the run's mean alone (a clip far worse hidden by others
        // better), "better" for a difference within noise or with too few clips, "worse" for a
        // regression the thresholds tolerate.
        let every = |d: (f64, f64)| vec![d; 8];
        let c = clips(&every((2.0, 0.0)), T);
        assert_eq!(c.verdict, Verdict::Worse);
        assert_eq!(c.stats[&Metric::Ade128].side(Metric::Ade128), 1);
        assert_eq!(c.regressions.len(), 8);
        assert_eq!(clips(&every((-1.0, -0.5)), T).verdict, Verdict::Better);
        // worse everywhere, but by less than the threshold: measurable, tolerated
        assert_eq!(clips(&every((0.5, 0.0)), T).verdict, Verdict::Mixed);
        // a looser --regression-ade turns a regression into a tolerated one
        let loose = Thresholds {
            regression_ade: 5.0,
            ..T
        };
        assert_eq!(clips(&every((2.0, 0.0)), loose).verdict, Verdict::Mixed);
        // one clip 3 px worse (past 1.0), seven 1 px better: the mean is better, the verdict not
        let mut hidden = every((-1.0, 0.0));
        hidden[0] = (3.0, 0.0);
        let c = clips(&hidden, T);
        assert_eq!(c.run.delta.get(Metric::Ade128), Some(-0.5));
        assert_eq!(c.verdict, Verdict::Mixed);
        // within noise: ±0.1 px alternating
        let noise: Vec<(f64, f64)> = (0..8)
            .map(|i| (if i % 2 == 0 { 0.1 } else { -0.1 }, 0.0))
            .collect();
        assert_eq!(clips(&noise, T).verdict, Verdict::NoChange);
        // a clear difference on 3 clips is still too few to be sure; no difference is none
        assert_eq!(clips(&[(5.0, 5.0); 3], T).verdict, Verdict::TooFewClips);
        assert_eq!(clips(&[(0.0, 0.0); 3], T).verdict, Verdict::NoChange);
        assert_eq!(clips(&[(5.0, 5.0); MIN_CLIPS], T).verdict, Verdict::Worse);
    }

    #[test]
    fn a_model_against_itself_gives_zero_and_no_change() {
        // Catches: a tie counted as better (the old rule: every delta 0.00, "better").
        let c = clips(&[(0.0, 0.0); 8], T);
        for &m in ab_metrics() {
            assert_eq!(c.run.delta.get(m), Some(0.0), "{m:?}");
            let s = c.stats[&m];
            let i = s.interval.unwrap();
            assert_eq!((i.low, i.high), (0.0, 0.0), "{m:?}");
            assert!(s.wilcoxon.is_none(), "{m:?}");
        }
        assert_eq!(c.verdict, Verdict::NoChange);
        assert!(c.regressions.is_empty());
    }
}
