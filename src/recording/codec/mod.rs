//! Message codecs: the schema registry (schema name + encoding → one decoder) and the writers' encoders.

pub mod json;
pub mod protobuf;
pub mod ros2;

use crate::recording::messages::{ImagePayload, Message};
use crate::recording::profile::{WireEncoding, schemas};

/// The message shapes of the profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum MessageKind {
    CompressedImage,
    RawImage,
    JointState,
    TipPose,
    CameraModel,
    Annotation,
}

impl MessageKind {
    pub fn of(message: &Message) -> MessageKind {
        match message {
            Message::Image(img) => match img.payload {
                ImagePayload::Compressed { .. } => MessageKind::CompressedImage,
                ImagePayload::Raw { .. } => MessageKind::RawImage,
            },
            Message::JointState(_) => MessageKind::JointState,
            Message::TipPose(_) => MessageKind::TipPose,
            Message::CameraModel(_) => MessageKind::CameraModel,
            Message::Annotation(_) => MessageKind::Annotation,
        }
    }

    /// The kind a schema name stands for, in any of the profile's encodings.
    pub fn from_schema_name(name: &str) -> Option<MessageKind> {
        Some(match name {
            schemas::FOXGLOVE_COMPRESSED_IMAGE | schemas::ROS_COMPRESSED_IMAGE => {
                MessageKind::CompressedImage
            }
            schemas::FOXGLOVE_RAW_IMAGE | schemas::ROS_IMAGE => MessageKind::RawImage,
            schemas::ROS_JOINT_STATE => MessageKind::JointState,
            schemas::FOXGLOVE_POSE_IN_FRAME | schemas::ROS_POSE_STAMPED => MessageKind::TipPose,
            schemas::FOXGLOVE_CAMERA_CALIBRATION | schemas::ROS_CAMERA_INFO => {
                MessageKind::CameraModel
            }
            schemas::DISSECTION_ANNOTATION => MessageKind::Annotation,
            _ => return None,
        })
    }
}

/// Splits nanoseconds since the epoch into (seconds, nanoseconds).
pub(crate) fn sec_nsec_from_ns(ns: u64) -> (i64, u32) {
    ((ns / 1_000_000_000) as i64, (ns % 1_000_000_000) as u32)
}

/// Joins (seconds, nanoseconds); negative times clamp to 0.
pub(crate) fn ns_from_sec_nsec(sec: i64, nsec: u32) -> u64 {
    (sec.max(0) as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(u64::from(nsec))
}

/// How a channel is declared in an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
    pub message_encoding: String,
}

/// The concrete wire format of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wire {
    Protobuf,
    Cdr,
    Json,
}

/// The wire format a recording encoding uses for a kind (joint states and annotations have no
/// foxglove protobuf schema and are JSON there; annotations are JSON everywhere).
fn wire_for(kind: MessageKind, encoding: WireEncoding) -> Wire {
    match (encoding, kind) {
        (_, MessageKind::Annotation) => Wire::Json,
        (WireEncoding::Protobuf, MessageKind::JointState) => Wire::Json,
        (WireEncoding::Protobuf, _) => Wire::Protobuf,
        (WireEncoding::Ros2, _) => Wire::Cdr,
        (WireEncoding::Json, _) => Wire::Json,
    }
}

