//! Camera models: `sensor_msgs/CameraInfo` (ROS) and `foxglove.CameraCalibration` (protobuf, JSON).

use prost_reflect::{DynamicMessage, Value};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::messages::{CameraModelMsg, Message};

use super::wire::MessageForm;
use super::wire::cdr::{self, CdrForm, Field};
use super::wire::json::{self as wj, JsonForm, Time};
use super::wire::protobuf::{self as pb, ProtobufForm};
use super::wire::ros::{Ros2Header, RosHeader, ros1_definition, ros2_definition};
use super::wire::ros1::{Ros1Form, Ros1Header};
use super::{DecodeError, EncodeError, MessageKind};

fn camera_model(message: &Message) -> Option<&CameraModelMsg> {
    match message {
        Message::CameraModel(c) => Some(c),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------------
// ROS: sensor_msgs/CameraInfo

const ROI_MSG: &str = "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

#[derive(Debug, Default, Serialize, Deserialize)]
struct RegionOfInterest {
    x_offset: u32,
    y_offset: u32,
    height: u32,
    width: u32,
    do_rectify: bool,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct RosCameraInfo<H> {
    header: H,
    height: u32,
    width: u32,
    distortion_model: String,
    d: Vec<f64>,
    k: [f64; 9],
    r: [f64; 9],
    p: [f64; 12],
    binning_x: u32,
    binning_y: u32,
    roi: RegionOfInterest,
}

impl<H: RosHeader> MessageForm for RosCameraInfo<H> {
    const KIND: MessageKind = MessageKind::CameraModel;

    fn into_message(self) -> Result<Message, DecodeError> {
        let (stamp_ns, frame_id) = self.header.into_parts();
        Ok(Message::CameraModel(CameraModelMsg {
            stamp_ns,
            frame_id,
            width: self.width,
            height: self.height,
            distortion_model: self.distortion_model,
            d: self.d,
            k: self.k,
            r: self.r,
            p: self.p,
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let c = camera_model(message)?;
        Some(RosCameraInfo {
            header: H::new(c.stamp_ns, &c.frame_id),
            height: c.height,
            width: c.width,
            distortion_model: c.distortion_model.clone(),
            d: c.d.clone(),
            k: c.k,
            r: c.r,
            p: c.p,
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        })
    }
}

impl CdrForm for RosCameraInfo<Ros2Header> {
    const LENGTH_PREFIXES: &'static [Field] = &[
        cdr::HEADER[0],
        cdr::HEADER[1],
        cdr::HEADER[2],
        Field::U32,
        Field::U32,
        Field::Bytes,
    ];

    fn definition() -> String {
        ros2_definition(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
            &[ROI_MSG],
        )
    }
}

/// ROS 1 names the matrices `D K R P`; the layout is ROS 2's.
impl Ros1Form for RosCameraInfo<Ros1Header> {
    fn definition() -> String {
        ros1_definition(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] D\nfloat64[9] K\nfloat64[9] R\nfloat64[12] P\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
            &[ROI_MSG],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, JSON

#[derive(Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct JsonCameraCalibration {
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

impl MessageForm for JsonCameraCalibration {
    const KIND: MessageKind = MessageKind::CameraModel;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(Message::CameraModel(CameraModelMsg {
            stamp_ns: self.timestamp.ns(),
            frame_id: self.frame_id,
            width: self.width,
            height: self.height,
            distortion_model: self.distortion_model,
            d: self.D,
            k: self.K,
            r: self.R,
            p: self.P,
        }))
    }

    fn from_message(message: &Message) -> Option<Self> {
        let c = camera_model(message)?;
        Some(JsonCameraCalibration {
            timestamp: Time::from_ns(c.stamp_ns),
            frame_id: c.frame_id.clone(),
            width: c.width,
            height: c.height,
            distortion_model: c.distortion_model.clone(),
            D: c.d.clone(),
            K: c.k,
            R: c.r,
            P: c.p,
        })
    }
}

impl JsonForm for JsonCameraCalibration {
    fn json_schema() -> String {
        wj::object_schema(
            "foxglove.CameraCalibration",
            json!({"timestamp": wj::time_schema("nsec"), "frame_id": {"type": "string"},
                   "width": {"type": "integer"}, "height": {"type": "integer"},
                   "distortion_model": {"type": "string"}, "D": wj::number_array(None),
                   "K": wj::number_array(Some(9)), "R": wj::number_array(Some(9)),
                   "P": wj::number_array(Some(12))}),
            &["timestamp", "width", "height", "K"],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// foxglove, protobuf

pub struct FoxgloveCameraCalibration;

impl ProtobufForm for FoxgloveCameraCalibration {
    const KIND: MessageKind = MessageKind::CameraModel;

    fn read(m: &DynamicMessage) -> Result<Message, DecodeError> {
        Ok(Message::CameraModel(CameraModelMsg {
            stamp_ns: pb::stamp_ns(m),
            frame_id: pb::string(m, "frame_id"),
            width: pb::uint(m, "width"),
            height: pb::uint(m, "height"),
            distortion_model: pb::string(m, "distortion_model"),
            d: pb::floats(m, "D"),
            k: pb::fixed(m, "K")?,
            r: pb::fixed(m, "R")?,
            p: pb::fixed(m, "P")?,
        }))
    }

    fn write(message: &Message, m: &mut DynamicMessage) -> Result<(), EncodeError> {
        let c =
            camera_model(message).ok_or_else(|| EncodeError::kind_mismatch(Self::KIND, message))?;
        pb::set_stamp(m, c.stamp_ns)?;
        pb::set(m, "frame_id", Value::String(c.frame_id.clone()))?;
        pb::set(m, "width", Value::U32(c.width))?;
        pb::set(m, "height", Value::U32(c.height))?;
        pb::set(
            m,
            "distortion_model",
            Value::String(c.distortion_model.clone()),
        )?;
        pb::set(m, "D", pb::float_list(&c.d))?;
        pb::set(m, "K", pb::float_list(&c.k))?;
        pb::set(m, "R", pb::float_list(&c.r))?;
        pb::set(m, "P", pb::float_list(&c.p))
    }
}
