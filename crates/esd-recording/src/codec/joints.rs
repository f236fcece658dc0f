//! Arm joint states: `sensor_msgs/JointState` (ROS, and the same fields as JSON with a JSON
//! header; there is no foxglove schema for them).

use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::messages::{JointStateMsg, Message};

use super::wire::MessageForm;
use super::wire::cdr::{self, CdrForm, Field};
use super::wire::json::{self as wj, JsonForm, RosJsonHeader};
use super::wire::ros::{Ros2Header, RosHeader, ros1_definition, ros2_definition};
use super::wire::ros1::{Ros1Form, Ros1Header};
use super::{DecodeError, MessageKind};

fn joint_state(message: &Message) -> Option<&JointStateMsg> {
    match message {
        Message::JointState(j) => Some(j),
        _ => None,
    }
}

/// The binary wires always carry every field; JSON may leave out the arrays.
/// The same text in ROS 1 and ROS 2.
const JOINT_STATE_MSG: &str = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";

#[derive(Debug, Serialize, Deserialize)]
pub struct RosJointState<H> {
    header: H,
    name: Vec<String>,
    #[serde(default)]
    position: Vec<f64>,
    #[serde(default)]
    velocity: Vec<f64>,
    #[serde(default)]
    effort: Vec<f64>,
}

impl<H: RosHeader> MessageForm for RosJointState<H> {
    const KIND: MessageKind = MessageKind::JointState;

    fn into_message(self) -> Result<Message, DecodeError> {
        let (stamp_ns, frame_id) = self.header.into_parts();
        Ok(Message::JointState(JointStateMsg {
            stamp_ns,
            frame_id,
            name: self.name,
            position: self.position,
            velocity: self.velocity,
            effort: self.effort,
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let j = joint_state(message)?;
        Some(RosJointState {
            header: H::new(j.stamp_ns, &j.frame_id),
            name: j.name.clone(),
            position: j.position.clone(),
            velocity: j.velocity.clone(),
            effort: j.effort.clone(),
        })
    }
}

impl CdrForm for RosJointState<Ros2Header> {
    const LENGTH_PREFIXES: &'static [Field] = &[
        cdr::HEADER[0],
        cdr::HEADER[1],
        cdr::HEADER[2],
        Field::Strings,
    ];

    fn definition() -> String {
        ros2_definition(JOINT_STATE_MSG, &[])
    }
}

impl Ros1Form for RosJointState<Ros1Header> {
    fn definition() -> String {
        ros1_definition(JOINT_STATE_MSG, &[])
    }
}

/// `sensor_msgs/msg/JointState` as JSON: the ROS fields with a JSON header.
impl JsonForm for RosJointState<RosJsonHeader> {
    fn json_schema() -> String {
        let header = json!({"type": "object", "properties": {"stamp": wj::time_schema("nanosec"), "frame_id": {"type": "string"}}});
        let numbers = wj::number_array(None);
        wj::object_schema(
            "sensor_msgs/msg/JointState",
            json!({"header": header, "name": {"type": "array", "items": {"type": "string"}},
                   "position": numbers, "velocity": numbers, "effort": numbers}),
            &["header", "name", "position"],
        )
    }
}
