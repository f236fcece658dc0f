//! Writes the seed corpus (`corpus/<target>/seed-*`), deterministically, from the crate itself:
//!
//! * `source`: 3-frame 32x24 synthetic recordings in each wire encoding as `esd-replay synth`
//!   writes them (zstd chunks), 1-frame ones rewritten uncompressed in small chunks, and a few
//!   truncated copies.
//! * `decoders`: one message of each kind in each encoding, behind the selector byte that picks
//!   its channel.
//!
//! `cargo run --release --features seedgen --bin make-seeds [CORPUS_DIR]` (default `corpus`).

use std::error::Error;
use std::fs;
use std::io::Cursor;
use std::path::Path;

use esd_recording::codec::{self, MessageKind};
use esd_recording::messages::{ImageMsg, ImagePayload, Message};
use esd_recording::profile::WireEncoding;
use esd_recording::source::{ReadOptions, SchemaRegistry, Source};
use esd_synth::{SynthOptions, synthesize};
use esd_recording::writer::{RecordingWriter, WriterOptions};
use esd_replay_fuzz::{ENCODINGS, KINDS, selector_of};

type Res<T> = Result<T, Box<dyn Error>>;

fn name(encoding: WireEncoding) -> &'static str {
    match encoding {
        WireEncoding::Protobuf => "protobuf",
        WireEncoding::Ros2 => "ros2",
        WireEncoding::Json => "json",
        WireEncoding::Ros1 => "ros1",
    }
}

fn write(dir: &Path, file: &str, bytes: &[u8]) -> Res<()> {
    fs::write(dir.join(file), bytes)?;
    println!("{:>7} {}", bytes.len(), dir.join(file).display());
    Ok(())
}

/// Every message of a recording, decoded: (topic, log time, message).
fn decode_all(bytes: &[u8]) -> Res<Vec<(String, u64, Message)>> {
    let mut source = Source::from_bytes(bytes, "seed".into(), ReadOptions::default());
    let mut registry = SchemaRegistry::default();
    let mut out = Vec::new();
    for raw in source.by_ref() {
        let decoder = registry
            .decoder(&raw.channel)
            .as_ref()
            .map_err(|e| format!("{}: no decoder: {e:?}", raw.channel.topic))?;
        out.push((
            raw.channel.topic.clone(),
            raw.log_time_ns,
            decoder.decode(&raw.data)?,
        ));
    }
    if !source.problems().is_empty() {
        return Err(format!("synthetic recording has problems: {:?}", source.problems()).into());
    }
    Ok(out)
}

/// A 32x24 synthetic recording as `esd-replay synth --size 32x24 --frames N` writes it.
fn synthetic(frames: u32, encoding: WireEncoding) -> Res<Vec<u8>> {
    let options = SynthOptions::default()
        .with_frames(frames)
        .with_size(32, 24)
        .with_encoding(encoding);
    Ok(synthesize(&options, Cursor::new(Vec::new()), |_| {})?
        .0
        .into_inner())
}

fn main() -> Res<()> {
    let corpus = std::env::args().nth(1).unwrap_or_else(|| "corpus".into());
    let source_dir = Path::new(&corpus).join("source");
    let decoders_dir = Path::new(&corpus).join("decoders");
    fs::create_dir_all(&source_dir)?;
    fs::create_dir_all(&decoders_dir)?;

    let mut messages = Vec::new();
    for encoding in ENCODINGS {
        let e = name(encoding);
        let synth = synthetic(3, encoding)?;
        write(&source_dir, &format!("seed-synth-{e}.mcap"), &synth)?;
        if encoding == WireEncoding::Ros2 {
            write(
                &source_dir,
                &format!("seed-synth-{e}-half.mcap"),
                &synth[..synth.len() / 2],
            )?;
        }
        if encoding == WireEncoding::Protobuf {
            messages = decode_all(&synth)?.into_iter().map(|(_, _, m)| m).collect();
        }

        // One frame's messages, uncompressed, in small chunks (~1/3 of the size of the above).
        let mut writer = RecordingWriter::new(
            Cursor::new(Vec::new()),
            &WriterOptions::new(encoding)
                .with_compression(None)
                .with_chunk_size_bytes(1024),
        )?;
        for (topic, log_time_ns, message) in decode_all(&synthetic(1, encoding)?)? {
            writer.write(&topic, log_time_ns, &message)?;
        }
        let plain = writer.finish()?.into_inner();
        write(&source_dir, &format!("seed-plain-{e}.mcap"), &plain)?;
        match encoding {
            // Footer and part of the summary gone: read linearly.
            WireEncoding::Ros2 => write(
                &source_dir,
                &format!("seed-plain-{e}-no-footer.mcap"),
                &plain[..plain.len() - 40],
            )?,
            // Cut inside the data section (in the middle of a chunk or record).
            WireEncoding::Json => write(
                &source_dir,
                &format!("seed-plain-{e}-cut.mcap"),
                &plain[..plain.len() * 3 / 5],
            )?,
            WireEncoding::Protobuf | WireEncoding::Ros1 => {}
        }
    }

    // Synthetic recordings hold no uncompressed frames: add one.
    messages.push(Message::Image(ImageMsg {
        stamp_ns: 1_735_689_600_000_000_000,
        frame_id: "endoscope_optical".into(),
        payload: ImagePayload::Raw {
            width: 4,
            height: 3,
            encoding: "rgb8".into(),
            step: 12,
            data: (0..36).collect(),
        },
    }));
    for kind in KINDS {
        let message = messages
            .iter()
            .find(|m| MessageKind::of(m) == kind)
            .ok_or_else(|| format!("no {kind:?} message to seed with"))?;
        for encoding in ENCODINGS {
            let mut input = vec![selector_of(kind, encoding)];
            input.extend(codec::encode(message, encoding)?);
            write(
                &decoders_dir,
                &format!("seed-{kind:?}-{}", name(encoding)).to_lowercase(),
                &input,
            )?;
        }
    }
    Ok(())
}
