//! Episodes: consecutive frames of one condition joined into one event (issue #13), computed in
//! the ordered sink's order from the frames' events. A condition seen on every frame (the tip's
//! confidence, decode/model failures, recording problems) joins across a gap of up to
//! `--episode-gap`; one measured on annotated frames only (ADE/MAE over threshold, the tip
//! outside the margin, annotation problems) joins over consecutive annotated frames.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::frame::{EventKind, FrameResult};

/// The default `--episode-gap`, seconds.
pub const DEFAULT_EPISODE_GAP_S: f64 = 0.5;

/// How an episode of a kind is joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JoinRule {
    /// Frames of the condition less than the gap apart (or adjacent) join.
    Gap,
    /// Frames of the condition with no annotated frame without it between them join.
    Annotated,
}

impl EventKind {
    /// Whether the condition is measured on annotated frames only (they join over annotated
    /// frames) or on every frame (they join across a time gap).
    pub fn join_rule(self) -> JoinRule {
        match self {
            EventKind::AdeOverThreshold
            | EventKind::MaeOverThreshold
            | EventKind::TipOutsideMargin
            | EventKind::Annotation => JoinRule::Annotated,
            EventKind::Decode
            | EventKind::Model
            | EventKind::TipLowConfidence
            | EventKind::Recording => JoinRule::Gap,
        }
    }

    /// Whether the episode's worst value is its lowest (the tip's confidence) or its highest.
    pub fn lower_is_worse(self) -> bool {
        self == EventKind::TipLowConfidence
    }

    /// What the condition is, in words.
    pub fn describe(self) -> &'static str {
        match self {
            EventKind::Decode => "image not decoded",
            EventKind::Model => "model failed",
            EventKind::Annotation => "annotation problem",
            EventKind::AdeOverThreshold => "trajectory ADE over the threshold",
            EventKind::MaeOverThreshold => "confidence MAE over the threshold",
            EventKind::TipOutsideMargin => "knife tip outside the safety margin",
            EventKind::TipLowConfidence => "knife tip below the confidence threshold",
            EventKind::Recording => "recording problem",
        }
    }
}

/// Whether `value` is worse than `worst` for `kind` (a value is worse than none).
fn is_worse(kind: EventKind, value: Option<f64>, worst: Option<f64>) -> bool {
    match (value, worst) {
        (Some(v), Some(w)) if kind.lower_is_worse() => v < w,
        (Some(v), Some(w)) => v > w,
        (Some(_), None) => true,
        _ => false,
    }
}

/// Consecutive frames of one condition, as one event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub kind: EventKind,
    pub start_frame: u64,
    pub end_frame: u64,
    pub start_ns: u64,
    pub end_ns: u64,
    /// `end_ns - start_ns` in seconds.
    pub duration_s: f64,
    /// Frames with the condition (frames of a gap between them are not counted).
    pub frames: u64,
    /// The worst value (lowest tip confidence, highest ADE px or MAE), when the kind has one.
    pub worst: Option<f64>,
    /// The frame of the worst value (the first frame when the kind has no value).
    pub worst_frame: u64,
    /// One line: the condition, when, how long, the worst frame's event.
    pub message: String,
}

impl Episode {
    fn new(kind: EventKind, frame: u64, ns: u64, value: Option<f64>) -> Episode {
        Episode {
            kind,
            start_frame: frame,
            end_frame: frame,
            start_ns: ns,
            end_ns: ns,
            duration_s: 0.0,
            frames: 1,
            worst: value,
            worst_frame: frame,
            message: String::new(),
        }
    }

    fn extend(&mut self, frame: u64, ns: u64, value: Option<f64>) {
        self.end_frame = frame;
        self.end_ns = ns;
        self.frames += 1;
        if is_worse(self.kind, value, self.worst) {
            self.worst = value;
            self.worst_frame = frame;
        }
    }

