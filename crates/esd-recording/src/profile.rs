//! The recording profile: the roles a channel can play, their default topics and schema names.

use serde::Serialize;

/// Message encoding of a whole synthetic recording (real recordings may mix them per channel).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantArray,
    strum::EnumMessage,
    strum::EnumProperty,
)]
#[strum(serialize_all = "lowercase")]
#[serde(rename_all = "lowercase")]
pub enum WireEncoding {
    /// Foxglove protobuf schemas with their FileDescriptorSet (joint states and annotations as JSON).
    Protobuf,
    /// ROS 2 CDR with `ros2msg` schema text, per the rosbag2 MCAP profile (annotations as JSON).
    Ros2,
    /// ROS 1 with `ros1msg` definitions, as `mcap convert` writes a rosbag (annotations as JSON).
    Ros1,
    /// JSON with `jsonschema` schemas.
    Json,
}

/// What a channel carries for the replay (`Role::VARIANTS` in this order; named in snake_case,
/// `"joints_left"`, as in `--topics` and the reports).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    strum::VariantArray,
    strum::IntoStaticStr,
    strum::EnumString,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Role {
    Image,
    JointsLeft,
    JointsRight,
    TipLeft,
    TipRight,
    CameraInfo,
    Annotation,
    GtConfidence,
}

impl Role {
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// The topics this role is found on when no `--topics` override names one.
    pub fn default_topics(self) -> &'static [&'static str] {
        match self {
            Role::Image => &[
                topics::IMAGE_COMPRESSED,
                topics::IMAGE_VIDEO,
                topics::IMAGE_RAW,
            ],
            Role::JointsLeft => &[topics::JOINTS_LEFT],
            Role::JointsRight => &[topics::JOINTS_RIGHT],
            Role::TipLeft => &[topics::TIP_LEFT],
            Role::TipRight => &[topics::TIP_RIGHT],
            Role::CameraInfo => &[topics::CAMERA_INFO],
            Role::Annotation => &[topics::ANNOTATION],
            Role::GtConfidence => &[topics::GT_CONFIDENCE],
        }
    }
}

/// Default topic names.
pub mod topics {
    pub const IMAGE_COMPRESSED: &str = "/endoscope/image/compressed";
    pub const IMAGE_RAW: &str = "/endoscope/image";
    pub const IMAGE_VIDEO: &str = "/endoscope/video";
    pub const JOINTS_LEFT: &str = "/robot/left/joint_states";
    pub const JOINTS_RIGHT: &str = "/robot/right/joint_states";
    pub const TIP_LEFT: &str = "/robot/left/tip";
    pub const TIP_RIGHT: &str = "/robot/right/tip";
    pub const CAMERA_INFO: &str = "/endoscope/camera_info";
    pub const ANNOTATION: &str = "/annotations/dissection";
    pub const GT_CONFIDENCE: &str = "/annotations/confidence";
}

/// Schema names of the profile.
pub mod schemas {
    pub const FOXGLOVE_COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
    pub const FOXGLOVE_RAW_IMAGE: &str = "foxglove.RawImage";
    pub const FOXGLOVE_COMPRESSED_VIDEO: &str = "foxglove.CompressedVideo";
    /// The ROS 2 form of `foxglove.CompressedVideo` (package `foxglove_msgs`).
    pub const ROS_COMPRESSED_VIDEO: &str = "foxglove_msgs/msg/CompressedVideo";
    pub const FOXGLOVE_POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
    pub const FOXGLOVE_CAMERA_CALIBRATION: &str = "foxglove.CameraCalibration";
    pub const ROS_COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
    pub const ROS_IMAGE: &str = "sensor_msgs/msg/Image";
    pub const ROS_JOINT_STATE: &str = "sensor_msgs/msg/JointState";
    pub const ROS_POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
    pub const ROS_CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
    pub const ROS1_COMPRESSED_IMAGE: &str = "sensor_msgs/CompressedImage";
    pub const ROS1_IMAGE: &str = "sensor_msgs/Image";
    pub const ROS1_JOINT_STATE: &str = "sensor_msgs/JointState";
    pub const ROS1_POSE_STAMPED: &str = "geometry_msgs/PoseStamped";
    pub const ROS1_CAMERA_INFO: &str = "sensor_msgs/CameraInfo";
    pub const DISSECTION_ANNOTATION: &str = esd_core::annotation::SCHEMA_NAME;
}
