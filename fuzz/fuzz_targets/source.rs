//! MCAP bytes through the recording source (indexed or linear reading, resync after damage) and
//! each message through its channel's decoder from the schema registry, as the replay reads a
//! file. Problems are counted, never fatal: a panic, a hang or a huge allocation is a bug.

#![no_main]

use esd_recording::source::{ChannelInfo, ReadOptions, SchemaRegistry, Source};
use esd_replay_fuzz::check_message;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut source = Source::from_bytes(data, "fuzz".into(), ReadOptions::default());
    let mut registry = SchemaRegistry::default();
    for message in source.by_ref() {
        std::hint::black_box(ChannelInfo::of(&message.channel));
        if let Ok(decoder) = registry.decoder(&message.channel)
            && let Ok(decoded) = decoder.decode(&message.data)
        {
            check_message(&decoded);
        }
    }
    std::hint::black_box(source.mode());
    std::hint::black_box(source.channels());
    let problems = source.problems();
    std::hint::black_box(problems.total());
    for p in &problems.first {
        std::hint::black_box(p.to_string());
    }
});