    /// Sets the duration and the message; `t0_ns`: the run's first frame, `worst_message` the
    /// worst frame's event.
    fn close(mut self, t0_ns: u64, worst_message: &str) -> Episode {
        self.duration_s = self.end_ns.saturating_sub(self.start_ns) as f64 / 1e9;
        let s = |ns: u64| ns.saturating_sub(t0_ns) as f64 / 1e9;
        let frames = if self.frames == 1 { "frame" } else { "frames" };
        self.message = format!(
            "{} from {:.1} s to {:.1} s (frames {}-{}, {} {frames}; worst at frame {}: {})",
            self.kind.describe(),
            s(self.start_ns),
            s(self.end_ns),
            self.start_frame,
            self.end_frame,
            self.frames,
            self.worst_frame,
            worst_message
        );
        self
    }
}

/// An episode still open, with the message of its worst frame so far.
#[derive(Debug, Clone)]
struct Open {
    episode: Episode,
    worst_message: String,
}

/// Joins frames' events into episodes, frame by frame in order.
#[derive(Debug, Clone)]
pub struct EpisodeTracker {
    gap_ns: u64,
    open: BTreeMap<EventKind, Open>,
    t0_ns: Option<u64>,
}

impl EpisodeTracker {
    /// `gap_s`: the `--episode-gap` (negative or NaN counts as 0).
    pub fn new(gap_s: f64) -> EpisodeTracker {
        let gap_ns = if gap_s.is_finite() && gap_s > 0.0 {
            (gap_s * 1e9).round() as u64
        } else if gap_s == f64::INFINITY {
            u64::MAX
        } else {
            0
        };
        EpisodeTracker {
            gap_ns,
            open: BTreeMap::new(),
            t0_ns: None,
        }
    }

    /// The next frame in order; returns the episodes it closes.
    pub fn push(&mut self, r: &FrameResult) -> Vec<Episode> {
        let annotated = r.annotation.is_some() || r.gt_map.is_some();
        self.push_events(
            r.record.frame,
            r.log_time_ns,
            annotated,
            r.events
                .iter()
                .map(|e| (e.kind, e.value, e.message.as_str())),
        )
    }

    /// [`EpisodeTracker::push`] on a frame's parts: its index, log time, whether it is
    /// annotated, and its events (kind, value, message).
    pub fn push_events<'a>(
        &mut self,
        frame: u64,
        ns: u64,
        annotated: bool,
        events: impl IntoIterator<Item = (EventKind, Option<f64>, &'a str)>,
    ) -> Vec<Episode> {
        let t0 = *self.t0_ns.get_or_insert(ns);
        // This frame's conditions, each with its worst value and that event's message.
        let mut here: BTreeMap<EventKind, (Option<f64>, &str)> = BTreeMap::new();
        for (kind, value, message) in events {
            match here.get_mut(&kind) {
                None => {
                    here.insert(kind, (value, message));
                }
                Some(seen) => {
                    if is_worse(kind, value, seen.0) {
                        *seen = (value, message);
                    }
                }
            }
        }
        let gap_ns = self.gap_ns;
        let joins = |open: &Open| -> bool {
            match open.episode.kind.join_rule() {
                JoinRule::Gap => {
                    frame == open.episode.end_frame + 1
                        || ns.saturating_sub(open.episode.end_ns) <= gap_ns
                }
                JoinRule::Annotated => true,
            }
        };
        let mut closed = Vec::new();
        let kinds: Vec<EventKind> = self.open.keys().copied().collect();
        for kind in kinds {
            let open = &self.open[&kind];
            let ends = match here.get(&kind) {
                Some(_) => !joins(open),
                None => match kind.join_rule() {
                    JoinRule::Gap => ns.saturating_sub(open.episode.end_ns) > gap_ns,
                    JoinRule::Annotated => annotated,
                },
            };
            if ends && let Some(o) = self.open.remove(&kind) {
                closed.push(o.episode.close(t0, &o.worst_message));
            }
        }
        for (kind, (value, message)) in here {
            match self.open.get_mut(&kind) {
                Some(o) => {
                    let before = o.episode.worst_frame;
                    o.episode.extend(frame, ns, value);
                    if o.episode.worst_frame != before {
                        o.worst_message = message.to_owned();
                    }
                }
                None => {
                    self.open.insert(
                        kind,
                        Open {
                            episode: Episode::new(kind, frame, ns, value),
                            worst_message: message.to_owned(),
                        },
                    );
                }
            }
        }
        closed
    }

