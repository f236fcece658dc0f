//! The one table of the profile's message forms: for each schema name and message encoding, the
//! message kind, its codec, its schema for writing, and the recording encodings that write it.
//! Reading looks a channel up by (schema name, message encoding); writing by (kind, recording
//! encoding). Adding an encoding is rows here plus one form per kind.

use prost_reflect::DynamicMessage;

use crate::messages::Message;
use crate::profile::{WireEncoding, schemas};

use super::wire::json::RosJsonHeader;
use super::wire::ros::Ros2Header;
use super::wire::ros1::Ros1Header;
use super::wire::{cdr, json, protobuf, ros1};
use super::{DecodeError, EncodeError, MessageEncoding, MessageKind, SchemaEncoding};
use super::{camera, image, joints, pose, video};
use WireEncoding::{Json, Protobuf, Ros1, Ros2};
use esd_core::annotation::DissectionAnnotation;

pub(super) type DecodeFn = fn(&[u8]) -> Result<Message, DecodeError>;
pub(super) type EncodeFn = fn(&Message) -> Result<Vec<u8>, EncodeError>;
pub(super) type ReadFn = fn(&DynamicMessage) -> Result<Message, DecodeError>;
pub(super) type WriteFn = fn(&Message, &mut DynamicMessage) -> Result<(), EncodeError>;

/// How a form's payloads are read and written.
#[derive(Debug, Clone, Copy)]
pub(super) enum Codec {
    /// Protobuf through a descriptor: the channel's own FileDescriptorSet when reading, the
    /// embedded foxglove descriptors when writing.
    Protobuf { read: ReadFn, write: WriteFn },
    /// Self-describing or fixed-layout bytes (CDR, JSON): no schema needed to read.
    Bytes { decode: DecodeFn, encode: EncodeFn },
}

/// Where a written channel's schema data comes from.
#[derive(Debug, Clone, Copy)]
pub(super) enum SchemaSource {
    /// The FileDescriptorSet of the schema name in the embedded foxglove descriptors.
    Descriptor,
    /// A text (message definition, JSON Schema).
    Text(fn() -> String),
}

/// One wire form of a message kind: a row of the table.
#[derive(Debug)]
pub(super) struct Form {
    pub schema_name: &'static str,
    pub message_encoding: MessageEncoding,
    pub schema_encoding: SchemaEncoding,
    pub kind: MessageKind,
    pub codec: Codec,
    pub schema: SchemaSource,
    /// The recording encodings that write `kind` in this form.
    pub written_by: &'static [WireEncoding],
}

const fn protobuf<T: protobuf::ProtobufForm>(
    schema_name: &'static str,
    written_by: &'static [WireEncoding],
) -> Form {
    Form {
        schema_name,
        message_encoding: MessageEncoding::Protobuf,
        schema_encoding: SchemaEncoding::Protobuf,
        kind: T::KIND,
        codec: Codec::Protobuf {
            read: T::read,
            write: T::write,
        },
        schema: SchemaSource::Descriptor,
        written_by,
    }
}

const fn cdr<T: cdr::CdrForm>(
    schema_name: &'static str,
    written_by: &'static [WireEncoding],
) -> Form {
    Form {
        schema_name,
        message_encoding: MessageEncoding::Cdr,
        schema_encoding: SchemaEncoding::Ros2Msg,
        kind: T::KIND,
        codec: Codec::Bytes {
            decode: cdr::decode::<T>,
            encode: cdr::encode::<T>,
        },
        schema: SchemaSource::Text(T::definition),
        written_by,
    }
}

const fn ros1<T: ros1::Ros1Form>(
    schema_name: &'static str,
    written_by: &'static [WireEncoding],
) -> Form {
    Form {
        schema_name,
        message_encoding: MessageEncoding::Ros1,
        schema_encoding: SchemaEncoding::Ros1Msg,
        kind: T::KIND,
        codec: Codec::Bytes {
            decode: ros1::decode::<T>,
            encode: ros1::encode::<T>,
        },
        schema: SchemaSource::Text(T::definition),
        written_by,
    }
}

const fn json<T: json::JsonForm>(
    schema_name: &'static str,
    written_by: &'static [WireEncoding],
) -> Form {
    Form {
        schema_name,
        message_encoding: MessageEncoding::Json,
        schema_encoding: SchemaEncoding::JsonSchema,
        kind: T::KIND,
        codec: Codec::Bytes {
            decode: json::decode::<T>,
            encode: json::encode::<T>,
        },
        schema: SchemaSource::Text(T::json_schema),
        written_by,
    }
}

