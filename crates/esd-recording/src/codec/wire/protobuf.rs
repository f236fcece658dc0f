//! Protobuf by reflection: descriptors from a channel's FileDescriptorSet (prost-reflect), the
//! embedded foxglove descriptor pool the writer uses, and field getters and setters.

use std::sync::OnceLock;

use prost::Message as _;
use prost_reflect::{
    DescriptorPool, DynamicMessage, FileDescriptor, MessageDescriptor, ReflectMessage, Value,
};

use crate::codec::{DecodeError, EncodeError, MessageKind, SchemaError};
use crate::messages::Message;

use super::{ns_from_sec_nsec, sec_nsec_from_ns};

/// A message kind's protobuf form: how its fields read into, and write from, the profile's message.
pub trait ProtobufForm {
    const KIND: MessageKind;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError>;

    /// Sets `m`'s fields from `message` (of `KIND`).
    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError>;
}

/// The foxglove schemas this crate writes, from the official `foxglove-schemas-protobuf` package
/// (regenerate with `tools/foxglove_fdset.py`).
const FOXGLOVE_FDSET: &[u8] = include_bytes!("../../schemas/foxglove.fdset");

fn foxglove_pool() -> &'static DescriptorPool {
    static POOL: OnceLock<DescriptorPool> = OnceLock::new();
    POOL.get_or_init(|| {
        DescriptorPool::decode(FOXGLOVE_FDSET)
            .expect("the embedded foxglove descriptor set is valid")
    })
}

fn writer_descriptor(schema_name: &str) -> Result<MessageDescriptor, EncodeError> {
    foxglove_pool()
        .get_message_by_name(schema_name)
        .ok_or_else(|| EncodeError::MissingDescriptor {
            schema: schema_name.to_owned(),
        })
}

/// The serialized FileDescriptorSet of an embedded foxglove schema: its file and every dependency,
/// dependencies first (what Foxglove's writers store as schema data).
pub fn file_descriptor_set(schema_name: &str) -> Result<Vec<u8>, EncodeError> {
    fn visit(file: FileDescriptor, out: &mut Vec<prost_types::FileDescriptorProto>) {
        if out.iter().any(|f| f.name() == file.name()) {
            return;
        }
        for dep in file.dependencies() {
            visit(dep, out);
        }
        out.push(file.file_descriptor_proto().clone());
    }
    let mut files = Vec::new();
    visit(writer_descriptor(schema_name)?.parent_file(), &mut files);
    Ok(prost_types::FileDescriptorSet { file: files }.encode_to_vec())
}

/// The message type `schema_name` in a channel's schema data (a FileDescriptorSet).
pub fn descriptor(schema_name: &str, data: &[u8]) -> Result<MessageDescriptor, SchemaError> {
    let schema = || schema_name.to_owned();
    // prost-reflect 0.16 panics (index out of bounds) on a file whose syntax it does not know,
    // instead of returning its UnknownSyntax error: check the syntaxes first.
    let set = prost_types::FileDescriptorSet::decode(data).map_err(|source| {
        SchemaError::DescriptorSet {
            schema: schema(),
            source,
        }
    })?;
    if let Some(file) = set
        .file
        .iter()
        .find(|f| !matches!(f.syntax.as_deref(), None | Some("proto2" | "proto3")))
    {
        return Err(SchemaError::UnknownSyntax {
            schema: schema(),
            file: file.name().to_owned(),
            syntax: file.syntax().to_owned(),
        });
    }
    let pool = DescriptorPool::decode(data).map_err(|source| SchemaError::Descriptors {
        schema: schema(),
        source,
    })?;
    pool.get_message_by_name(schema_name)
        .ok_or_else(|| SchemaError::MessageMissing { schema: schema() })
}

/// A payload as a message of `descriptor`.
pub fn decode(descriptor: &MessageDescriptor, data: &[u8]) -> Result<DynamicMessage, DecodeError> {
    Ok(DynamicMessage::decode(descriptor.clone(), data)?)
}

/// Encodes `message` as the embedded foxglove schema `schema_name`, its fields set by `write`.
pub fn encode(
    schema_name: &str,
    message: &Message,
    write: fn(&Message, &mut DynamicMessage) -> Result<(), EncodeError>,
) -> Result<Vec<u8>, EncodeError> {
    let mut m = DynamicMessage::new(writer_descriptor(schema_name)?);
    write(message, &mut m)?;
    Ok(m.encode_to_vec())
}

// ---------------------------------------------------------------------------------------------
// Reading fields: a field that is absent or of another type reads as its default.

fn field(m: &DynamicMessage, name: &str) -> Option<Value> {
    m.descriptor()
        .get_field_by_name(name)
        .map(|f| m.get_field(&f).into_owned())
}

