//! Why a payload does not decode, a channel has no decoder, or a message does not encode.

use crate::messages::Message;
use crate::profile::WireEncoding;

use super::{MessageEncoding, MessageKind, SchemaEncoding};

/// A payload that does not decode as its channel's form.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("protobuf: {0}")]
    Protobuf(#[from] prost::DecodeError),
    #[error("CDR: {0}")]
    Cdr(#[from] cdr::Error),
    /// Anything but a length past the end (that is `LengthPastEnd`).
    #[error("ROS 1: {0}")]
    Ros1(super::wire::ros1::Error),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A `string` or array whose length prefix (at `offset` in the message) declares more bytes or
    /// elements than the message has left: rejected before anything of that length is allocated.
    #[error(
        "a length of {declared} at offset {offset} runs past the end of the {message_bytes}-byte message"
    )]
    LengthPastEnd {
        declared: u32,
        offset: usize,
        message_bytes: usize,
    },
    /// A fixed-size array of another size.
    #[error("{field} has {got} values, expected {expected}")]
    ArrayLength {
        field: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("big-endian {encoding} images are not supported")]
    BigEndianPixels { encoding: String },
}

/// Why a channel of a known schema has no decoder.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    #[error("{schema} with message encoding {message_encoding:?} is not in the profile")]
    NoForm {
        schema: String,
        message_encoding: String,
    },
    #[error("{message_encoding} messages need a {expected} schema, not {found:?}")]
    SchemaEncoding {
        message_encoding: MessageEncoding,
        expected: SchemaEncoding,
        found: String,
    },
    #[error("schema {schema}: invalid FileDescriptorSet: {source}")]
    DescriptorSet {
        schema: String,
        #[source]
        source: prost::DecodeError,
    },
    #[error("schema {schema}: invalid FileDescriptorSet: {source}")]
    Descriptors {
        schema: String,
        #[source]
        source: prost_reflect::DescriptorError,
    },
    #[error("schema {schema}: invalid FileDescriptorSet: {file}: unknown syntax {syntax:?}")]
    UnknownSyntax {
        schema: String,
        file: String,
        syntax: String,
    },
    #[error("schema {schema}: message not in its FileDescriptorSet")]
    MessageMissing { schema: String },
}

/// Why a channel has no decoder.
#[derive(Debug, thiserror::Error)]
pub enum Unsupported {
    /// The schema is not part of the profile: listed and skipped.
    #[error("unknown schema (skipped)")]
    UnknownSchema,
    /// The schema is known but its encoding or data is not usable.
    #[error(transparent)]
    Invalid(#[from] SchemaError),
}

/// A message that cannot be written in a recording encoding.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("{kind:?} has no form in {encoding:?} recordings")]
    NoForm {
        kind: MessageKind,
        encoding: WireEncoding,
    },
    /// A channel's schema and message encoding that no form of the profile has.
    #[error("{schema} with message encoding {message_encoding:?} is not in the profile")]
    NotInProfile {
        schema: String,
        message_encoding: String,
    },
    /// A form handed a message of another kind.
    #[error("a {got:?} message is no {form:?}")]
    KindMismatch { form: MessageKind, got: MessageKind },
    #[error("{schema} is not in the embedded foxglove descriptors")]
    MissingDescriptor { schema: String },
    #[error("protobuf field {field}: {source}")]
    ProtobufField {
        field: &'static str,
        #[source]
        source: prost_reflect::SetFieldError,
    },
    #[error("CDR: {0}")]
    Cdr(#[from] cdr::Error),
    #[error("ROS 1: {0}")]
    Ros1(#[from] super::wire::ros1::Error),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl EncodeError {
    /// A form of kind `form` handed `message`.
    pub(super) fn kind_mismatch(form: MessageKind, message: &Message) -> Self {
        EncodeError::KindMismatch {
            form,
            got: MessageKind::of(message),
        }
    }
}