/// Every form the profile reads, and which recording encoding writes which.
pub(super) static FORMS: &[Form] = &[
    // Endoscope images, compressed.
    protobuf::<image::FoxgloveCompressedImage>(schemas::FOXGLOVE_COMPRESSED_IMAGE, &[Protobuf]),
    json::<image::JsonCompressedImage>(schemas::FOXGLOVE_COMPRESSED_IMAGE, &[Json]),
    cdr::<image::RosCompressedImage<Ros2Header>>(schemas::ROS_COMPRESSED_IMAGE, &[Ros2]),
    ros1::<image::RosCompressedImage<Ros1Header>>(schemas::ROS1_COMPRESSED_IMAGE, &[Ros1]),
    // Endoscope video (no ROS 1 form: `foxglove_msgs/CompressedVideo` is a ROS 2 type here).
    protobuf::<video::FoxgloveCompressedVideo>(schemas::FOXGLOVE_COMPRESSED_VIDEO, &[Protobuf]),
    json::<video::JsonCompressedVideo>(schemas::FOXGLOVE_COMPRESSED_VIDEO, &[Json]),
    cdr::<video::RosCompressedVideo>(schemas::ROS_COMPRESSED_VIDEO, &[Ros2]),
    // Endoscope images, raw.
    protobuf::<image::FoxgloveRawImage>(schemas::FOXGLOVE_RAW_IMAGE, &[Protobuf]),
    json::<image::JsonRawImage>(schemas::FOXGLOVE_RAW_IMAGE, &[Json]),
    cdr::<image::RosImage<Ros2Header>>(schemas::ROS_IMAGE, &[Ros2]),
    ros1::<image::RosImage<Ros1Header>>(schemas::ROS1_IMAGE, &[Ros1]),
    // Arm joints (no foxglove schema: JSON in ROS's shape in protobuf recordings).
    json::<joints::RosJointState<RosJsonHeader>>(schemas::ROS_JOINT_STATE, &[Protobuf, Json]),
    cdr::<joints::RosJointState<Ros2Header>>(schemas::ROS_JOINT_STATE, &[Ros2]),
    ros1::<joints::RosJointState<Ros1Header>>(schemas::ROS1_JOINT_STATE, &[Ros1]),
    // Instrument tips.
    protobuf::<pose::FoxglovePoseInFrame>(schemas::FOXGLOVE_POSE_IN_FRAME, &[Protobuf]),
    json::<pose::JsonPoseInFrame>(schemas::FOXGLOVE_POSE_IN_FRAME, &[Json]),
    cdr::<pose::RosPoseStamped<Ros2Header>>(schemas::ROS_POSE_STAMPED, &[Ros2]),
    ros1::<pose::RosPoseStamped<Ros1Header>>(schemas::ROS1_POSE_STAMPED, &[Ros1]),
    // Camera models.
    protobuf::<camera::FoxgloveCameraCalibration>(
        schemas::FOXGLOVE_CAMERA_CALIBRATION,
        &[Protobuf],
    ),
    json::<camera::JsonCameraCalibration>(schemas::FOXGLOVE_CAMERA_CALIBRATION, &[Json]),
    cdr::<camera::RosCameraInfo<Ros2Header>>(schemas::ROS_CAMERA_INFO, &[Ros2]),
    ros1::<camera::RosCameraInfo<Ros1Header>>(schemas::ROS1_CAMERA_INFO, &[Ros1]),
    // Expert annotations: JSON in every recording.
    json::<DissectionAnnotation>(
        schemas::DISSECTION_ANNOTATION,
        &[Protobuf, Ros2, Ros1, Json],
    ),
];

/// The form a channel of `schema_name` in `encoding` is read with.
pub(super) fn read(schema_name: &str, encoding: MessageEncoding) -> Option<&'static Form> {
    FORMS
        .iter()
        .find(|f| f.schema_name == schema_name && f.message_encoding == encoding)
}

/// The form a recording of `encoding` writes `kind` in.
pub(super) fn written(
    kind: MessageKind,
    encoding: WireEncoding,
) -> Result<&'static Form, EncodeError> {
    FORMS
        .iter()
        .find(|f| f.kind == kind && f.written_by.contains(&encoding))
        .ok_or(EncodeError::NoForm { kind, encoding })
}

#[cfg(test)]
mod tests {
    use super::*;
    use strum::VariantArray as _;

    use crate::codec::{Decoder, channel_spec, encode};
    use crate::messages::{CameraModelMsg, ImageMsg, ImagePayload, JointStateMsg, TipPoseMsg};

