//! Message codecs by message schema: one module per message kind holding all its wire forms, the
//! shared wire machinery, and the one table (`table`) that maps a channel's schema and message
//! encoding to a decoder, and a message kind in a recording encoding to a channel and its encoder.

mod annotation;
mod camera;
mod error;
mod image;
mod joints;
mod pose;
mod table;
mod video;
mod wire;

use std::str::FromStr as _;

pub use error::{DecodeError, EncodeError, SchemaError, Unsupported};

use crate::messages::{ImagePayload, Message};
use crate::profile::WireEncoding;
use table::{Codec, SchemaSource};

/// The message shapes of the profile.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, strum::VariantArray,
)]
pub enum MessageKind {
    CompressedImage,
    CompressedVideo,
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
                ImagePayload::Video { .. } => MessageKind::CompressedVideo,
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
        table::FORMS
            .iter()
            .find(|f| f.schema_name == name)
            .map(|f| f.kind)
    }
}

/// A channel's message encoding (MCAP `Channel.message_encoding`), for the encodings the profile
/// reads.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, strum::EnumString, strum::AsRefStr, strum::Display,
)]
#[strum(serialize_all = "lowercase")]
pub enum MessageEncoding {
    Protobuf,
    Cdr,
    Ros1,
    Json,
}

/// A schema's encoding (MCAP `Schema.encoding`), for the schema formats the profile writes.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, strum::EnumString, strum::AsRefStr, strum::Display,
)]
#[strum(serialize_all = "lowercase")]
pub enum SchemaEncoding {
    /// A serialized `google.protobuf.FileDescriptorSet`.
    Protobuf,
    /// ROS 2 `.msg` text with its dependencies, as rosbag2 concatenates them.
    Ros2Msg,
    /// ROS 1 `.msg` text with its dependencies (a rosbag connection's `message_definition`).
    Ros1Msg,
    /// A JSON Schema.
    JsonSchema,
}

/// How a channel is declared in an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    pub schema_name: &'static str,
    pub schema_encoding: SchemaEncoding,
    pub schema_data: Vec<u8>,
    pub message_encoding: MessageEncoding,
}

/// The schema and encodings for writing `kind` in a recording of `encoding`.
pub fn channel_spec(kind: MessageKind, encoding: WireEncoding) -> Result<ChannelSpec, EncodeError> {
    spec_of(table::written(kind, encoding)?)
}

/// Encodes a message for a channel declared by `channel_spec(kind, encoding)`.
pub fn encode(message: &Message, encoding: WireEncoding) -> Result<Vec<u8>, EncodeError> {
    encode_in(table::written(MessageKind::of(message), encoding)?, message)
}

/// How a channel read in the form of `schema_name` and `message_encoding` is declared when its
/// messages are written back in that form ([`reencode`]): the profile's own schema for the form.
pub fn channel_spec_of(
    schema_name: &str,
    message_encoding: &str,
) -> Result<ChannelSpec, EncodeError> {
    spec_of(read_form(schema_name, message_encoding)?)
}

/// Encodes a message back into the form of the channel it was read from (its schema name and
/// message encoding), for a channel declared by [`channel_spec_of`]: only the fields the profile
/// reads survive.
pub fn reencode(
    schema_name: &str,
    message_encoding: &str,
    message: &Message,
) -> Result<Vec<u8>, EncodeError> {
    encode_in(read_form(schema_name, message_encoding)?, message)
}

fn read_form(
    schema_name: &str,
    message_encoding: &str,
) -> Result<&'static table::Form, EncodeError> {
    MessageEncoding::from_str(message_encoding)
        .ok()
        .and_then(|encoding| table::read(schema_name, encoding))
        .ok_or_else(|| EncodeError::NotInProfile {
            schema: schema_name.to_owned(),
            message_encoding: message_encoding.to_owned(),
        })
}

fn spec_of(form: &table::Form) -> Result<ChannelSpec, EncodeError> {
    let schema_data = match form.schema {
        SchemaSource::Descriptor => wire::protobuf::file_descriptor_set(form.schema_name)?,
        SchemaSource::Text(text) => text().into_bytes(),
    };
    Ok(ChannelSpec {
        schema_name: form.schema_name,
        schema_encoding: form.schema_encoding,
        schema_data,
        message_encoding: form.message_encoding,
    })
}

fn encode_in(form: &table::Form, message: &Message) -> Result<Vec<u8>, EncodeError> {
    match form.codec {
        Codec::Protobuf { write, .. } => wire::protobuf::encode(form.schema_name, message, write),
        Codec::Bytes { encode, .. } => encode(message),
    }
}

/// One channel's decoder, chosen from its schema (built once per schema and file).
#[derive(Debug, Clone)]
pub struct Decoder {
    kind: MessageKind,
    reader: Reader,
}

#[derive(Debug, Clone)]
enum Reader {
    Bytes(table::DecodeFn),
    /// Through the message type of the channel's own FileDescriptorSet.
    Protobuf {
        descriptor: prost_reflect::MessageDescriptor,
        read: table::ReadFn,
    },
}

impl Decoder {
    /// The decoder for a channel's schema and message encoding, as the file declares them.
    pub fn for_channel(
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
        message_encoding: &str,
    ) -> Result<Decoder, Unsupported> {
        if MessageKind::from_schema_name(schema_name).is_none() {
            return Err(Unsupported::UnknownSchema);
        }
        let no_form = || SchemaError::NoForm {
            schema: schema_name.to_owned(),
            message_encoding: message_encoding.to_owned(),
        };
        let encoding = MessageEncoding::from_str(message_encoding).map_err(|_| no_form())?;
        let form = table::read(schema_name, encoding).ok_or_else(no_form)?;
        let reader = match form.codec {
            Codec::Protobuf { read, .. } => {
                if schema_encoding != SchemaEncoding::Protobuf.as_ref() {
                    return Err(SchemaError::SchemaEncoding {
                        message_encoding: encoding,
                        expected: form.schema_encoding,
                        found: schema_encoding.to_owned(),
                    }
                    .into());
                }
                Reader::Protobuf {
                    descriptor: wire::protobuf::descriptor(schema_name, schema_data)?,
                    read,
                }
            }
            Codec::Bytes { decode, .. } => Reader::Bytes(decode),
        };
        Ok(Decoder {
            kind: form.kind,
            reader,
        })
    }

    pub fn kind(&self) -> MessageKind {
        self.kind
    }

    pub fn decode(&self, data: &[u8]) -> Result<Message, DecodeError> {
        match &self.reader {
            Reader::Bytes(decode) => decode(data),
            Reader::Protobuf { descriptor, read } => {
                read(&wire::protobuf::decode(descriptor, data)?)
            }
        }
    }
}
