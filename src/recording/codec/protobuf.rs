//! Foxglove protobuf messages, decoded through the FileDescriptorSet stored in each schema.

use std::sync::OnceLock;

use prost::Message as _;
use prost_reflect::{
    DescriptorPool, DynamicMessage, FileDescriptor, MessageDescriptor, ReflectMessage, Value,
};

use crate::recording::messages::{CameraModelMsg, ImageMsg, ImagePayload, Message, TipPoseMsg};
use crate::recording::profile::schemas;

use super::{MessageKind, ns_from_sec_nsec, sec_nsec_from_ns};

/// The foxglove schemas this crate writes, from the official `foxglove-schemas-protobuf` package
/// (regenerate with `tools/foxglove_fdset.py`).
const FOXGLOVE_FDSET: &[u8] = include_bytes!("../schemas/foxglove.fdset");

fn foxglove_pool() -> &'static DescriptorPool {
    static POOL: OnceLock<DescriptorPool> = OnceLock::new();
    POOL.get_or_init(|| {
        DescriptorPool::decode(FOXGLOVE_FDSET)
            .expect("the embedded foxglove descriptor set is valid")
    })
}

fn schema_name(kind: MessageKind) -> Option<&'static str> {
    Some(match kind {
        MessageKind::CompressedImage => schemas::FOXGLOVE_COMPRESSED_IMAGE,
        MessageKind::RawImage => schemas::FOXGLOVE_RAW_IMAGE,
        MessageKind::TipPose => schemas::FOXGLOVE_POSE_IN_FRAME,
        MessageKind::CameraModel => schemas::FOXGLOVE_CAMERA_CALIBRATION,
        MessageKind::JointState | MessageKind::Annotation => return None,
    })
}

fn writer_descriptor(kind: MessageKind) -> Result<MessageDescriptor, String> {
    let name =
        schema_name(kind).ok_or_else(|| format!("{kind:?} has no foxglove protobuf schema"))?;
    foxglove_pool()
        .get_message_by_name(name)
        .ok_or_else(|| format!("{name} missing from the embedded descriptor set"))
}

/// The serialized FileDescriptorSet for a kind's schema: its file and every dependency, dependencies
/// first (what Foxglove's writers store as schema data).
pub fn schema_data(kind: MessageKind) -> Result<Vec<u8>, String> {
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
    visit(writer_descriptor(kind)?.parent_file(), &mut files);
    Ok(prost_types::FileDescriptorSet { file: files }.encode_to_vec())
}

/// A decoder built from one channel's schema (`schema.data` is a FileDescriptorSet).
#[derive(Debug, Clone)]
pub struct ProtobufDecoder {
    kind: MessageKind,
    descriptor: MessageDescriptor,
}

impl ProtobufDecoder {
    pub fn from_schema(kind: MessageKind, name: &str, data: &[u8]) -> Result<Self, String> {
        // prost-reflect 0.16 panics (index out of bounds) on a file whose syntax it does not know,
        // instead of returning its UnknownSyntax error: check the syntaxes first.
        let set = prost_types::FileDescriptorSet::decode(data)
            .map_err(|e| format!("schema {name}: invalid FileDescriptorSet: {e}"))?;
        if let Some(file) = set
            .file
            .iter()
            .find(|f| !matches!(f.syntax.as_deref(), None | Some("proto2" | "proto3")))
        {
            return Err(format!(
                "schema {name}: invalid FileDescriptorSet: {}: unknown syntax {:?}",
                file.name(),
                file.syntax()
            ));
        }
        let pool = DescriptorPool::decode(data)
            .map_err(|e| format!("schema {name}: invalid FileDescriptorSet: {e}"))?;
        let descriptor = pool
            .get_message_by_name(name)
            .ok_or_else(|| format!("schema {name}: message not in its FileDescriptorSet"))?;
        Ok(ProtobufDecoder { kind, descriptor })
    }

    pub fn kind(&self) -> MessageKind {
        self.kind
    }