pub fn string(m: &DynamicMessage, name: &str) -> String {
    match field(m, name) {
        Some(Value::String(s)) => s,
        _ => String::new(),
    }
}

pub fn bytes(m: &DynamicMessage, name: &str) -> Vec<u8> {
    match field(m, name) {
        Some(Value::Bytes(b)) => b.to_vec(),
        _ => Vec::new(),
    }
}

pub fn uint(m: &DynamicMessage, name: &str) -> u32 {
    match field(m, name) {
        Some(Value::U32(v)) => v,
        Some(Value::I32(v)) => v.max(0) as u32,
        Some(Value::U64(v)) => v.min(u64::from(u32::MAX)) as u32,
        _ => 0,
    }
}

pub fn float(m: &DynamicMessage, name: &str) -> f64 {
    match field(m, name) {
        Some(Value::F64(v)) => v,
        Some(Value::F32(v)) => f64::from(v),
        _ => 0.0,
    }
}

pub fn floats(m: &DynamicMessage, name: &str) -> Vec<f64> {
    match field(m, name) {
        Some(Value::List(values)) => values
            .iter()
            .map(|v| v.as_f64().or(v.as_f32().map(f64::from)).unwrap_or(f64::NAN))
            .collect(),
        _ => Vec::new(),
    }
}

/// A repeated float field of exactly `N` values.
pub fn fixed<const N: usize>(
    m: &DynamicMessage,
    name: &'static str,
) -> Result<[f64; N], DecodeError> {
    floats(m, name)
        .try_into()
        .map_err(|v: Vec<f64>| DecodeError::ArrayLength {
            field: name,
            got: v.len(),
            expected: N,
        })
}

pub fn message(m: &DynamicMessage, name: &str) -> Option<DynamicMessage> {
    match field(m, name) {
        Some(Value::Message(inner)) => Some(inner),
        _ => None,
    }
}

/// The `timestamp` field (`google.protobuf.Timestamp`) in nanoseconds; 0 when absent.
pub fn stamp_ns(m: &DynamicMessage) -> u64 {
    message(m, "timestamp").map_or(0, |t| {
        let seconds = match field(&t, "seconds") {
            Some(Value::I64(s)) => s,
            _ => 0,
        };
        let nanos = match field(&t, "nanos") {
            Some(Value::I32(n)) => n.max(0) as u32,
            _ => 0,
        };
        ns_from_sec_nsec(seconds, nanos)
    })
}

// ---------------------------------------------------------------------------------------------
// Writing fields.

pub fn set(m: &mut DynamicMessage, name: &'static str, value: Value) -> Result<(), EncodeError> {
    m.try_set_field_by_name(name, value)
        .map_err(|source| EncodeError::ProtobufField {
            field: name,
            source,
        })
}

pub fn float_list(values: &[f64]) -> Value {
    Value::List(values.iter().map(|v| Value::F64(*v)).collect())
}

/// Sets the message field `name` to a new message of its type, filled by `fill`.
pub fn set_message(
    m: &mut DynamicMessage,
    name: &'static str,
    fill: impl FnOnce(&mut DynamicMessage) -> Result<(), EncodeError>,
) -> Result<(), EncodeError> {
    let descriptor = m
        .descriptor()
        .get_field_by_name(name)
        .and_then(|f| f.kind().as_message().cloned());
    let descriptor = descriptor.ok_or(EncodeError::ProtobufField {
        field: name,
        source: prost_reflect::SetFieldError::NotFound,
    })?;
    let mut inner = DynamicMessage::new(descriptor);
    fill(&mut inner)?;
    set(m, name, Value::Message(inner))
}

/// Sets the `timestamp` field (`google.protobuf.Timestamp`) to `ns`.
pub fn set_stamp(m: &mut DynamicMessage, ns: u64) -> Result<(), EncodeError> {
    let (seconds, nanos) = sec_nsec_from_ns(ns);
    set_message(m, "timestamp", |t| {
        set(t, "seconds", Value::I64(seconds))?;
        set(t, "nanos", Value::I32(nanos as i32))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::schemas;

    /// Catches the syntax check going: prost-reflect would panic on the unknown syntax.
    #[test]
    fn a_file_of_unknown_syntax_is_an_error_not_a_panic() {
        let name = schemas::FOXGLOVE_POSE_IN_FRAME;
        let data = file_descriptor_set(name).unwrap();
        assert!(descriptor(name, &data).is_ok());
        let mut set = prost_types::FileDescriptorSet::decode(&data[..]).unwrap();
        set.file[0].syntax = Some("proto4".into());
        let err = descriptor(name, &set.encode_to_vec()).unwrap_err();
        assert!(
            matches!(&err, SchemaError::UnknownSyntax { syntax, .. } if syntax == "proto4"),
            "{err}"
        );
    }
}
