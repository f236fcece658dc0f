//! Problems found while reading recordings: counted per kind, each reported once with its
//! location; and the frames of the selection they cost, by cause.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// What went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemKind {
    /// The file ends inside a record (cut short).
    Truncated,
    /// A chunk whose uncompressed data does not match its CRC.
    BadChunkCrc,
    /// A record that does not parse (wrong length, bad compression, garbage).
    BadRecord,
    /// Bytes skipped to find the next readable record.
    SkippedBytes,
    /// The summary section is missing or unreadable; the file was read linearly.
    NoSummary,
    /// A message on a channel whose schema is not part of the profile (listed and skipped).
    UnknownSchema,
    /// A channel of a profile schema that cannot be decoded (bad descriptor set, encoding mismatch).
    InvalidSchema,
    /// A message referring to a channel that was never declared.
    UnknownChannel,
    /// A message payload that does not decode (invalid protobuf/CDR/JSON).
    DecodeFailed,
    /// An image that cannot be used (undecodable, zero-sized, size not matching its data; a
    /// damaged video sample and the samples after it up to the next keyframe).
    BadImage,
    /// A video sample before the stream's first keyframe (counted; decoding starts there).
    BeforeKeyframe,
    /// A video stream that cannot be decoded: a format with no decoder built in, H.264 B-frames.
    UnsupportedVideo,
    /// An annotation with unusable geometry (fewer than 2 trajectory points, degenerate or
    /// self-intersecting polygon, outside the image).
    BadAnnotation,
    /// An annotation whose image was not found (no image within half a frame period).
    UnmatchedAnnotation,
    /// An annotation matched to the nearest image rather than an exact timestamp.
    InexactAnnotation,
    /// A message earlier than one before it on the same channel.
    NonMonotonicTime,
    /// An image with the same log time as the previous one on its topic (dropped).
    DuplicateFrame,
    /// A role with no channel (e.g. no joint states): the replay goes on without it.
    MissingChannel,
}

/// Where a problem was found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Location {
    pub file: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log_time_ns: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file_offset: Option<u64>,
}

/// One reported problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    pub kind: ProblemKind,
    #[serde(flatten)]
    pub location: Location,
    pub detail: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let l = &self.location;
        write!(f, "{:?}", self.kind)?;
        if !l.file.is_empty() {
            write!(f, " in {}", l.file)?;
        }
        if let Some(t) = &l.topic {
            write!(f, " on {t}")?;
        }
        if let Some(t) = l.log_time_ns {
            write!(f, " at log time {t}")?;
        }
        if let Some(o) = l.file_offset {
            write!(f, " (offset {o})")?;
        }
        write!(f, ": {}", self.detail)
    }
}

/// How many occurrences of one kind of problem on one topic are kept with their location.
pub const EXAMPLES_PER_KIND: usize = 10;

/// Counts of every problem, with the first occurrences of each kind per topic kept for the report.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ProblemLog {
    pub counts: BTreeMap<ProblemKind, u64>,
    pub first: Vec<Problem>,
}

impl ProblemLog {
    pub fn report(&mut self, kind: ProblemKind, location: Location, detail: impl Into<String>) {
        let count = self.counts.entry(kind).or_insert(0);
        *count += 1;
        let seen = self
            .first
            .iter()
            .filter(|p| {
                p.kind == kind
                    && p.location.topic == location.topic
                    && p.location.file == location.file
            })
            .count();
        if seen < EXAMPLES_PER_KIND {
            self.first.push(Problem {
                kind,
                location,
                detail: detail.into(),
            });
        }
    }

    pub fn count(&self, kind: ProblemKind) -> u64 {
        self.counts.get(&kind).copied().unwrap_or(0)
    }

    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }

    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    pub fn merge(&mut self, other: ProblemLog) {
        for (k, v) in other.counts {
            *self.counts.entry(k).or_insert(0) += v;
        }
        for p in other.first {
            if !self.first.contains(&p) {
                self.first.push(p);
            }
        }
    }
}

/// Why an image sample of the selection gave no frame.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    strum::IntoStaticStr,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum LossCause {
    /// A damaged video sample (the decoder refused it or gave no picture).
    DamagedSample,
    /// A video sample after a damaged one, before the next keyframe.
    AfterDamage,
    /// A video stream the decoder cannot decode (a format with no decoder built in).
    UnsupportedVideo,
    /// The video decoder could not be started.
    Decoder,
    /// An image that cannot be used (an undecodable header, zero-sized, a size not matching its
    /// data).
    BadImage,
    /// A video sample before the stream's first keyframe: counted apart, not a failure (a
    /// recording that starts mid-GOP loses these by construction).
    BeforeFirstKeyframe,
}

/// The frames of the selection that the recordings' damage cost, by cause. Every cause but
/// [`LossCause::BeforeFirstKeyframe`] fails the run (exit 1, as a failed frame does).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FramesLost {
    /// Frames lost per cause, the samples before the first keyframe not among them.
    pub by_cause: BTreeMap<LossCause, u64>,
    /// Video samples before the stream's first keyframe (not a failure).
    pub before_first_keyframe: u64,
}

impl FramesLost {
    pub fn add(&mut self, cause: LossCause) {
        match cause {
            LossCause::BeforeFirstKeyframe => self.before_first_keyframe += 1,
            cause => *self.by_cause.entry(cause).or_insert(0) += 1,
        }
    }

    /// The frames lost to damage: the failures (the samples before the first keyframe not in).
    pub fn failures(&self) -> u64 {
        self.by_cause.values().sum()
    }

    /// `damaged_sample 1, after_damage 6`: the causes of the failures, for one line.
    pub fn causes(&self) -> String {
        let words: Vec<String> = self
            .by_cause
            .iter()
            .map(|(cause, n)| format!("{} {n}", <&str>::from(cause)))
            .collect();
        words.join(", ")
    }
}