    pub fn decode(&self, data: &[u8]) -> Result<Message, String> {
        let m = DynamicMessage::decode(self.descriptor.clone(), data).map_err(|e| e.to_string())?;
        Ok(match self.kind {
            MessageKind::CompressedImage => Message::Image(ImageMsg {
                stamp_ns: stamp(&m),
                frame_id: string(&m, "frame_id"),
                payload: ImagePayload::Compressed {
                    format: string(&m, "format"),
                    data: bytes(&m, "data"),
                },
            }),
            MessageKind::RawImage => Message::Image(ImageMsg {
                stamp_ns: stamp(&m),
                frame_id: string(&m, "frame_id"),
                payload: ImagePayload::Raw {
                    width: uint(&m, "width"),
                    height: uint(&m, "height"),
                    encoding: string(&m, "encoding"),
                    step: uint(&m, "step"),
                    data: bytes(&m, "data"),
                },
            }),
            MessageKind::TipPose => {
                let pose = message(&m, "pose");
                let position = pose.as_ref().and_then(|p| message(p, "position"));
                let orientation = pose.as_ref().and_then(|p| message(p, "orientation"));
                let get = |msg: &Option<DynamicMessage>, field: &str, default: f64| {
                    msg.as_ref().map_or(default, |m| float(m, field))
                };
                Message::TipPose(TipPoseMsg {
                    stamp_ns: stamp(&m),
                    frame_id: string(&m, "frame_id"),
                    position_m: [
                        get(&position, "x", 0.0),
                        get(&position, "y", 0.0),
                        get(&position, "z", 0.0),
                    ],
                    orientation_xyzw: [
                        get(&orientation, "x", 0.0),
                        get(&orientation, "y", 0.0),
                        get(&orientation, "z", 0.0),
                        get(&orientation, "w", 1.0),
                    ],
                })
            }
            MessageKind::CameraModel => Message::CameraModel(CameraModelMsg {
                stamp_ns: stamp(&m),
                frame_id: string(&m, "frame_id"),
                width: uint(&m, "width"),
                height: uint(&m, "height"),
                distortion_model: string(&m, "distortion_model"),
                d: floats(&m, "D"),
                k: fixed(&m, "K")?,
                r: fixed(&m, "R")?,
                p: fixed(&m, "P")?,
            }),
            MessageKind::JointState | MessageKind::Annotation => {
                return Err(format!("{:?} has no protobuf decoder", self.kind));
            }
        })
    }
}

fn field(m: &DynamicMessage, name: &str) -> Option<Value> {
    m.descriptor()
        .get_field_by_name(name)
        .map(|f| m.get_field(&f).into_owned())
}

fn string(m: &DynamicMessage, name: &str) -> String {
    match field(m, name) {
        Some(Value::String(s)) => s,
        _ => String::new(),
    }
}

fn bytes(m: &DynamicMessage, name: &str) -> Vec<u8> {
    match field(m, name) {
        Some(Value::Bytes(b)) => b.to_vec(),
        _ => Vec::new(),
    }
}

fn uint(m: &DynamicMessage, name: &str) -> u32 {
    match field(m, name) {
        Some(Value::U32(v)) => v,
        Some(Value::I32(v)) => v.max(0) as u32,
        Some(Value::U64(v)) => v.min(u64::from(u32::MAX)) as u32,
        _ => 0,
    }
}

fn float(m: &DynamicMessage, name: &str) -> f64 {
    match field(m, name) {
        Some(Value::F64(v)) => v,
        Some(Value::F32(v)) => f64::from(v),
        _ => 0.0,
    }
}

fn floats(m: &DynamicMessage, name: &str) -> Vec<f64> {
    match field(m, name) {
        Some(Value::List(values)) => values
            .iter()
            .map(|v| v.as_f64().or(v.as_f32().map(f64::from)).unwrap_or(f64::NAN))
            .collect(),
        _ => Vec::new(),
    }
}

fn fixed<const N: usize>(m: &DynamicMessage, name: &str) -> Result<[f64; N], String> {
    let values = floats(m, name);
    values
        .try_into()
        .map_err(|v: Vec<f64>| format!("{name} has {} values, expected {N}", v.len()))
}

fn message(m: &DynamicMessage, name: &str) -> Option<DynamicMessage> {
    match field(m, name) {
        Some(Value::Message(inner)) => Some(inner),
        _ => None,
    }
}