/// The schema and encodings for writing `kind` in a recording of `encoding`.
pub fn channel_spec(kind: MessageKind, encoding: WireEncoding) -> Result<ChannelSpec, String> {
    let wire = wire_for(kind, encoding);
    let schema_name = match (wire, kind) {
        (Wire::Cdr, MessageKind::CompressedImage) => schemas::ROS_COMPRESSED_IMAGE,
        (Wire::Cdr, MessageKind::RawImage) => schemas::ROS_IMAGE,
        (Wire::Cdr, MessageKind::TipPose) => schemas::ROS_POSE_STAMPED,
        (Wire::Cdr, MessageKind::CameraModel) => schemas::ROS_CAMERA_INFO,
        (_, MessageKind::CompressedImage) => schemas::FOXGLOVE_COMPRESSED_IMAGE,
        (_, MessageKind::RawImage) => schemas::FOXGLOVE_RAW_IMAGE,
        (_, MessageKind::TipPose) => schemas::FOXGLOVE_POSE_IN_FRAME,
        (_, MessageKind::CameraModel) => schemas::FOXGLOVE_CAMERA_CALIBRATION,
        (_, MessageKind::JointState) => schemas::ROS_JOINT_STATE,
        (_, MessageKind::Annotation) => schemas::DISSECTION_ANNOTATION,
    };
    Ok(match wire {
        Wire::Protobuf => ChannelSpec {
            schema_name: schema_name.into(),
            schema_encoding: "protobuf".into(),
            schema_data: protobuf::schema_data(kind)?,
            message_encoding: "protobuf".into(),
        },
        Wire::Cdr => ChannelSpec {
            schema_name: schema_name.into(),
            schema_encoding: "ros2msg".into(),
            schema_data: ros2::schema_text(kind).into_bytes(),
            message_encoding: "cdr".into(),
        },
        Wire::Json => ChannelSpec {
            schema_name: schema_name.into(),
            schema_encoding: "jsonschema".into(),
            schema_data: json::schema_text(kind).into_bytes(),
            message_encoding: "json".into(),
        },
    })
}

/// Encodes a message for a channel declared by `channel_spec(kind, encoding)`.
pub fn encode(message: &Message, encoding: WireEncoding) -> Result<Vec<u8>, String> {
    match wire_for(MessageKind::of(message), encoding) {
        Wire::Protobuf => protobuf::encode(message),
        Wire::Cdr => ros2::encode(message),
        Wire::Json => json::encode(message),
    }
}

/// One channel's decoder, chosen from its schema (built once per schema and file).
#[derive(Debug, Clone)]
pub enum Decoder {
    Protobuf(protobuf::ProtobufDecoder),
    Cdr(MessageKind),
    Json(MessageKind),
}

/// Why a channel has no decoder.
#[derive(Debug, Clone, PartialEq)]
pub enum Unsupported {
    /// The schema is not part of the profile: listed and skipped.
    UnknownSchema,
    /// The schema is known but its encoding or data is not usable.
    Invalid(String),
}

impl Decoder {
    /// The decoder for a channel's schema and message encoding.
    pub fn for_channel(
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
        message_encoding: &str,
    ) -> Result<Decoder, Unsupported> {
        let kind = MessageKind::from_schema_name(schema_name).ok_or(Unsupported::UnknownSchema)?;
        match message_encoding {
            "protobuf" => {
                if schema_encoding != "protobuf" {
                    return Err(Unsupported::Invalid(format!(
                        "protobuf messages need a protobuf schema, not {schema_encoding:?}"
                    )));
                }
                if kind == MessageKind::JointState || kind == MessageKind::Annotation {
                    return Err(Unsupported::Invalid(format!(
                        "{schema_name} has no protobuf form in the profile"
                    )));
                }
                protobuf::ProtobufDecoder::from_schema(kind, schema_name, schema_data)
                    .map(Decoder::Protobuf)
                    .map_err(Unsupported::Invalid)
            }
            "cdr" if kind != MessageKind::Annotation => Ok(Decoder::Cdr(kind)),
            "json" => Ok(Decoder::Json(kind)),
            other => Err(Unsupported::Invalid(format!(
                "{schema_name} with message encoding {other:?} is not in the profile"
            ))),
        }
    }

    pub fn kind(&self) -> MessageKind {
        match self {
            Decoder::Protobuf(p) => p.kind(),
            Decoder::Cdr(kind) | Decoder::Json(kind) => *kind,
        }
    }

    pub fn decode(&self, data: &[u8]) -> Result<Message, String> {
        match self {
            Decoder::Protobuf(p) => p.decode(data),
            Decoder::Cdr(kind) => ros2::decode(*kind, data),
            Decoder::Json(kind) => json::decode(*kind, data),
        }
    }
}