    /// Closes the episodes still open at the end of the run.
    pub fn finish(&mut self) -> Vec<Episode> {
        let t0 = self.t0_ns.unwrap_or(0);
        std::mem::take(&mut self.open)
            .into_values()
            .map(|o| o.episode.close(t0, &o.worst_message))
            .collect()
    }
}

/// Episodes in the order a reviewer reads them: by start frame, then kind.
pub fn sort_episodes(episodes: &mut [Episode]) {
    episodes.sort_by_key(|e| (e.start_frame, e.kind));
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// Frames at 10 fps (100 ms apart); `low`: the frames with a low tip confidence.
    fn run(gap_s: f64, frames: u64, low: &[u64]) -> Vec<Episode> {
        let mut t = EpisodeTracker::new(gap_s);
        let mut out = Vec::new();
        for f in 0..frames {
            let ev = low.contains(&f).then_some((
                EventKind::TipLowConfidence,
                Some(0.3 - f as f64 / 1000.0),
                "low",
            ));
            out.extend(t.push_events(f, 1_000 * MS + f * 100 * MS, false, ev));
        }
        out.extend(t.finish());
        sort_episodes(&mut out);
        out
    }

    fn bounds(e: &[Episode]) -> Vec<(u64, u64, u64)> {
        e.iter()
            .map(|e| (e.start_frame, e.end_frame, e.frames))
            .collect()
    }

    #[test]
    fn a_gap_up_to_the_limit_joins_and_a_longer_one_splits() {
        // The bug: one event per frame, or gaps never (or always) joined.
        let low = [3, 4, 5, 8, 9, 20, 26];
        // 5 -> 8 is 300 ms, 9 -> 20 is 1.1 s, 20 -> 26 is 600 ms
        assert_eq!(
            bounds(&run(0.5, 30, &low)),
            [(3, 9, 5), (20, 20, 1), (26, 26, 1)]
        );
        assert_eq!(bounds(&run(0.6, 30, &low)), [(3, 9, 5), (20, 26, 2)]);
        // no gap: consecutive frames only
        assert_eq!(
            bounds(&run(0.0, 30, &low)),
            [(3, 5, 3), (8, 9, 2), (20, 20, 1), (26, 26, 1)]
        );
        // open at the end of the run: closed by finish
        assert_eq!(bounds(&run(0.5, 10, &[9])), [(9, 9, 1)]);
    }

    #[test]
    fn an_episode_has_its_times_and_worst_value() {
        let e = &run(0.5, 30, &[3, 4, 5, 8, 9])[0];
        assert_eq!((e.start_ns, e.end_ns), (1_300 * MS, 1_900 * MS));
        assert!((e.duration_s - 0.6).abs() < 1e-12);
        // the lowest confidence is the last frame's (0.3 - 9/1000)
        assert_eq!((e.worst, e.worst_frame), (Some(0.3 - 0.009), 9));
        assert!(e.message.contains("from 0.3 s to 0.9 s"), "{}", e.message);
    }

    #[test]
    fn annotated_conditions_join_over_unannotated_frames_only() {
        // The bug: an annotated-only condition split by every frame between two annotated
        // frames, or joined across an annotated frame without the condition.
        let mut t = EpisodeTracker::new(0.0);
        let mut out = Vec::new();
        // annotated every 10 frames; ADE over at 0, 10, 20 then not at 30, then at 40
        for f in 0..50u64 {
            let annotated = f % 10 == 0;
            let over = annotated && f != 30;
            let ev = over.then_some((EventKind::AdeOverThreshold, Some(f as f64), "ade"));
            out.extend(t.push_events(f, f * 1_000 * MS, annotated, ev));
        }
        out.extend(t.finish());
        assert_eq!(bounds(&out), [(0, 20, 3), (40, 40, 1)]);
        assert_eq!(out[0].worst, Some(20.0));
    }
}