fn stamp(m: &DynamicMessage) -> u64 {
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

/// Encodes a message with the embedded foxglove schemas.
pub fn encode(message: &Message) -> Result<Vec<u8>, String> {
    let kind = MessageKind::of(message);
    let descriptor = writer_descriptor(kind)?;
    let mut m = DynamicMessage::new(descriptor);
    let set = |m: &mut DynamicMessage, name: &str, value: Value| {
        m.try_set_field_by_name(name, value)
            .map_err(|e| format!("{name}: {e}"))
    };
    let timestamp = |ns: u64| -> Result<Value, String> {
        let desc = foxglove_pool()
            .get_message_by_name("google.protobuf.Timestamp")
            .ok_or("google.protobuf.Timestamp missing")?;
        let mut t = DynamicMessage::new(desc);
        let (sec, nsec) = sec_nsec_from_ns(ns);
        t.set_field_by_name("seconds", Value::I64(sec));
        t.set_field_by_name("nanos", Value::I32(nsec as i32));
        Ok(Value::Message(t))
    };
    let list = |values: &[f64]| Value::List(values.iter().map(|v| Value::F64(*v)).collect());
    match message {
        Message::Image(img) => {
            set(&mut m, "timestamp", timestamp(img.stamp_ns)?)?;
            set(&mut m, "frame_id", Value::String(img.frame_id.clone()))?;
            match &img.payload {
                ImagePayload::Compressed { format, data } => {
                    set(&mut m, "format", Value::String(format.clone()))?;
                    set(&mut m, "data", Value::Bytes(data.clone().into()))?;
                }
                ImagePayload::Raw {
                    width,
                    height,
                    encoding,
                    step,
                    data,
                } => {
                    set(&mut m, "width", Value::U32(*width))?;
                    set(&mut m, "height", Value::U32(*height))?;
                    set(&mut m, "encoding", Value::String(encoding.clone()))?;
                    set(&mut m, "step", Value::U32(*step))?;
                    set(&mut m, "data", Value::Bytes(data.clone().into()))?;
                }
            }
        }
        Message::TipPose(t) => {
            set(&mut m, "timestamp", timestamp(t.stamp_ns)?)?;
            set(&mut m, "frame_id", Value::String(t.frame_id.clone()))?;
            let pose_field = m
                .descriptor()
                .get_field_by_name("pose")
                .ok_or("PoseInFrame has no pose")?;
            let pose_desc = pose_field
                .kind()
                .as_message()
                .cloned()
                .ok_or("pose is no message")?;
            let mut pose = DynamicMessage::new(pose_desc.clone());
            let sub = |name: &str, names: &[&str], values: &[f64]| -> Result<Value, String> {
                let desc = pose_desc
                    .get_field_by_name(name)
                    .and_then(|f| f.kind().as_message().cloned())
                    .ok_or_else(|| format!("Pose has no message field {name}"))?;
                let mut v = DynamicMessage::new(desc);
                for (n, x) in names.iter().zip(values) {
                    v.try_set_field_by_name(n, Value::F64(*x))
                        .map_err(|e| e.to_string())?;
                }
                Ok(Value::Message(v))
            };
            set(
                &mut pose,
                "position",
                sub("position", &["x", "y", "z"], &t.position_m)?,
            )?;
            set(
                &mut pose,
                "orientation",
                sub("orientation", &["x", "y", "z", "w"], &t.orientation_xyzw)?,
            )?;
            set(&mut m, "pose", Value::Message(pose))?;
        }
        Message::CameraModel(c) => {
            set(&mut m, "timestamp", timestamp(c.stamp_ns)?)?;
            set(&mut m, "frame_id", Value::String(c.frame_id.clone()))?;
            set(&mut m, "width", Value::U32(c.width))?;
            set(&mut m, "height", Value::U32(c.height))?;
            set(
                &mut m,
                "distortion_model",
                Value::String(c.distortion_model.clone()),
            )?;
            set(&mut m, "D", list(&c.d))?;
            set(&mut m, "K", list(&c.k))?;
            set(&mut m, "R", list(&c.r))?;
            set(&mut m, "P", list(&c.p))?;
        }
        Message::JointState(_) | Message::Annotation(_) => {
            return Err(format!("{kind:?} has no foxglove protobuf schema"));
        }
    }
    Ok(m.encode_to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_unknown_syntax_is_an_error_not_a_panic() {
        let data = schema_data(MessageKind::TipPose).unwrap();
        let name = schemas::FOXGLOVE_POSE_IN_FRAME;
        assert!(ProtobufDecoder::from_schema(MessageKind::TipPose, name, &data).is_ok());
        let mut set = prost_types::FileDescriptorSet::decode(&data[..]).unwrap();
        set.file[0].syntax = Some("proto4".into());
        let err = ProtobufDecoder::from_schema(MessageKind::TipPose, name, &set.encode_to_vec())
            .unwrap_err();
        assert!(err.contains("unknown syntax \"proto4\""), "{err}");
    }
}
