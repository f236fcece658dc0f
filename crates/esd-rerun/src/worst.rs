//! The worst frames' views, kept while the replay runs and logged again at the end on the `worst`
//! timeline (one step per listed frame, in order of severity), so that stepping through that
//! timeline shows each worst frame with its overlays, not only its row in the *Worst frames* log.

use std::collections::BTreeMap;

use crate::error::Result;
use esd_core::metrics::{FrameRecord, Metric, severity_order};
use esd_pipeline::FrameResult;

use super::entities::FrameImage;

/// A frame kept for the `worst` timeline: its results (without the decoded pixels) and its view
/// as an image (a video frame as a JPEG: one sample of a video stream does not decode alone).
pub struct KeptFrame {
    pub result: FrameResult,
    pub image: Option<FrameImage>,
}

/// The `k` worst `(value, frame)` so far of each metric, ranked as
/// [`esd_core::metrics::worst_k`] ranks them (so the frames the summary lists are the frames kept).
struct Ranking {
    k: usize,
    metrics: &'static [Metric],
    /// Per metric: worst first.
    ranked: BTreeMap<Metric, Vec<(f64, u64)>>,
}

impl Ranking {
    /// Takes a frame's record (in frame order). Returns whether the frame is now among the worst
    /// of some metric, and the frames that stopped being among the worst of any.
    fn push(&mut self, record: &FrameRecord) -> (bool, Vec<u64>) {
        let frame = record.frame;
        let mut wanted = false;
        let mut dropped = Vec::new();
        for &m in self.metrics {
            let Some(value) = m.of(record).filter(|v| v.is_finite()) else {
                continue;
            };
            let list = self.ranked.entry(m).or_default();
            let at = list.partition_point(|&w| severity_order(m, w, (value, frame)).is_lt());
            if at < self.k {
                list.insert(at, (value, frame));
                wanted = true;
                if list.len() > self.k {
                    dropped.extend(list.pop().map(|(_, f)| f));
                }
            }
        }
        dropped.retain(|&f| !self.holds(f));
        (wanted, dropped)
    }

    fn holds(&self, frame: u64) -> bool {
        self.ranked
            .values()
            .any(|l| l.iter().any(|&(_, f)| f == frame))
    }
}

/// The worst frames so far, kept with their views.
pub struct WorstViews {
    ranking: Ranking,
    kept: BTreeMap<u64, KeptFrame>,
}

impl WorstViews {
    /// Keeps the `k` worst frames of each of `metrics`.
    pub fn new(k: usize, metrics: &'static [Metric]) -> WorstViews {
        WorstViews {
            ranking: Ranking {
                k,
                metrics,
                ranked: BTreeMap::new(),
            },
            kept: BTreeMap::new(),
        }
    }

    /// Takes a frame (in frame order), keeping it while it is among the worst of some metric.
    /// `log_scale` scales the image as the replay logs it.
    pub fn push(&mut self, r: &FrameResult, log_scale: f32) -> Result<()> {
        let (wanted, dropped) = self.ranking.push(&r.record);
        if wanted {
            let image = FrameImage::of(r, log_scale)?;
            let mut result = r.clone();
            result.pixels = None;
            result.rgb = None;
            self.kept
                .insert(r.record.frame, KeptFrame { result, image });
        }
        for f in dropped {
            self.kept.remove(&f);
        }
        Ok(())
    }

    /// The kept frame `frame`, if it is among the worst of some metric.
    pub fn get(&self, frame: u64) -> Option<&KeptFrame> {
        self.kept.get(&frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use esd_core::metrics::{ConfidenceErrors, worst_k};

    fn record(frame: u64, mae: f64, iou: f64) -> FrameRecord {
        FrameRecord {
            frame,
            clip: None,
            trajectory: None,
            confidence: Some(ConfidenceErrors {
                mae,
                mse: mae * mae,
                iou,
            }),
            tip_confidence: None,
        }
    }

    #[test]
    fn the_frames_kept_are_the_worst_k_the_summary_lists() {
        // The bug: frames kept by a rule of their own (ties, NaN, a frame that stopped being
        // among the worst of one metric but not another), so the `worst` timeline had no views
        // for a listed frame, or kept every frame.
        let maes = [3.0, 9.0, f64::NAN, 9.0, 1.0, 12.0, 2.0, 9.0, 0.5, 11.0, 0.1];
        let ious = [0.1, 0.9, f64::NAN, 0.9, 0.2, 0.9, 0.9, 0.9, 0.05, 0.9, 0.9];
        let records: Vec<FrameRecord> = (0..maes.len())
            .map(|i| record(i as u64, maes[i], ious[i]))
            .collect();
        let metrics = &[Metric::Mae, Metric::Iou];
        let mut ranking = Ranking {
            k: 3,
            metrics,
            ranked: BTreeMap::new(),
        };
        let mut kept = std::collections::BTreeSet::new();
        for r in &records {
            let (wanted, dropped) = ranking.push(r);
            if wanted {
                kept.insert(r.frame);
            }
            for f in dropped {
                kept.remove(&f);
            }
        }
        let mut want = std::collections::BTreeSet::new();
        for &m in metrics {
            let listed: Vec<u64> = worst_k(&records, m, 3).iter().map(|w| w.frame).collect();
            let ranked: Vec<u64> = ranking.ranked[&m].iter().map(|w| w.1).collect();
            assert_eq!(ranked, listed, "{m:?}");
            want.extend(listed);
        }
        // MAE: 5, 9, then frame 1 before 3 and 7 (the earlier on a tie); IoU: 8, 0, 4. Frame 0
        // left the MAE list but stays for IoU; NaN (frame 2) is never kept.
        let ranked = |m| ranking.ranked[&m].iter().map(|w| w.1).collect::<Vec<_>>();
        assert_eq!(ranked(Metric::Mae), [5, 9, 1]);
        assert_eq!(ranked(Metric::Iou), [8, 0, 4]);
        assert_eq!(kept, want);
        assert_eq!(kept.len(), 6);
    }
}
