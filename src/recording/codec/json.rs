//! JSON messages (foxglove JSON schemas, ROS-shaped joint states, annotations) and their jsonschemas.

use base64::engine::general_purpose::STANDARD as BASE64;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::annotation::DissectionAnnotation;
use crate::recording::messages::{
    CameraModelMsg, ImageMsg, ImagePayload, JointStateMsg, Message, TipPoseMsg,
};

use super::{MessageKind, ns_from_sec_nsec, sec_nsec_from_ns};

/// `{sec, nsec}` as foxglove's JSON schemas write time (`nanosec` accepted too, as ROS names it).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Time {
    sec: i64,
    #[serde(alias = "nanosec")]
    nsec: u32,
}

impl Time {
    fn from_ns(ns: u64) -> Self {
        let (sec, nsec) = sec_nsec_from_ns(ns);
        Time { sec, nsec }
    }
    fn ns(self) -> u64 {
        ns_from_sec_nsec(self.sec, self.nsec)
    }
}

mod base64_bytes {
    use super::BASE64;
    use base64::Engine as _;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&BASE64.encode(bytes))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        BASE64
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct CompressedImage {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    #[serde(with = "base64_bytes")]
    data: Vec<u8>,
    format: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct RawImage {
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

#[derive(Debug, Serialize, Deserialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Serialize, Deserialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Debug, Serialize, Deserialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Debug, Serialize, Deserialize)]
struct PoseInFrame {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    pose: Pose,
}

#[derive(Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
struct CameraCalibration {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    width: u32,
    height: u32,
    distortion_model: String,
    D: Vec<f64>,
    K: [f64; 9],
    R: [f64; 9],
    P: [f64; 12],
}

/// `{sec, nanosec}` as ROS names it, for the ROS-shaped joint states.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct RosTime {
    sec: i64,
    #[serde(alias = "nsec")]
    nanosec: u32,
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    stamp: RosTime,
    #[serde(default)]
    frame_id: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    #[serde(default)]
    position: Vec<f64>,
    #[serde(default)]
    velocity: Vec<f64>,
    #[serde(default)]
    effort: Vec<f64>,
}

fn to_json<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    serde_json::to_vec(value).map_err(|e| e.to_string())
}

fn from_json<'de, T: Deserialize<'de>>(data: &'de [u8]) -> Result<T, String> {
    serde_json::from_slice(data).map_err(|e| e.to_string())
}

/// Encodes a message as JSON.
pub fn encode(message: &Message) -> Result<Vec<u8>, String> {
    match message {
        Message::Image(ImageMsg {
            stamp_ns,
            frame_id,
            payload,
        }) => match payload {
            ImagePayload::Compressed { format, data } => to_json(&CompressedImage {
                timestamp: Time::from_ns(*stamp_ns),
                frame_id: frame_id.clone(),
                data: data.clone(),
                format: format.clone(),
            }),
            ImagePayload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            } => to_json(&RawImage {
                timestamp: Time::from_ns(*stamp_ns),
                frame_id: frame_id.clone(),
                width: *width,
                height: *height,
                encoding: encoding.clone(),
                step: *step,
                data: data.clone(),
            }),
        },
        Message::JointState(j) => to_json(&JointState {
            header: Header {
                stamp: {
                    let (sec, nanosec) = sec_nsec_from_ns(j.stamp_ns);
                    RosTime { sec, nanosec }
                },
                frame_id: j.frame_id.clone(),
            },
            name: j.name.clone(),
            position: j.position.clone(),
            velocity: j.velocity.clone(),
            effort: j.effort.clone(),
        }),
        Message::TipPose(t) => to_json(&PoseInFrame {
            timestamp: Time::from_ns(t.stamp_ns),
            frame_id: t.frame_id.clone(),
            pose: Pose {
                position: Vector3 {
                    x: t.position_m[0],
                    y: t.position_m[1],
                    z: t.position_m[2],
                },
                orientation: Quaternion {
                    x: t.orientation_xyzw[0],
                    y: t.orientation_xyzw[1],
                    z: t.orientation_xyzw[2],
                    w: t.orientation_xyzw[3],
                },
            },
        }),
        Message::CameraModel(c) => to_json(&CameraCalibration {
            timestamp: Time::from_ns(c.stamp_ns),
            frame_id: c.frame_id.clone(),
            width: c.width,
            height: c.height,
            distortion_model: c.distortion_model.clone(),
            D: c.d.clone(),
            K: c.k,
            R: c.r,
            P: c.p,
        }),
        Message::Annotation(a) => to_json(a),
    }
}

