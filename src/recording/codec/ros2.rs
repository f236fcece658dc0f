//! ROS 2 CDR messages (rosbag2 MCAP profile): serde structs, their `ros2msg` schema text, conversion.

use serde::{Deserialize, Serialize};

use crate::recording::messages::{
    CameraModelMsg, ImageMsg, ImagePayload, JointStateMsg, Message, TipPoseMsg,
};

use super::{MessageKind, ns_from_sec_nsec, sec_nsec_from_ns};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

impl Header {
    fn new(stamp_ns: u64, frame_id: &str) -> Self {
        let (sec, nanosec) = sec_nsec_from_ns(stamp_ns);
        Header {
            stamp: Time {
                sec: sec as i32,
                nanosec,
            },
            frame_id: frame_id.to_owned(),
        }
    }
    fn stamp_ns(&self) -> u64 {
        ns_from_sec_nsec(i64::from(self.stamp.sec), self.stamp.nanosec)
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct CompressedImage {
    header: Header,
    format: String,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

#[derive(Debug, Serialize, Deserialize)]
struct Image {
    header: Header,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

#[derive(Debug, Serialize, Deserialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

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

#[derive(Debug, Serialize, Deserialize)]
struct PoseStamped {
    header: Header,
    pose: Pose,
}

#[derive(Debug, Serialize, Deserialize)]
struct RegionOfInterest {
    x_offset: u32,
    y_offset: u32,
    height: u32,
    width: u32,
    do_rectify: bool,
}

#[derive(Debug, Serialize, Deserialize)]
struct CameraInfo {
    header: Header,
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

const SEPARATOR: &str =
    "================================================================================\n";

const HEADER_MSG: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_MSG: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

fn with_header(body: &str, extra: &[&str]) -> String {
    let mut text = body.to_owned();
    for dep in [HEADER_MSG, TIME_MSG].iter().chain(extra) {
        text.push_str(SEPARATOR);
        text.push_str(dep);
    }
    text
}

/// The `ros2msg` schema text of a kind, with its dependencies as rosbag2 writes them.
pub fn schema_text(kind: MessageKind) -> String {
    match kind {
        MessageKind::CompressedImage => {
            with_header("std_msgs/Header header\nstring format\nuint8[] data\n", &[])
        }
        MessageKind::RawImage => with_header(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
            &[],
        ),
        MessageKind::JointState => with_header(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
            &[],
        ),
        MessageKind::TipPose => with_header(
            "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
            &[
                "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
                "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n",
                "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
            ],
        ),
        MessageKind::CameraModel => with_header(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
            &[
                "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
            ],
        ),
        MessageKind::Annotation => String::new(),
    }
}

fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    cdr::serialize::<_, _, cdr::CdrLe>(value, cdr::Infinite).map_err(|e| e.to_string())
}

fn from_cdr<'de, T: Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
    cdr::deserialize::<T>(data).map_err(|e| e.to_string())
}

/// A field of a CDR message, as far as finding its length prefixes goes.
#[derive(Debug, Clone, Copy)]
enum Field {
    U8,
    U32,
    /// `string` or `uint8[]`: a u32 length, then that many bytes.
    Bytes,
    /// `string[]`: a u32 count, then that many strings.
    Strings,
}

/// A kind's fields up to its last `string` / `uint8[]` (what follows holds none).
fn length_prefixed_fields(kind: MessageKind) -> &'static [Field] {
    use Field::*;
    // Each starts with std_msgs/Header: stamp.sec, stamp.nanosec, frame_id.
    match kind {
        MessageKind::CompressedImage => &[U32, U32, Bytes, Bytes, Bytes],
        MessageKind::RawImage => &[U32, U32, Bytes, U32, U32, Bytes, U8, U32, Bytes],
        MessageKind::JointState => &[U32, U32, Bytes, Strings],
        MessageKind::TipPose => &[U32, U32, Bytes],
        MessageKind::CameraModel => &[U32, U32, Bytes, U32, U32, Bytes],
        MessageKind::Annotation => &[],
    }
}

/// Walks a CDR body (after the encapsulation header) through its length prefixes.
struct Lengths<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl Lengths<'_> {
    /// Skips `size` bytes aligned to `align` (CDR aligns to the start of the body); `None` at the end.
    fn skip(&mut self, align: usize, size: usize) -> Option<usize> {
        let at = self.pos.next_multiple_of(align);
        self.pos = at.checked_add(size).filter(|end| *end <= self.body.len())?;
        Some(at)
    }

    fn u32(&mut self) -> Option<u32> {
        let at = self.skip(4, 4)?;
        let b: [u8; 4] = self.body[at..at + 4].try_into().ok()?;
        Some(if self.little_endian {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// A length and its bytes: false at the end of the body, an error if they do not fit in it.
    fn bytes(&mut self) -> Result<bool, String> {
        let Some(len) = self.u32() else {
            return Ok(false);
        };
        let left = self.body.len() - self.pos;
        if len as usize > left {
            return Err(format!(
                "a length of {len} bytes at offset {} of a {}-byte message",
                self.pos,
                self.body.len() + 4
            ));
        }
        self.pos += len as usize;
        Ok(true)
    }
}

/// Rejects a message with a `string` or `uint8[]` longer than the message itself: the cdr crate
/// allocates (and zeroes) a buffer of the declared length, up to 4 GiB, before it reads the bytes.
/// Everything else that is wrong is left for cdr to report.
fn check_lengths(kind: MessageKind, data: &[u8]) -> Result<(), String> {
    let little_endian = match data.get(1) {
        Some(0 | 2) => false,
        Some(1 | 3) => true,
        _ => return Ok(()),
    };
    let Some(body) = data.get(4..) else {
        return Ok(());
    };
    let mut walk = Lengths {
        body,
        pos: 0,
        little_endian,
    };
    for field in length_prefixed_fields(kind) {
        let more = match field {
            Field::U8 => walk.skip(1, 1).is_some(),
            Field::U32 => walk.skip(4, 4).is_some(),
            Field::Bytes => walk.bytes()?,
            Field::Strings => match walk.u32() {
                Some(count) => {
                    let mut more = true;
                    // Each string takes at least 4 bytes: this ends with the body.
                    for _ in 0..count {
                        more = walk.bytes()?;
                        if !more {
                            break;
                        }
                    }
                    more
                }
                None => false,
            },
        };
        if !more {
            break;
        }
    }
    Ok(())
}

/// Encodes a message as CDR (little-endian, with the 4-byte encapsulation header).
pub fn encode(message: &Message) -> Result<Vec<u8>, String> {
    match message {
        Message::Image(ImageMsg {
            stamp_ns,
            frame_id,
            payload,
        }) => match payload {
            ImagePayload::Compressed { format, data } => to_cdr(&CompressedImage {
                header: Header::new(*stamp_ns, frame_id),
                format: format.clone(),
                data: data.clone(),
            }),
            ImagePayload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            } => to_cdr(&Image {
                header: Header::new(*stamp_ns, frame_id),
                height: *height,
                width: *width,
                encoding: encoding.clone(),
                is_bigendian: 0,
                step: *step,
                data: data.clone(),
            }),
        },
        Message::JointState(j) => to_cdr(&JointState {
            header: Header::new(j.stamp_ns, &j.frame_id),
            name: j.name.clone(),
            position: j.position.clone(),
            velocity: j.velocity.clone(),
            effort: j.effort.clone(),
        }),
        Message::TipPose(t) => to_cdr(&PoseStamped {
            header: Header::new(t.stamp_ns, &t.frame_id),
            pose: Pose {
                position: Point {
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
        Message::CameraModel(c) => to_cdr(&CameraInfo {
            header: Header::new(c.stamp_ns, &c.frame_id),
            height: c.height,
            width: c.width,
            distortion_model: c.distortion_model.clone(),
            d: c.d.clone(),
            k: c.k,
            r: c.r,
            p: c.p,
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest {
                x_offset: 0,
                y_offset: 0,
                height: 0,
                width: 0,
                do_rectify: false,
            },
        }),
        Message::Annotation(_) => Err("annotations are JSON, not CDR".into()),
    }
}

/// Decodes a CDR payload of the given kind.
pub fn decode(kind: MessageKind, data: &[u8]) -> Result<Message, String> {
    check_lengths(kind, data)?;
    Ok(match kind {
        MessageKind::CompressedImage => {
            let m: CompressedImage = from_cdr(data)?;
            Message::Image(ImageMsg {
                stamp_ns: m.header.stamp_ns(),
                frame_id: m.header.frame_id,
                payload: ImagePayload::Compressed {
                    format: m.format,
                    data: m.data,
                },
            })
        }
        MessageKind::RawImage => {
            let m: Image = from_cdr(data)?;
            if m.is_bigendian != 0 && m.encoding.contains("16") {
                return Err("big-endian 16-bit images are not supported".into());
            }
            Message::Image(ImageMsg {
                stamp_ns: m.header.stamp_ns(),
                frame_id: m.header.frame_id,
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
            let m: JointState = from_cdr(data)?;
            Message::JointState(JointStateMsg {
                stamp_ns: m.header.stamp_ns(),
                frame_id: m.header.frame_id,
                name: m.name,
                position: m.position,
                velocity: m.velocity,
                effort: m.effort,
            })
        }
        MessageKind::TipPose => {
            let m: PoseStamped = from_cdr(data)?;
            let (p, q) = (m.pose.position, m.pose.orientation);
            Message::TipPose(TipPoseMsg {
                stamp_ns: m.header.stamp_ns(),
                frame_id: m.header.frame_id,
                position_m: [p.x, p.y, p.z],
                orientation_xyzw: [q.x, q.y, q.z, q.w],
            })
        }
        MessageKind::CameraModel => {
            let m: CameraInfo = from_cdr(data)?;
            Message::CameraModel(CameraModelMsg {
                stamp_ns: m.header.stamp_ns(),
                frame_id: m.header.frame_id,
                width: m.width,
                height: m.height,
                distortion_model: m.distortion_model,
                d: m.d,
                k: m.k,
                r: m.r,
                p: m.p,
            })
        }
        MessageKind::Annotation => return Err("annotations are JSON, not CDR".into()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_longer_than_the_message_are_rejected_before_cdr_allocates() {
        let image = Message::Image(ImageMsg {
            stamp_ns: 1_735_689_600_000_000_000,
            frame_id: "endoscope_optical".into(),
            payload: ImagePayload::Raw {
                width: 4,
                height: 3,
                encoding: "rgb8".into(),
                step: 12,
                data: (0..36).collect(),
            },
        });
        let mut data = encode(&image).unwrap();
        assert_eq!(decode(MessageKind::RawImage, &data).unwrap(), image);
        // The `data` length prefix (36) sits right before the 36 pixel bytes.
        let at = data.len() - 36 - 4;
        assert_eq!(data[at..at + 4], 36u32.to_le_bytes());
        data[at..at + 4].copy_from_slice(&0xffff_0000u32.to_le_bytes());
        let err = decode(MessageKind::RawImage, &data).unwrap_err();
        assert!(err.contains("4294901760 bytes"), "{err}");
    }
}
