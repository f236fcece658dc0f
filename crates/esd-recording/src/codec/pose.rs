//! Instrument tip poses in the camera frame: `geometry_msgs/PoseStamped` (ROS) and
//! `foxglove.PoseInFrame` (protobuf, JSON).

use prost_reflect::{DynamicMessage, Value};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::messages::{Message, TipPoseMsg};

use super::wire::MessageForm;
use super::wire::cdr::{self, CdrForm, Field};
use super::wire::json::{self as wj, JsonForm, Time};
use super::wire::protobuf::{self as pb, ProtobufForm};
use super::wire::ros::{Ros2Header, RosHeader, ros1_definition, ros2_definition};
use super::wire::ros1::{Ros1Form, Ros1Header};
use super::{DecodeError, EncodeError, MessageKind};

fn tip_pose(message: &Message) -> Option<&TipPoseMsg> {
    match message {
        Message::TipPose(t) => Some(t),
        _ => None,
    }
}

/// `geometry_msgs/Point`, foxglove's `Vector3`.
#[derive(Debug, Serialize, Deserialize)]
struct Point {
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
    position: Point,
    orientation: Quaternion,
}

impl Pose {
    fn of(t: &TipPoseMsg) -> Pose {
        let ([x, y, z], [qx, qy, qz, qw]) = (t.position_m, t.orientation_xyzw);
        Pose {
            position: Point { x, y, z },
            orientation: Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        }
    }

    fn into_message(self, stamp_ns: u64, frame_id: String) -> Message {
        let (p, q) = (self.position, self.orientation);
        Message::TipPose(TipPoseMsg {
            stamp_ns,
            frame_id,
            position_m: [p.x, p.y, p.z],
            orientation_xyzw: [q.x, q.y, q.z, q.w],
        })
    }
}

// ---------------------------------------------------------------------------------------------
// ROS: geometry_msgs/PoseStamped (ROS 2's Quaternion gives defaults, ROS 1's does not)

const POSE_STAMPED_MSG: &str = "std_msgs/Header header\ngeometry_msgs/Pose pose\n";
const POSE_MSG: &str =
    "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const POINT_MSG: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";

#[derive(Debug, Serialize, Deserialize)]
pub struct RosPoseStamped<H> {
    header: H,
    pose: Pose,
}

impl<H: RosHeader> MessageForm for RosPoseStamped<H> {
    const KIND: MessageKind = MessageKind::TipPose;

    fn into_message(self) -> Result<Message, DecodeError> {
        let (stamp_ns, frame_id) = self.header.into_parts();
        Ok(self.pose.into_message(stamp_ns, frame_id))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let t = tip_pose(message)?;
        Some(RosPoseStamped {
            header: H::new(t.stamp_ns, &t.frame_id),
            pose: Pose::of(t),
        })
    }
}

impl CdrForm for RosPoseStamped<Ros2Header> {
    const LENGTH_PREFIXES: &'static [Field] = &cdr::HEADER;

    fn definition() -> String {
        ros2_definition(
            POSE_STAMPED_MSG,
            &[
                POSE_MSG,
                POINT_MSG,
                "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
            ],
        )
    }
}

impl Ros1Form for RosPoseStamped<Ros1Header> {
    fn definition() -> String {
        ros1_definition(
            POSE_STAMPED_MSG,
            &[
                POSE_MSG,
                POINT_MSG,
                "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, JSON

#[derive(Debug, Serialize, Deserialize)]
pub struct JsonPoseInFrame {
    timestamp: Time,
    #[serde(default)]
    frame_id: String,
    pose: Pose,
}

impl MessageForm for JsonPoseInFrame {
    const KIND: MessageKind = MessageKind::TipPose;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(self.pose.into_message(self.timestamp.ns(), self.frame_id))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let t = tip_pose(message)?;
        Some(JsonPoseInFrame {
            timestamp: Time::from_ns(t.stamp_ns),
            frame_id: t.frame_id.clone(),
            pose: Pose::of(t),
        })
    }
}

impl JsonForm for JsonPoseInFrame {
    fn json_schema() -> String {
        let xyz = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
        let xyzw = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}});
        wj::object_schema(
            "foxglove.PoseInFrame",
            json!({"timestamp": wj::time_schema("nsec"), "frame_id": {"type": "string"},
                   "pose": {"type": "object", "properties": {"position": xyz, "orientation": xyzw}}}),
            &["timestamp", "frame_id", "pose"],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, protobuf

pub struct FoxglovePoseInFrame;

impl ProtobufForm for FoxglovePoseInFrame {
    const KIND: MessageKind = MessageKind::TipPose;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError> {
        let pose = pb::message(m, "pose");
        let part = |name| pose.as_ref().and_then(|p| pb::message(p, name));
        let (position, orientation) = (part("position"), part("orientation"));
        let get = |msg: &Option<DynamicMessage>, field: &str, default: f64| {
            msg.as_ref().map_or(default, |m| pb::float(m, field))
        };
        Ok(Message::TipPose(TipPoseMsg {
            stamp_ns: pb::stamp_ns(m),
            frame_id: pb::string(m, "frame_id"),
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
        }))
    }

    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError> {
        let t = tip_pose(message).ok_or_else(|| EncodeError::kind_mismatch(Self::KIND, message))?;
        let fill = |m: &mut DynamicMessage, names: [&'static str; 4], values: &[f64]| {
            names
                .into_iter()
                .zip(values)
                .try_for_each(|(name, v)| pb::set(m, name, Value::F64(*v)))
        };
        pb::set_stamp(m, t.stamp_ns)?;
        pb::set(m, "frame_id", Value::String(t.frame_id.clone()))?;
        pb::set_message(m, "pose", |pose| {
            pb::set_message(pose, "position", |p| {
                fill(p, ["x", "y", "z", "w"], &t.position_m)
            })?;
            pb::set_message(pose, "orientation", |q| {
                fill(q, ["x", "y", "z", "w"], &t.orientation_xyzw)
            })
        })
    }
}
