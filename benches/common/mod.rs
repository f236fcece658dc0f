//! Shared by the benchmarks: their data folder, the demo repeated ten times, the release
//! binary, the demo frame as a model's input, a model's throughput on its own.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use esd_image::resize_bilinear;
use esd_model::card::ModelCard;
use esd_model::preprocess::normalize_into;
use esd_model::{Engine, Model};
use esd_recording::messages::Message;
use esd_recording::source::{McapFile, ReadOptions, Source};

/// The demo repeated `times` times, each copy shifted by the demo's length.
fn repeat(demo: &Path, out: &Path, times: u64) {
    let file = McapFile::open(demo).unwrap();
    let messages: Vec<_> = Source::new(&file, ReadOptions::default()).collect();
    let span = messages.iter().map(|m| m.log_time_ns).max().unwrap()
        - messages.iter().map(|m| m.log_time_ns).min().unwrap()
        + 100_000_000;
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(std::fs::File::create(out).unwrap()))
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for k in 0..times {
        for (seq, m) in messages.iter().enumerate() {
            let c = &m.channel;
            let id = *ids.entry(c.id).or_insert_with(|| {
                let s = w
                    .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)
                    .unwrap();
                w.add_channel(s, &c.topic, &c.message_encoding, &Default::default())
                    .unwrap()
            });
            let mut data = m.data.clone();
            if c.schema_name == esd_core::annotation::SCHEMA_NAME {
                let mut a: esd_core::annotation::DissectionAnnotation =
                    serde_json::from_slice(&data).unwrap();
                a.image_timestamp_ns += k * span;
                data = esd_recording::codec::encode(
                    &Message::Annotation(a),
                    esd_recording::profile::WireEncoding::Json,
                )
                .unwrap();
            }
            let t = m.log_time_ns + k * span;
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: seq as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &data).unwrap();
        }
    }
    w.finish().unwrap();
}

/// `target/bench-data/`: the recordings the benchmarks make once (created if missing).
pub fn data_dir(root: &Path) -> PathBuf {
    let dir = PathBuf::from(
        std::env::var("CARGO_TARGET_DIR")
            .unwrap_or_else(|_| root.join("target").display().to_string()),
    )
    .join("bench-data");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `target/bench-data/demo_x10.mcap`: the demo ten times on one timeline (made once).
pub fn demo_x10(root: &Path) -> PathBuf {
    let long = data_dir(root).join("demo_x10.mcap");
    if !long.exists() {
        repeat(&root.join("recordings/demo.mcap"), &long, 10);
    }
    long
}

/// The `esd-replay` binary of this profile (beside the bench executable's `deps/`).
pub fn binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("esd-replay");
    assert!(
        bin.exists(),
        "{} not built: run `cargo build --release` first",
        bin.display()
    );
    bin
}

/// The committed example frame of the demo recording's kind.
pub fn demo_frame(root: &Path) -> image::RgbImage {
    image::open(root.join("docs/demo-frame.png"))
        .expect("docs/demo-frame.png")
        .to_rgb8()
}

/// `frame` as the input of `card`'s model: resized, normalised, repeated over the input's
/// channels (a trajectory model's context frames).
pub fn input_for(card: &ModelCard, frame: &image::RgbImage) -> Vec<f32> {
    let [_, c, h, w] = card.input_shape();
    let norm = match card {
        ModelCard::Trajectory(t) => t.normalization.clone(),
        ModelCard::Confidence(c) => c.normalization.clone(),
    };
    let resized = resize_bilinear(frame, w as u32, h as u32);
    let mut one = vec![0.0; 3 * w * h];
    normalize_into(&resized, &norm, &mut one);
    one.iter().cycle().take(c * h * w).copied().collect()
}

/// Frames/s of the model of `card` alone on `input`: `sessions` sessions of
/// `threads_per_session` intra-op threads each, running at once, `runs` runs each after a
/// warm-up run.
pub fn model_only_fps(
    card: &Path,
    engine: &Engine,
    input: &[f32],
    sessions: usize,
    threads_per_session: usize,
    runs: usize,
) -> f64 {
    let mut engine = engine.clone();
    engine.intra_threads = threads_per_session;
    let models: Vec<Model> = (0..sessions)
        .map(|_| Model::load(card, &engine).unwrap())
        .collect();
    let barrier = std::sync::Barrier::new(sessions + 1);
    let t = std::thread::scope(|s| {
        for mut m in models {
            let barrier = &barrier;
            s.spawn(move || {
                m.run(input).unwrap();
                barrier.wait();
                for _ in 0..runs {
                    m.run(input).unwrap();
                }
            });
        }
        barrier.wait();
        Instant::now()
    });
    (sessions * runs) as f64 / t.elapsed().as_secs_f64()
}