/// Decodes a JSON payload of the given kind.
pub fn decode(kind: MessageKind, data: &[u8]) -> Result<Message, String> {
    Ok(match kind {
        MessageKind::CompressedImage => {
            let m: CompressedImage = from_json(data)?;
            Message::Image(ImageMsg {
                stamp_ns: m.timestamp.ns(),
                frame_id: m.frame_id,
                payload: ImagePayload::Compressed {
                    format: m.format,
                    data: m.data,
                },
            })
        }
        MessageKind::RawImage => {
            let m: RawImage = from_json(data)?;
            Message::Image(ImageMsg {
                stamp_ns: m.timestamp.ns(),
                frame_id: m.frame_id,
                payload: ImagePayload::Raw {
                    width: m.width,
                    height: m.height,
                    encoding: m.encoding,
                    step: m.step,
                    data: m.data,
                },
            })
        }
        MessageKind::JointState => {
            let m: JointState = from_json(data)?;
            Message::JointState(JointStateMsg {
                stamp_ns: ns_from_sec_nsec(m.header.stamp.sec, m.header.stamp.nanosec),
                frame_id: m.header.frame_id,
                name: m.name,
                position: m.position,
                velocity: m.velocity,
                effort: m.effort,
            })
        }
        MessageKind::TipPose => {
            let m: PoseInFrame = from_json(data)?;
            let (p, q) = (m.pose.position, m.pose.orientation);
            Message::TipPose(TipPoseMsg {
                stamp_ns: m.timestamp.ns(),
                frame_id: m.frame_id,
                position_m: [p.x, p.y, p.z],
                orientation_xyzw: [q.x, q.y, q.z, q.w],
            })
        }
        MessageKind::CameraModel => {
            let m: CameraCalibration = from_json(data)?;
            Message::CameraModel(CameraModelMsg {
                stamp_ns: m.timestamp.ns(),
                frame_id: m.frame_id,
                width: m.width,
                height: m.height,
                distortion_model: m.distortion_model,
                d: m.D,
                k: m.K,
                r: m.R,
                p: m.P,
            })
        }
        MessageKind::Annotation => {
            let a: DissectionAnnotation = from_json(data)?;
            Message::Annotation(a)
        }
    })
}

fn time_schema(nanos_name: &str) -> Value {
    json!({
        "type": "object",
        "properties": {"sec": {"type": "integer", "minimum": 0}, nanos_name: {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
        "required": ["sec", nanos_name]
    })
}

fn number_array(len: Option<usize>) -> Value {
    match len {
        Some(n) => {
            json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
        }
        None => json!({"type": "array", "items": {"type": "number"}}),
    }
}

fn points_list(min_points: usize) -> Value {
    json!({
        "type": "array",
        "items": {
            "type": "array",
            "minItems": min_points,
            "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
        }
    })
}

/// The jsonschema of a kind (for a JSON channel; `foxglove.*` follow Foxglove's published schemas).
pub fn schema_text(kind: MessageKind) -> String {
    let object = |title: &str, properties: Value, required: &[&str]| {
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": title,
            "type": "object",
            "properties": properties,
            "required": required
        })
    };
    let time = time_schema("nsec");
    let bytes = json!({"type": "string", "contentEncoding": "base64"});
    let schema = match kind {
        MessageKind::CompressedImage => object(
            "foxglove.CompressedImage",
            json!({"timestamp": time, "frame_id": {"type": "string"}, "data": bytes, "format": {"type": "string"}}),
            &["timestamp", "data", "format"],
        ),
        MessageKind::RawImage => object(
            "foxglove.RawImage",
            json!({"timestamp": time, "frame_id": {"type": "string"}, "width": {"type": "integer"},
                   "height": {"type": "integer"}, "encoding": {"type": "string"}, "step": {"type": "integer"}, "data": bytes}),
            &["timestamp", "width", "height", "encoding", "step", "data"],
        ),
        MessageKind::TipPose => {
            let xyz = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
            let xyzw = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}});
            object(
                "foxglove.PoseInFrame",
                json!({"timestamp": time, "frame_id": {"type": "string"},
                       "pose": {"type": "object", "properties": {"position": xyz, "orientation": xyzw}}}),
                &["timestamp", "frame_id", "pose"],
            )
        }
        MessageKind::CameraModel => object(
            "foxglove.CameraCalibration",
            json!({"timestamp": time, "frame_id": {"type": "string"}, "width": {"type": "integer"},
                   "height": {"type": "integer"}, "distortion_model": {"type": "string"}, "D": number_array(None),
                   "K": number_array(Some(9)), "R": number_array(Some(9)), "P": number_array(Some(12))}),
            &["timestamp", "width", "height", "K"],
        ),
        MessageKind::JointState => {
            let header = json!({"type": "object", "properties": {"stamp": time_schema("nanosec"), "frame_id": {"type": "string"}}});
            object(
                "sensor_msgs/msg/JointState",
                json!({"header": header, "name": {"type": "array", "items": {"type": "string"}},
                       "position": number_array(None), "velocity": number_array(None), "effort": number_array(None)}),
                &["header", "name", "position"],
            )
        }
        MessageKind::Annotation => object(
            "esd.DissectionAnnotation",
            json!({
                "image_timestamp_ns": {"type": "integer", "minimum": 0, "description": "log time of the annotated image message"},
                "image_width": {"type": "integer", "minimum": 1},
                "image_height": {"type": "integer", "minimum": 1},
                "trajectories": points_list(2),
                "safety_margins": points_list(3),
                "clip": {"type": "string"}
            }),
            &[
                "image_timestamp_ns",
                "image_width",
                "image_height",
                "trajectories",
                "safety_margins",
            ],
        ),
    };
    serde_json::to_string_pretty(&schema).expect("a json! value serialises")
}
