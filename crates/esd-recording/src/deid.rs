//! De-identification of a clip's messages (`clip --deidentify`, docs/design.md#de-identified-clips):
//! every time shifted by one offset so the clip starts at [`EPOCH_NS`], payloads re-encoded
//! through the codecs with fixed strings where the profile needs none, channel metadata kept only
//! for [`KEPT_CHANNEL_METADATA`], the frames blacked out outside the field of view ([`fov`]) or
//! wholly (`--blank`, their joint states and tip poses left out) and flagged when they look out of
//! the body ([`frames`]), and the record of what was done (`CLIP.deid.json`).

pub mod fov;
pub mod frames;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use frames::{FlaggedFrame, FrameOut, Frames, MaskRecord};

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
    /// The recorded log time written as [`EPOCH_NS`]: the clip's start, or the earliest start of
    /// recordings de-identified together (`ClipOptions::time_origin_ns`).
    origin_ns: u64,
    registry: SchemaRegistry,
    /// Recorded clip id → its replacement.
    clip_ids: HashMap<String, String>,
    /// Messages left out because they do not decode (a payload that cannot be read cannot be
    /// rewritten, nor shown to hold nothing identifying).
    pub(crate) undecodable: u64,
    pub(crate) problems: ProblemLog,
    file: String,
    /// The frames' pixels.
    pub(crate) frames: Frames,
    /// Joint states and tip poses left out with the frames of `--blank`.
    pub(crate) kinematics_blanked: u64,
}

impl Deidentifier {
    pub(crate) fn new(origin_ns: u64, file: &Path, frames: Frames) -> Self {
        Deidentifier {
            origin_ns,
            registry: SchemaRegistry::default(),
            clip_ids: HashMap::new(),
            undecodable: 0,
            problems: ProblemLog::default(),
            file: file.display().to_string(),
            frames,
            kinematics_blanked: 0,
        }
    }

