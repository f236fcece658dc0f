//! What the ROS forms share: `std_msgs/Header` and the message-definition texts with their
//! dependencies, concatenated as the recorders store them.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::{ns_from_sec_nsec, sec_nsec_from_ns};

/// A ROS `std_msgs/Header`; the ROS forms of the message kinds are generic over it.
pub trait RosHeader: Serialize + DeserializeOwned {
    fn new(stamp_ns: u64, frame_id: &str) -> Self;
    /// (stamp in nanoseconds, frame_id).
    fn into_parts(self) -> (u64, String);
}

/// `builtin_interfaces/Time` (ROS 2).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Ros2Time {
    sec: i32,
    nanosec: u32,
}

/// ROS 2 `std_msgs/Header`: stamp, frame_id.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Ros2Header {
    stamp: Ros2Time,
    frame_id: String,
}

impl RosHeader for Ros2Header {
    fn new(stamp_ns: u64, frame_id: &str) -> Self {
        let (sec, nanosec) = sec_nsec_from_ns(stamp_ns);
        Ros2Header {
            stamp: Ros2Time {
                sec: sec as i32,
                nanosec,
            },
            frame_id: frame_id.to_owned(),
        }
    }
    fn into_parts(self) -> (u64, String) {
        let stamp_ns = ns_from_sec_nsec(i64::from(self.stamp.sec), self.stamp.nanosec);
        (stamp_ns, self.frame_id)
    }
}

/// The line between a definition and each of its dependencies.
const SEPARATOR: &str =
    "================================================================================\n";

const ROS2_HEADER_MSG: &str =
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const ROS2_TIME_MSG: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

fn concatenate(body: &str, deps: &[&str]) -> String {
    let mut text = body.to_owned();
    for dep in deps {
        text.push_str(SEPARATOR);
        text.push_str(dep);
    }
    text
}

const ROS1_HEADER_MSG: &str = "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";

/// A `ros1msg` definition of a type with a header: its text, then `std_msgs/Header` and `extra`,
/// as rosbag stores a connection's full definition.
pub fn ros1_definition(body: &str, extra: &[&str]) -> String {
    let deps: Vec<&str> = [ROS1_HEADER_MSG]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
    concatenate(body, &deps)
}

/// A `ros2msg` definition of a type with a header: its text, then the header's dependencies and
/// `extra` (each `MSG: pkg/Type` and its text), as rosbag2 writes them.
pub fn ros2_definition(body: &str, extra: &[&str]) -> String {
    let deps: Vec<&str> = [ROS2_HEADER_MSG, ROS2_TIME_MSG]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
    concatenate(body, &deps)
}

/// A `ros2msg` definition of a type that carries its own `builtin_interfaces/Time` (no header, as
/// `foxglove_msgs` types do): its text, then the Time definition.
pub fn ros2_timestamped_definition(body: &str) -> String {
    concatenate(body, &[ROS2_TIME_MSG])
}
