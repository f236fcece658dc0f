//! De-identification of a clip's messages (`clip --deidentify`, docs/design.md#de-identified-clips):
//! every time shifted by one offset so the clip starts at [`EPOCH_NS`], payloads re-encoded
//! through the codecs with fixed strings where the profile needs none, channel metadata kept only
//! for [`KEPT_CHANNEL_METADATA`], and the record of what was done (`CLIP.deid.json`).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::codec::{self, ChannelSpec};
use crate::error::{Error, Result};
use crate::messages::Message;
use crate::source::problems::{Location, ProblemKind, ProblemLog};
use crate::source::{ChannelMeta, RawMessage, SchemaRegistry};

/// Where a de-identified clip starts: its first message is logged at the Unix epoch
/// (1970-01-01T00:00:00Z), every time after it is the time since the clip's start.
pub const EPOCH_NS: u64 = 0;

/// The `frame_id` of every de-identified payload (the profile reads none; a recorded one may hold
/// a device serial or a site's name).
pub const FRAME_ID: &str = "esd";

/// The channel metadata keys a de-identified clip keeps: ROS 2's QoS, which rosbag2 needs to
/// play a channel back (the profile itself reads no channel metadata).
pub const KEPT_CHANNEL_METADATA: &[&str] = &["offered_qos_profiles"];

/// The prefix of the annotations' clip ids in a de-identified clip (`clip-1`, `clip-2`, ... in
/// order of first appearance): the grouping the report makes stays, the recorded ids go.
const CLIP_ID_PREFIX: &str = "clip-";

/// De-identifies the messages of one clip, in the order they are written.
pub(crate) struct Deidentifier {
    /// The recorded log time the clip starts at (written as [`EPOCH_NS`]).
    clip_start_ns: u64,
    registry: SchemaRegistry,
    /// Recorded clip id → its replacement.
    clip_ids: HashMap<String, String>,
    /// Messages left out because they do not decode (a payload that cannot be read cannot be
    /// rewritten, nor shown to hold nothing identifying).
    pub(crate) undecodable: u64,
    pub(crate) problems: ProblemLog,
    file: String,
}

impl Deidentifier {
    pub(crate) fn new(clip_start_ns: u64, file: &Path) -> Self {
        Deidentifier {
            clip_start_ns,
            registry: SchemaRegistry::default(),
            clip_ids: HashMap::new(),
            undecodable: 0,
            problems: ProblemLog::default(),
            file: file.display().to_string(),
        }
    }

    /// The clip's time for a recorded time: shifted by the one offset (intervals exact to the
    /// nanosecond); a time before the clip's start (a message carried to it, a payload stamped
    /// before it was logged) becomes the start.
    pub(crate) fn time_ns(&self, recorded_ns: u64) -> u64 {
        EPOCH_NS.saturating_add(recorded_ns.saturating_sub(self.clip_start_ns))
    }

    /// How `channel` is declared in the clip: the profile's schema for its form, the metadata
    /// keys of [`KEPT_CHANNEL_METADATA`].
    pub(crate) fn channel(
        &self,
        channel: &ChannelMeta,
    ) -> Result<(ChannelSpec, BTreeMap<String, String>)> {
        let spec = codec::channel_spec_of(&channel.schema_name, &channel.message_encoding)
            .map_err(|source| Error::EncodeMessage {
                topic: channel.topic.clone(),
                source,
            })?;
        let metadata = channel
            .metadata
            .iter()
            .filter(|(k, _)| KEPT_CHANNEL_METADATA.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok((spec, metadata))
    }

    /// The payload of `m` de-identified: decoded, its times shifted, its strings replaced,
    /// encoded back in its channel's form; `None` (counted, reported) when it does not decode.
    pub(crate) fn payload(&mut self, m: &RawMessage) -> Result<Option<Vec<u8>>> {
        let decoded = match self.registry.decoder(&m.channel) {
            Ok(decoder) => decoder.decode(&m.data).map_err(|e| e.to_string()),
            Err(e) => Err(e.to_string()),
        };
        let mut message = match decoded {
            Ok(message) => message,
            Err(why) => {
                self.undecodable += 1;
                self.problems.report(
                    ProblemKind::DecodeFailed,
                    Location {
                        file: self.file.clone(),
                        topic: Some(m.channel.topic.clone()),
                        log_time_ns: Some(m.log_time_ns),
                        file_offset: Some(m.file_offset),
                    },
                    format!("left out of the de-identified clip: {why}"),
                );
                return Ok(None);
            }
        };
        self.rewrite(&mut message);
        codec::reencode(
            &m.channel.schema_name,
            &m.channel.message_encoding,
            &message,
        )
        .map(Some)
        .map_err(|source| Error::EncodeMessage {
            topic: m.channel.topic.clone(),
            source,
        })
    }

    /// Shifts every time of `message` and replaces the strings the profile does not need.
    fn rewrite(&mut self, message: &mut Message) {
        let (stamp_ns, frame_id) = match message {
            Message::Image(m) => (&mut m.stamp_ns, &mut m.frame_id),
            Message::JointState(m) => (&mut m.stamp_ns, &mut m.frame_id),
            Message::TipPose(m) => (&mut m.stamp_ns, &mut m.frame_id),
            Message::CameraModel(m) => (&mut m.stamp_ns, &mut m.frame_id),
            Message::Annotation(a) => {
                a.image_timestamp_ns = self.time_ns(a.image_timestamp_ns);
                if let Some(id) = &mut a.clip {
                    let next = format!("{CLIP_ID_PREFIX}{}", self.clip_ids.len() + 1);
                    *id = self.clip_ids.entry(id.clone()).or_insert(next).clone();
                }
                return;
            }
        };
        *stamp_ns = self.time_ns(*stamp_ns);
        FRAME_ID.clone_into(frame_id);
    }
}

/// What `--deidentify` did to a clip, written beside it as `CLIP.deid.json` so a trainer can show
/// it: counts and rules, never a recorded value (no time offset, topic or string).
#[derive(Debug, Clone, serde::Serialize)]
pub struct DeidRecord {
    /// The log time the clip starts at; that every time was shifted by one offset to it (the
    /// offset itself is not kept anywhere).
    pub epoch_ns: u64,
    pub times_shifted: bool,
    /// Records and channels left out.
    pub left_out: LeftOut,
    /// The fixed values the payloads' strings were replaced by.
    pub frame_id: &'static str,
    pub clip_ids: String,
    /// The channel metadata keys kept.
    pub channel_metadata_kept: &'static [&'static str],
    /// The header's `library`.
    pub library: &'static str,
}

/// Counts of what a de-identified clip leaves out.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LeftOut {
    pub metadata_records: u64,
    pub attachments: u64,
    /// Channels that play no role of the profile.
    pub channels: u64,
    /// Messages of the kept channels that do not decode.
    pub undecodable_messages: u64,
}

impl DeidRecord {
    pub(crate) fn new(left_out: LeftOut, library: &'static str) -> Self {
        DeidRecord {
            epoch_ns: EPOCH_NS,
            times_shifted: true,
            left_out,
            frame_id: FRAME_ID,
            clip_ids: format!("{CLIP_ID_PREFIX}N, in order of first appearance"),
            channel_metadata_kept: KEPT_CHANNEL_METADATA,
            library,
        }
    }

    /// `CLIP.deid.json` for a clip at `clip` (its extension replaced).
    pub fn path_for(clip: &Path) -> PathBuf {
        clip.with_extension("deid.json")
    }
}