    /// The clip's time for a recorded time: shifted by the one offset (intervals exact to the
    /// nanosecond); a time before the clip's start (a message carried to it, a payload stamped
    /// before it was logged) becomes the start.
    pub(crate) fn time_ns(&self, recorded_ns: u64) -> u64 {
        EPOCH_NS.saturating_add(recorded_ns.saturating_sub(self.origin_ns))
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

    /// What to write for `m`, logged at `log_time_ns` (recorded; a message carried to the clip's
    /// start is logged there): its payload de-identified — decoded, its times shifted, its strings
    /// replaced, a frame's pixels blacked out ([`Frames`]), encoded back in its channel's form —
    /// at the clip's log time. None when it does not decode (counted, reported) or is a joint
    /// state or tip pose in a `--blank` range; a video sample gives the pictures it completes.
    pub(crate) fn payloads(
        &mut self,
        m: &RawMessage,
        log_time_ns: u64,
    ) -> Result<Vec<(u64, Vec<u8>)>> {
        let decoded = match self.registry.decoder(&m.channel) {
            Ok(decoder) => decoder.decode(&m.data).map_err(|e| e.to_string()),
            Err(e) => Err(e.to_string()),
        };
        let mut message = match decoded {
            Ok(message) => message,
            Err(why) => {
                self.left_out(&m.channel, log_time_ns, m.file_offset, &why);
                return Ok(Vec::new());
            }
        };
        // (from the clip's start: what --blank and the record's times count in)
        let t_ns = log_time_ns.saturating_sub(self.origin_ns);
        if matches!(message, Message::JointState(_) | Message::TipPose(_))
            && self.frames.blanked(t_ns)
        {
            self.kinematics_blanked += 1;
            return Ok(Vec::new());
        }
        self.rewrite(&mut message);
        let frames = match message {
            Message::Image(img) => self.frames.image(&m.channel, t_ns, img)?,
            other => return Ok(vec![(EPOCH_NS + t_ns, encode(&m.channel, &other)?)]),
        };
        self.frames_out(&m.channel, m.file_offset, frames)
    }

    /// The frames `Frames` gave for one channel, encoded at the clip's log times; those lost
    /// reported.
    fn frames_out(
        &mut self,
        channel: &ChannelMeta,
        file_offset: u64,
        frames: Vec<FrameOut>,
    ) -> Result<Vec<(u64, Vec<u8>)>> {
        let mut out = Vec::new();
        for (t_ns, frame) in frames {
            match frame {
                Ok(img) => out.push((EPOCH_NS + t_ns, encode(channel, &Message::Image(img))?)),
                Err(why) => self.left_out(channel, self.origin_ns + t_ns, file_offset, &why),
            }
        }
        Ok(out)
    }

    /// The frames still in the video decoders at the clip's end, with their channels.
    pub(crate) fn finish_frames(&mut self) -> Result<Vec<ChannelMessage>> {
        let mut out = Vec::new();
        for (channel, frame) in self.frames.finish()? {
            for (t_ns, data) in self.frames_out(&channel, 0, vec![frame])? {
                out.push((channel.clone(), t_ns, data));
            }
        }
        Ok(out)
    }

    /// A message (or a frame) that does not decode, left out and reported.
    fn left_out(&mut self, channel: &ChannelMeta, log_time_ns: u64, file_offset: u64, why: &str) {
        self.undecodable += 1;
        self.problems.report(
            ProblemKind::DecodeFailed,
            Location {
                file: self.file.clone(),
                topic: Some(channel.topic.clone()),
                log_time_ns: Some(log_time_ns),
                file_offset: Some(file_offset),
            },
            format!("left out of the de-identified clip: {why}"),
        );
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

/// A message to write: its channel, log time and payload.
pub(crate) type ChannelMessage = (Arc<ChannelMeta>, u64, Vec<u8>);

/// `message` encoded in `channel`'s form.
fn encode(channel: &ChannelMeta, message: &Message) -> Result<Vec<u8>> {
    codec::reencode(&channel.schema_name, &channel.message_encoding, message).map_err(|source| {
        Error::EncodeMessage {
            topic: channel.topic.clone(),
            source,
        }
    })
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
    /// The field of view kept: every pixel outside it is black.
    pub mask: MaskRecord,
    /// How the frames were encoded again.
    pub images: ImagesRecord,
    /// `--blank`: the frames replaced by black ones, their joint states and tip poses left out.
    pub blanked: BlankedRecord,
    /// Frames that look out of the body: flagged, not acted on.
    pub out_of_body: OutOfBodyRecord,
}

/// How a de-identified clip's frames were encoded again.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImagesRecord {
    pub frames: u64,
    pub jpeg_frames: u64,
    /// JPEG frames keep their own quantisation tables and chroma sampling; the IJG quality those
    /// tables are nearest to (the first frame's) and whether they are exactly IJG's.
    pub jpeg_quality: Option<u8>,
    pub jpeg_quality_exact: Option<bool>,
    pub video_frames: u64,
    /// H.264 video: encoded again at this bitrate (the recorded stream's), keyframes where the
    /// recording had them.
    pub video_bitrate_kbps: Option<u32>,
}

/// The frames `--blank` replaced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BlankedRecord {
    /// The ranges asked for, seconds from the clip's start (inclusive).
    pub ranges_s: Vec<[f64; 2]>,
    /// The frames blacked out, seconds from the clip's start.
    pub frames_s: Vec<f64>,
    /// Joint state and tip pose messages left out.
    pub kinematics_messages_left_out: u64,
}

/// The frames flagged as out of the body.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OutOfBodyRecord {
    pub rule: &'static str,
    pub frames: Vec<FlaggedFrame>,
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
    pub(crate) fn new(
        left_out: LeftOut,
        library: &'static str,
        deid: &Deidentifier,
        blank_s: &[(f64, f64)],
    ) -> Self {
        let frames = &deid.frames;
        DeidRecord {
            mask: frames.mask.record.clone(),
            images: ImagesRecord {
                frames: frames.frames,
                jpeg_frames: frames.jpeg_frames,
                jpeg_quality: frames.jpeg_quality.map(|(q, _)| q),
                jpeg_quality_exact: frames.jpeg_quality.map(|(_, exact)| exact),
                video_frames: frames.video_frames,
                video_bitrate_kbps: (frames.video_frames > 0)
                    .then_some(frames.video_options().bitrate_kbps),
            },
            blanked: BlankedRecord {
                ranges_s: blank_s.iter().map(|(a, b)| [*a, *b]).collect(),
                frames_s: frames.blanked_s.clone(),
                kinematics_messages_left_out: deid.kinematics_blanked,
            },
            out_of_body: OutOfBodyRecord {
                rule: frames::OUT_OF_BODY_RULE,
                frames: frames.flagged.clone(),
            },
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
