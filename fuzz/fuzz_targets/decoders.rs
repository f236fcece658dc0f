//! One message payload through one channel's decoder: the first byte picks the message kind and
//! wire encoding (see `esd_replay_fuzz::channel_of`), the rest is the payload. Decoders are built
//! from the profile's real channel specs (foxglove FileDescriptorSets, ros2msg text, jsonschemas).
//! The payload is also read as an `esd.DissectionAnnotation` JSON message. Errors are fine; a
//! panic, a hang or a huge allocation is a bug.

#![no_main]

use std::sync::OnceLock;

use esd_recording::codec::{Decoder, MessageKind, channel_spec};
use esd_recording::messages::Message;
use esd_recording::profile::WireEncoding;
use esd_replay_fuzz::{CHANNELS, channel_of, check_annotation, check_message};
use libfuzzer_sys::fuzz_target;

fn decoder(kind: MessageKind, encoding: WireEncoding) -> Decoder {
    let spec = channel_spec(kind, encoding).expect("every profile kind has a channel spec");
    Decoder::for_channel(
        &spec.schema_name,
        &spec.schema_encoding,
        &spec.schema_data,
        &spec.message_encoding,
    )
    .expect("the profile's own channel specs have decoders")
}

/// Built once: a protobuf decoder parses a FileDescriptorSet.
fn decoders() -> &'static [Decoder] {
    static DECODERS: OnceLock<Vec<Decoder>> = OnceLock::new();
    DECODERS.get_or_init(|| {
        (0..CHANNELS)
            .map(|i| {
                let (kind, encoding) = channel_of(i as u8);
                decoder(kind, encoding)
            })
            .collect()
    })
}

fn annotation_decoder() -> &'static Decoder {
    static DECODER: OnceLock<Decoder> = OnceLock::new();
    DECODER.get_or_init(|| decoder(MessageKind::Annotation, WireEncoding::Json))
}

fuzz_target!(|data: &[u8]| {
    let Some((&selector, payload)) = data.split_first() else {
        return;
    };
    let decoder = &decoders()[usize::from(selector) % CHANNELS];
    if let Ok(message) = decoder.decode(payload) {
        assert_eq!(
            esd_recording::codec::MessageKind::of(&message),
            decoder.kind(),
            "decoded to another kind"
        );
        check_message(&message);
    }
    if decoder.kind() != MessageKind::Annotation
        && let Ok(Message::Annotation(ann)) = annotation_decoder().decode(payload)
    {
        check_annotation(&ann);
    }
});
