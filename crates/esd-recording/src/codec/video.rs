//! Endoscope video samples: `foxglove.CompressedVideo` (protobuf, JSON) and
//! `foxglove_msgs/msg/CompressedVideo` (ROS 2 CDR). One message is one sample of the stream (for
//! H.264, the Annex B NAL units of one frame); the stream's decoder turns them into pixels.

use prost_reflect::{DynamicMessage, Value};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::messages::{ImageMsg, ImagePayload, Message};

use super::wire::MessageForm;
use super::wire::cdr::{self, CdrForm, Field};
use super::wire::json::{self as wj, JsonForm, Time, base64_bytes};
use super::wire::protobuf::{self as pb, ProtobufForm};
use super::wire::ros::{Ros2Header, RosHeader, ros2_timestamped_definition};
use super::{DecodeError, EncodeError, MessageKind};

/// The parts of a video sample message.
fn sample(message: &Message) -> Option<(&ImageMsg, &String, &Vec<u8>)> {
    match message {
        Message::Image(
            img @ ImageMsg {
                payload: ImagePayload::Video { format, data },
                ..
            },
        ) => Some((img, format, data)),
        _ => None,
    }
}

fn video_message(stamp_ns: u64, frame_id: String, format: String, data: Vec<u8>) -> Message {
    Message::Image(ImageMsg {
        stamp_ns,
        frame_id,
        payload: ImagePayload::Video { format, data },
    })
}

// ---------------------------------------------------------------------------------------------
// ROS 2: foxglove_msgs/msg/CompressedVideo

const COMPRESSED_VIDEO_MSG: &str =
    "builtin_interfaces/Time timestamp\nstring frame_id\nuint8[] data\nstring format\n";

/// `foxglove_msgs/msg/CompressedVideo`: `timestamp` and `frame_id` lie on the wire exactly as a
/// `std_msgs/Header` does (a Time, then a string), so the header type reads them.
#[derive(Debug, Serialize, Deserialize)]
pub struct RosCompressedVideo {
    timestamp_frame_id: Ros2Header,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
    format: String,
}

impl MessageForm for RosCompressedVideo {
    const KIND: MessageKind = MessageKind::CompressedVideo;

    fn into_message(self) -> Result<Message, DecodeError> {
        let (stamp_ns, frame_id) = self.timestamp_frame_id.into_parts();
        Ok(video_message(stamp_ns, frame_id, self.format, self.data))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, format, data) = sample(message)?;
        Some(RosCompressedVideo {
            timestamp_frame_id: Ros2Header::new(img.stamp_ns, &img.frame_id),
            data: data.clone(),
            format: format.clone(),
        })
    }
}

impl CdrForm for RosCompressedVideo {
    const LENGTH_PREFIXES: &'static [Field] = &[
        cdr::HEADER[0],
        cdr::HEADER[1],
        cdr::HEADER[2],
        Field::Bytes,
        Field::Bytes,
    ];

    fn definition() -> String {
        ros2_timestamped_definition(COMPRESSED_VIDEO_MSG)
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, JSON

#[derive(Debug, Serialize, Deserialize)]
pub struct JsonCompressedVideo {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    #[serde(with = "base64_bytes")]
    data: Vec<u8>,
    format: String,
}

impl MessageForm for JsonCompressedVideo {
    const KIND: MessageKind = MessageKind::CompressedVideo;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(video_message(
            self.timestamp.ns(),
            self.frame_id,
            self.format,
            self.data,
        ))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, format, data) = sample(message)?;
        Some(JsonCompressedVideo {
            timestamp: Time::from_ns(img.stamp_ns),
            frame_id: img.frame_id.clone(),
            data: data.clone(),
            format: format.clone(),
        })
    }
}

impl JsonForm for JsonCompressedVideo {
    fn json_schema() -> String {
        wj::object_schema(
            "foxglove.CompressedVideo",
            json!({"timestamp": wj::time_schema("nsec"), "frame_id": {"type": "string"},
                   "data": wj::bytes_schema(), "format": {"type": "string"}}),
            &["timestamp", "data", "format"],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, protobuf

pub struct FoxgloveCompressedVideo;

impl ProtobufForm for FoxgloveCompressedVideo {
    const KIND: MessageKind = MessageKind::CompressedVideo;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError> {
        Ok(video_message(
            pb::stamp_ns(m),
            pb::string(m, "frame_id"),
            pb::string(m, "format"),
            pb::bytes(m, "data"),
        ))
    }

    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError> {
        let (img, format, data) =
            sample(message).ok_or_else(|| EncodeError::kind_mismatch(Self::KIND, message))?;
        pb::set_stamp(m, img.stamp_ns)?;
        pb::set(m, "frame_id", Value::String(img.frame_id.clone()))?;
        pb::set(m, "format", Value::String(format.clone()))?;
        pb::set(m, "data", Value::Bytes(data.clone().into()))
    }
}
