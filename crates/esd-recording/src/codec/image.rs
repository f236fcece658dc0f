//! Endoscope images, compressed and raw: `foxglove.CompressedImage` / `foxglove.RawImage`
//! (protobuf, JSON) and `sensor_msgs/CompressedImage` / `sensor_msgs/Image` (ROS 2 CDR, ROS 1).

use prost_reflect::{DynamicMessage, Value};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::messages::{ImageMsg, ImagePayload, Message};

use super::wire::MessageForm;
use super::wire::cdr::{self, CdrForm, Field};
use super::wire::json::{self as wj, JsonForm, Time, base64_bytes};
use super::wire::protobuf::{self as pb, ProtobufForm};
use super::wire::ros::{Ros2Header, RosHeader, ros1_definition, ros2_definition};
use super::wire::ros1::{Ros1Form, Ros1Header};
use super::{DecodeError, EncodeError, MessageKind};

/// The parts of a compressed image message.
fn compressed(message: &Message) -> Option<(&ImageMsg, &String, &Vec<u8>)> {
    match message {
        Message::Image(
            img @ ImageMsg {
                payload: ImagePayload::Compressed { format, data },
                ..
            },
        ) => Some((img, format, data)),
        _ => None,
    }
}

/// A raw image message's pixels: (width, height, encoding, step, data).
struct Raw<'a> {
    width: u32,
    height: u32,
    encoding: &'a str,
    step: u32,
    data: &'a [u8],
}

