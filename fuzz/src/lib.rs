//! Shared by the fuzz targets and the seed generator: how the first byte of a `decoders` input
//! picks the channel it is decoded as, and the checks run on whatever decodes.

use esd_core::ground_truth::{self, GtOptions};
use esd_core::annotation::DissectionAnnotation;
use esd_recording::assemble::image_size;
use esd_recording::codec::MessageKind;
use esd_recording::messages::Message;
use esd_recording::profile::WireEncoding;

pub const KINDS: [MessageKind; 6] = [
    MessageKind::CompressedImage,
    MessageKind::RawImage,
    MessageKind::JointState,
    MessageKind::TipPose,
    MessageKind::CameraModel,
    MessageKind::Annotation,
];

/// New encodings go last: the selectors of the committed seeds stay valid.
pub const ENCODINGS: [WireEncoding; 4] = [
    WireEncoding::Protobuf,
    WireEncoding::Ros2,
    WireEncoding::Json,
    WireEncoding::Ros1,
];

/// The number of (kind, encoding) channels a `decoders` input can pick.
pub const CHANNELS: usize = KINDS.len() * ENCODINGS.len();

/// The channel picked by a `decoders` input's first byte.
pub fn channel_of(selector: u8) -> (MessageKind, WireEncoding) {
    let i = usize::from(selector) % CHANNELS;
    (KINDS[i % KINDS.len()], ENCODINGS[i / KINDS.len()])
}

/// The first byte of a `decoders` input that picks `(kind, encoding)`.
pub fn selector_of(kind: MessageKind, encoding: WireEncoding) -> u8 {
    let k = KINDS
        .iter()
        .position(|k| *k == kind)
        .expect("a profile kind");
    let e = ENCODINGS
        .iter()
        .position(|e| *e == encoding)
        .expect("a profile encoding");
    (e * KINDS.len() + k) as u8
}

/// Map size for annotations in the fuzzers: small, so an input runs in microseconds.
pub const MAP_WIDTH: u32 = 32;
pub const MAP_HEIGHT: u32 = 24;

/// What the replay does with an annotation before trusting it: validate it and render its map.
pub fn check_annotation(ann: &DissectionAnnotation) {
    let problems = esd_core::annotation::validate(ann);
    for p in &problems {
        std::hint::black_box(p.to_string());
    }
    let map = ground_truth::confidence_map(ann, MAP_WIDTH, MAP_HEIGHT, &GtOptions::default());
    assert_eq!(map.values.len(), (MAP_WIDTH * MAP_HEIGHT) as usize);
    assert!(
        map.values.iter().all(|v| (0.0..=1.0).contains(v)),
        "confidence outside [0, 1] (or NaN)"
    );
    std::hint::black_box(map.to_u8());
}

/// The checks run on a decoded message.
pub fn check_message(message: &Message) {
    match message {
        Message::Image(img) => {
            if let Ok((w, h)) = image_size(img) {
                assert!(w > 0 && h > 0, "image_size gave {w}x{h}");
            }
        }
        Message::Annotation(ann) => check_annotation(ann),
        Message::JointState(_) | Message::TipPose(_) | Message::CameraModel(_) => {}
    }
}