    /// One message of each kind, every field away from its default.
    fn samples() -> Vec<Message> {
        let stamp_ns = 1_735_689_600_123_456_789;
        let frame_id = "endoscope_optical".to_owned();
        vec![
            Message::Image(ImageMsg {
                stamp_ns,
                frame_id: frame_id.clone(),
                payload: ImagePayload::Compressed {
                    format: "jpeg".into(),
                    data: vec![0xff, 0xd8, 0, 1, 2, 0xff, 0xd9],
                },
            }),
            Message::Image(ImageMsg {
                stamp_ns,
                frame_id: frame_id.clone(),
                payload: ImagePayload::Video {
                    format: "h264".into(),
                    data: vec![0, 0, 0, 1, 0x67, 0x42, 0, 0, 1, 0x65, 0x88],
                },
            }),
            Message::Image(ImageMsg {
                stamp_ns,
                frame_id: frame_id.clone(),
                payload: ImagePayload::Raw {
                    width: 2,
                    height: 3,
                    encoding: "bgr8".into(),
                    step: 7,
                    data: (0..21).collect(),
                },
            }),
            Message::JointState(JointStateMsg {
                stamp_ns,
                frame_id: "base_link".into(),
                name: vec!["left_yaw".into(), "left_grip".into()],
                position: vec![0.25, -1.5],
                velocity: vec![0.125, 3.0],
                effort: vec![-2.0e-3, 7.5],
            }),
            Message::TipPose(TipPoseMsg {
                stamp_ns,
                frame_id: frame_id.clone(),
                position_m: [0.004, -0.0012, 0.035],
                orientation_xyzw: [0.1, 0.2, 0.3, 0.9273618495495703],
            }),
            Message::CameraModel(CameraModelMsg {
                stamp_ns,
                frame_id,
                width: 64,
                height: 48,
                distortion_model: "plumb_bob".into(),
                d: vec![-0.25, 0.07, 1e-4, -3e-4, 0.001],
                k: [55.5, 0.0, 31.75, 0.0, 55.25, 23.5, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, -0.5, 0.5],
                p: [
                    55.5, 0.0, 31.75, 0.1, 0.0, 55.25, 23.5, 0.2, 0.0, 0.0, 1.0, 0.3,
                ],
            }),
            Message::Annotation(DissectionAnnotation {
                image_timestamp_ns: stamp_ns,
                image_width: 64,
                image_height: 48,
                trajectories: vec![vec![[10.5, 12.25], [20.125, 18.0]]],
                safety_margins: vec![vec![[5.0, 5.0], [58.5, 5.0], [58.5, 42.0]]],
                clip: Some("video_050744/clip_0012".into()),
            }),
        ]
    }

    /// Catches a recording encoding that writes a kind in two forms, or in none (ROS 1 has no
    /// video form, and says so).
    #[test]
    fn every_recording_encoding_writes_each_kind_in_exactly_one_form() {
        for &encoding in WireEncoding::VARIANTS {
            for &kind in MessageKind::VARIANTS {
                let writers = FORMS
                    .iter()
                    .filter(|f| f.kind == kind && f.written_by.contains(&encoding))
                    .count();
                if (kind, encoding) == (MessageKind::CompressedVideo, Ros1) {
                    assert_eq!(writers, 0);
                    assert!(matches!(
                        channel_spec(kind, encoding),
                        Err(EncodeError::NoForm { .. })
                    ));
                    continue;
                }
                assert_eq!(writers, 1, "{kind:?} in {encoding:?} recordings");
            }
        }
    }

    /// Catches a schema name given to two kinds (the kind of a channel is its schema's) and two
    /// rows for one (schema, encoding) (the second would never be read).
    #[test]
    fn a_schema_name_is_one_kind_and_each_schema_encoding_pair_one_row() {
        for (i, a) in FORMS.iter().enumerate() {
            for b in &FORMS[i + 1..] {
                if a.schema_name == b.schema_name {
                    assert_eq!(a.kind, b.kind, "{}", a.schema_name);
                    assert_ne!(a.message_encoding, b.message_encoding, "{}", a.schema_name);
                }
            }
        }
    }

    /// Catches a form whose writer and reader disagree (a field lost or moved on the way): every
    /// row writes a message that its own decoder, built from the written schema, reads back equal.
    #[test]
    fn every_form_reads_back_what_it_writes() {
        for form in FORMS {
            let message = samples()
                .into_iter()
                .find(|m| MessageKind::of(m) == form.kind)
                .unwrap();
            for &encoding in form.written_by {
                let spec = channel_spec(form.kind, encoding).unwrap();
                assert_eq!(spec.schema_name, form.schema_name);
                let data = encode(&message, encoding).unwrap();
                let decoder = Decoder::for_channel(
                    spec.schema_name,
                    spec.schema_encoding.as_ref(),
                    &spec.schema_data,
                    spec.message_encoding.as_ref(),
                )
                .unwrap();
                assert_eq!(decoder.kind(), form.kind);
                let decoded = decoder.decode(&data).unwrap();
                assert_eq!(decoded, message, "{} in {encoding:?}", form.schema_name);
            }
        }
    }

    /// Catches a form handed a message of another kind encoding it anyway.
    #[test]
    fn a_form_refuses_a_message_of_another_kind() {
        let joints = samples().remove(3);
        for form in FORMS.iter().filter(|f| f.kind != MessageKind::JointState) {
            let err = match form.codec {
                Codec::Bytes { encode, .. } => encode(&joints).unwrap_err(),
                Codec::Protobuf { write, .. } => {
                    protobuf::encode(form.schema_name, &joints, write).unwrap_err()
                }
            };
            assert!(
                matches!(err, EncodeError::KindMismatch { form: k, got: MessageKind::JointState } if k == form.kind),
                "{}: {err}",
                form.schema_name
            );
        }
    }
}