fn raw(message: &Message) -> Option<(&ImageMsg, Raw<'_>)> {
    match message {
        Message::Image(
            img @ ImageMsg {
                payload:
                    ImagePayload::Raw {
                        width,
                        height,
                        encoding,
                        step,
                        data,
                    },
                ..
            },
        ) => Some((
            img,
            Raw {
                width: *width,
                height: *height,
                encoding,
                step: *step,
                data,
            },
        )),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------------
// ROS: sensor_msgs/CompressedImage, sensor_msgs/Image (the same text in ROS 1 and ROS 2)

const COMPRESSED_IMAGE_MSG: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const IMAGE_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n";

#[derive(Debug, Serialize, Deserialize)]
pub struct RosCompressedImage<H> {
    header: H,
    format: String,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

impl<H: RosHeader> MessageForm for RosCompressedImage<H> {
    const KIND: MessageKind = MessageKind::CompressedImage;

    fn into_message(self) -> Result<Message, DecodeError> {
        let (stamp_ns, frame_id) = self.header.into_parts();
        Ok(Message::Image(ImageMsg {
            stamp_ns,
            frame_id,
            payload: ImagePayload::Compressed {
                format: self.format,
                data: self.data,
            },
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, format, data) = compressed(message)?;
        Some(RosCompressedImage {
            header: H::new(img.stamp_ns, &img.frame_id),
            format: format.clone(),
            data: data.clone(),
        })
    }
}

impl CdrForm for RosCompressedImage<Ros2Header> {
    const LENGTH_PREFIXES: &'static [Field] = &[
        cdr::HEADER[0],
        cdr::HEADER[1],
        cdr::HEADER[2],
        Field::Bytes,
        Field::Bytes,
    ];

    fn definition() -> String {
        ros2_definition(COMPRESSED_IMAGE_MSG, &[])
    }
}

impl Ros1Form for RosCompressedImage<Ros1Header> {
    fn definition() -> String {
        ros1_definition(COMPRESSED_IMAGE_MSG, &[])
    }
}

#[derive(Debug, Serialize, Deserialize)]
pub struct RosImage<H> {
    header: H,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

impl<H: RosHeader> MessageForm for RosImage<H> {
    const KIND: MessageKind = MessageKind::RawImage;

    fn into_message(self) -> Result<Message, DecodeError> {
        if self.is_bigendian != 0 && self.encoding.contains("16") {
            return Err(DecodeError::BigEndianPixels {
                encoding: self.encoding,
            });
        }
        let (stamp_ns, frame_id) = self.header.into_parts();
        Ok(Message::Image(ImageMsg {
            stamp_ns,
            frame_id,
            payload: ImagePayload::Raw {
                width: self.width,
                height: self.height,
                encoding: self.encoding,
                step: self.step,
                data: self.data,
            },
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, r) = raw(message)?;
        Some(RosImage {
            header: H::new(img.stamp_ns, &img.frame_id),
            height: r.height,
            width: r.width,
            encoding: r.encoding.to_owned(),
            is_bigendian: 0,
            step: r.step,
            data: r.data.to_vec(),
        })
    }
}

impl CdrForm for RosImage<Ros2Header> {
    const LENGTH_PREFIXES: &'static [Field] = &[
        cdr::HEADER[0],
        cdr::HEADER[1],
        cdr::HEADER[2],
        Field::U32,
        Field::U32,
        Field::Bytes,
        Field::U8,
        Field::U32,
        Field::Bytes,
    ];

    fn definition() -> String {
        ros2_definition(IMAGE_MSG, &[])
    }
}

impl Ros1Form for RosImage<Ros1Header> {
    fn definition() -> String {
        ros1_definition(IMAGE_MSG, &[])
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, JSON

#[derive(Debug, Serialize, Deserialize)]
pub struct JsonCompressedImage {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    #[serde(with = "base64_bytes")]
    data: Vec<u8>,
    format: String,
}

impl MessageForm for JsonCompressedImage {
    const KIND: MessageKind = MessageKind::CompressedImage;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(Message::Image(ImageMsg {
            stamp_ns: self.timestamp.ns(),
            frame_id: self.frame_id,
            payload: ImagePayload::Compressed {
                format: self.format,
                data: self.data,
            },
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, format, data) = compressed(message)?;
        Some(JsonCompressedImage {
            timestamp: Time::from_ns(img.stamp_ns),
            frame_id: img.frame_id.clone(),
            data: data.clone(),
            format: format.clone(),
        })
    }
}

impl JsonForm for JsonCompressedImage {
    fn json_schema() -> String {
        wj::object_schema(
            "foxglove.CompressedImage",
            json!({"timestamp": wj::time_schema("nsec"), "frame_id": {"type": "string"},
                   "data": wj::bytes_schema(), "format": {"type": "string"}}),
            &["timestamp", "data", "format"],
        )
    }
}

#[derive(Debug, Serialize, Deserialize)]
pub struct JsonRawImage {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    width: u32,
    height: u32,
    encoding: String,
    step: u32,
    #[serde(with = "base64_bytes")]
    data: Vec<u8>,
}

impl MessageForm for JsonRawImage {
    const KIND: MessageKind = MessageKind::RawImage;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(Message::Image(ImageMsg {
            stamp_ns: self.timestamp.ns(),
            frame_id: self.frame_id,
            payload: ImagePayload::Raw {
                width: self.width,
                height: self.height,
                encoding: self.encoding,
                step: self.step,
                data: self.data,
            },
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let (img, r) = raw(message)?;
        Some(JsonRawImage {
            timestamp: Time::from_ns(img.stamp_ns),
            frame_id: img.frame_id.clone(),
            width: r.width,
            height: r.height,
            encoding: r.encoding.to_owned(),
            step: r.step,
            data: r.data.to_vec(),
        })
    }
}

impl JsonForm for JsonRawImage {
    fn json_schema() -> String {
        wj::object_schema(
            "foxglove.RawImage",
            json!({"timestamp": wj::time_schema("nsec"), "frame_id": {"type": "string"},
                   "width": {"type": "integer"}, "height": {"type": "integer"},
                   "encoding": {"type": "string"}, "step": {"type": "integer"},
                   "data": wj::bytes_schema()}),
            &["timestamp", "width", "height", "encoding", "step", "data"],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, protobuf

pub struct FoxgloveCompressedImage;

impl ProtobufForm for FoxgloveCompressedImage {
    const KIND: MessageKind = MessageKind::CompressedImage;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError> {
        Ok(Message::Image(ImageMsg {
            stamp_ns: pb::stamp_ns(m),
            frame_id: pb::string(m, "frame_id"),
            payload: ImagePayload::Compressed {
                format: pb::string(m, "format"),
                data: pb::bytes(m, "data"),
            },
        }))
    }

    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError> {
        let (img, format, data) =
            compressed(message).ok_or_else(|| EncodeError::kind_mismatch(Self::KIND, message))?;
        pb::set_stamp(m, img.stamp_ns)?;
        pb::set(m, "frame_id", Value::String(img.frame_id.clone()))?;
        pb::set(m, "format", Value::String(format.clone()))?;
        pb::set(m, "data", Value::Bytes(data.clone().into()))
    }
}

pub struct FoxgloveRawImage;

impl ProtobufForm for FoxgloveRawImage {
    const KIND: MessageKind = MessageKind::RawImage;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError> {
        Ok(Message::Image(ImageMsg {
            stamp_ns: pb::stamp_ns(m),
            frame_id: pb::string(m, "frame_id"),
            payload: ImagePayload::Raw {
                width: pb::uint(m, "width"),
                height: pb::uint(m, "height"),
                encoding: pb::string(m, "encoding"),
                step: pb::uint(m, "step"),
                data: pb::bytes(m, "data"),
            },
        }))
    }

    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError> {
        let (img, r) =
            raw(message).ok_or_else(|| EncodeError::kind_mismatch(Self::KIND, message))?;
        pb::set_stamp(m, img.stamp_ns)?;
        pb::set(m, "frame_id", Value::String(img.frame_id.clone()))?;
        pb::set(m, "width", Value::U32(r.width))?;
        pb::set(m, "height", Value::U32(r.height))?;
        pb::set(m, "encoding", Value::String(r.encoding.to_owned()))?;
        pb::set(m, "step", Value::U32(r.step))?;
        pb::set(m, "data", Value::Bytes(r.data.to_vec().into()))
    }
}
