//! Video decode CPU per frame (issue 27): the same 1920x1080 samples (H.264 and H.265 written by
//! FFmpeg's libx264 / libx265 through PyAV, `tests/python/make_video.py`) decoded to RGB by the
//! FFmpeg path (`--decoder ffmpeg`, Debian's libavcodec), the embedded openh264 (H.264) and PyAV's
//! own decoder (FFmpeg 8 in its wheel, `benches/decode_pyav.py`), each on one thread, interleaved
//! round by round in one run; printed as ms of CPU a frame and as ratios to PyAV. Then the
//! decoding threads (issue 27 item 2): frames/s of the assembler (`Frames`, context images at
//! 128x128) decoding the H.264 stream group by group on 1 and 2 threads, both decoders, side by
//! side round by round, and the ratio; and the peak RSS of `eval --backend mock --workers 2` of
//! the same 1920x1080 content with a keyframe a second and with one keyframe only (the caps on
//! compressed and decoded frames ahead of the reader).
//!
//! `cargo bench --features ffmpeg --bench decode` (`-- --frames N --rounds R`, `--size WxH` for
//! another frame size than 1920x1080, e.g. 3840x2160, `--threads-only` for the second part,
//! `--decode-only` for the first; the recordings are made once in `target/bench-data/`). Needs
//! `.venv` (`bash tests/python/setup.sh`) for PyAV.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[path = "common/mod.rs"]
mod common;

use esd_recording::assemble::{AssembleOptions, Frames};
use esd_recording::messages::{ImagePayload, Message};
use esd_recording::source::{McapFile, ReadOptions, SchemaRegistry, Source};
use esd_recording::stream::Recording;
use esd_recording::video::{
    COMPRESSED_AHEAD_BYTES, DECODED_AHEAD_BYTES_PER_WORKER, DecoderChoice, StreamDecoder,
};

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("runs");
    assert!(
        out.status.success(),
        "{cmd:?}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn python(root: &Path) -> PathBuf {
    std::env::var("ESD_REPLAY_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join(".venv/bin/python"))
}

/// `frames` frames of `size` (`WxH`), 30 fps, as `codec` (a keyframe a second), made once.
fn recording(root: &Path, codec: &str, frames: u32, size: &str) -> PathBuf {
    recording_gop(root, codec, frames, 30, size)
}

/// `frames` frames of `size` (`WxH`), 30 fps, as `codec`, a keyframe every `gop`, made once.
fn recording_gop(root: &Path, codec: &str, frames: u32, gop: u32, size: &str) -> PathBuf {
    let dir = common::data_dir(root);
    // the 1920x1080 files keep their names of before the option
    let at = if size == "1920x1080" {
        String::new()
    } else {
        format!("_{size}")
    };
    let src = dir.join(format!("decode_src_{frames}{at}.mcap"));
    if !src.exists() {
        run(Command::new(common::binary())
            .arg("synth")
            .arg("-o")
            .arg(&src)
            .args(["--frames", &frames.to_string(), "--fps", "30"])
            .args(["--size", size, "--seed", "12"]));
    }
    let name = match gop {
        30 => format!("decode_{codec}_{frames}{at}.mcap"),
        _ => format!("decode_{codec}_{frames}_gop{gop}{at}.mcap"),
    };
    let out = dir.join(name);
    if !out.exists() {
        run(Command::new(python(root))
            .arg(root.join("tests/python/make_video.py"))
            .arg(&src)
            .arg(&out)
            .args(["--reference", "/dev/null", "--codec", codec])
            .args(["--gop", &gop.to_string()]));
    }
    out
}

/// Frames/s (wall clock) of assembling every frame of `rec` with `threads` decoding threads.
fn assembled_per_s(rec: &Path, choice: DecoderChoice, threads: usize) -> f64 {
    let recording = Recording::open(&[rec]).unwrap();
    let options = AssembleOptions::default()
        .with_decoder(choice)
        .with_context_size_px(Some((128, 128)))
        .with_decode_workers(threads);
    let started = Instant::now();
    let frames = Frames::new(&recording, options).count();
    frames as f64 / started.elapsed().as_secs_f64()
}

/// The peak RSS (MiB, from the report) of `eval --backend mock --workers 2` of `rec`.
fn eval_peak_rss_mib(rec: &Path) -> f64 {
    let json = std::env::temp_dir().join(format!("decode-bench-{}.json", std::process::id()));
    run(Command::new(common::binary())
        .arg("eval")
        .arg(rec)
        .args(["--backend", "mock", "--workers", "2", "--json"])
        .arg(&json));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    v["peak_rss_mib"]
        .as_f64()
        .expect("the report has peak_rss_mib")
}

/// The samples of the video channel: (log time, presentation time, format, bytes).
fn samples(path: &Path) -> Vec<(u64, u64, String, Vec<u8>)> {
    let file = McapFile::open(path).unwrap();
    let mut registry = SchemaRegistry::default();
    let mut out = Vec::new();
    for raw in Source::new(&file, ReadOptions::default()) {
        let Ok(decoder) = registry.decoder(&raw.channel) else {
            continue;
        };
        if let Ok(Message::Image(img)) = decoder.decode(&raw.data)
            && let ImagePayload::Video { format, data } = img.payload
        {
            out.push((raw.log_time_ns, img.stamp_ns, format, data));
        }
    }
    out
}

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// CPU seconds per frame of decoding every sample with `choice`, and the frames it gave.
fn ours(samples: &[(u64, u64, String, Vec<u8>)], choice: DecoderChoice) -> (f64, usize) {
    let started = thread_cpu_s();
    let mut decoder = StreamDecoder::<()>::new(choice);
    let mut frames = 0;
    for (log, stamp, format, data) in samples {
        frames += decoder
            .push((), *log, *stamp, format, data)
            .iter()
            .filter(|o| o.picture.is_ok())
            .count();
    }
    frames += decoder.drain().iter().filter(|o| o.picture.is_ok()).count();
    ((thread_cpu_s() - started) / frames.max(1) as f64, frames)
}

fn pyav(root: &Path, rec: &Path) -> (f64, usize) {
    let out = run(Command::new(python(root))
        .arg(root.join("benches/decode_pyav.py"))
        .arg(rec));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let frames = v["frames"].as_u64().unwrap() as usize;
    (v["cpu_s"].as_f64().unwrap() / frames.max(1) as f64, frames)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
    };
    let number = |name: &str, default: u32| value(name).map_or(default, |v| v.parse().unwrap());
    let (frames, rounds) = (number("--frames", 90), number("--rounds", 3));
    let size = value("--size").map_or("1920x1080", String::as_str);
    if args.iter().any(|a| a == "--threads-only") {
        threads(&root, frames.max(300), rounds, size);
        return;
    }
    println!(
        "decode CPU per frame, {size}, {frames} frames, {rounds} rounds interleaved (one thread each)"
    );
    for codec in ["h264", "h265"] {
        let rec = recording(&root, codec, frames, size);
        let samples = samples(&rec);
        let mut runs: Vec<(&str, Vec<f64>)> = vec![("ffmpeg", vec![]), ("pyav", vec![])];
        if codec == "h264" {
            runs.insert(1, ("openh264", vec![]));
        }
        for _ in 0..rounds {
            for (name, times) in runs.iter_mut() {
                let (s, n) = match *name {
                    "ffmpeg" => ours(&samples, DecoderChoice::Ffmpeg),
                    "openh264" => ours(&samples, DecoderChoice::Openh264),
                    _ => pyav(&root, &rec),
                };
                assert_eq!(n, samples.len(), "{codec} {name}: every sample a frame");
                times.push(s * 1e3);
            }
        }
        let bytes: usize = samples.iter().map(|s| s.3.len()).sum();
        let pyav_ms = median(&mut runs.last_mut().unwrap().1.clone());
        println!(
            "{codec} ({:.0} KB a frame):",
            bytes as f64 / samples.len() as f64 / 1e3
        );
        for (name, times) in &runs {
            let all: Vec<String> = times.iter().map(|t| format!("{t:.2}")).collect();
            let ms = median(&mut times.clone());
            println!(
                "  {name:<9} {ms:6.2} ms/frame (runs {}), {:.1} frames/s  {:.2}x PyAV",
                all.join(", "),
                1e3 / ms,
                ms / pyav_ms
            );
        }
    }
    if !args.iter().any(|a| a == "--decode-only") {
        threads(&root, frames.max(300), rounds, size);
    }
}

/// The decoding threads: throughput on 1 and 2 threads, and the memory with rare keyframes.
fn threads(root: &Path, frames: u32, rounds: u32, size: &str) {
    let rec = recording(root, "h264", frames, size);
    println!(
        "decoding threads, {size} H.264, {frames} frames, keyframe a second, {rounds} rounds \
         interleaved (frames/s of the assembler, wall clock)"
    );
    for (name, choice) in [
        ("ffmpeg", DecoderChoice::Ffmpeg),
        ("openh264", DecoderChoice::Openh264),
    ] {
        let (mut one, mut two) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            one.push(assembled_per_s(&rec, choice, 1));
            two.push(assembled_per_s(&rec, choice, 2));
        }
        let ratios: Vec<String> = one
            .iter()
            .zip(&two)
            .map(|(a, b)| format!("{:.2}", b / a))
            .collect();
        let show = |v: &[f64]| v.iter().map(|x| format!("{x:.1}")).collect::<Vec<_>>();
        let (m1, m2) = (median(&mut one.clone()), median(&mut two.clone()));
        println!(
            "  {name:<9} 1 thread {m1:6.1} frames/s (runs {}), 2 threads {m2:6.1} (runs {}): \
             {:.2}x (per round {})",
            show(&one).join(", "),
            show(&two).join(", "),
            m2 / m1,
            ratios.join(", ")
        );
    }
    let rare = recording_gop(root, "h264", frames, frames, size);
    println!(
        "peak RSS, eval --backend mock --workers 2, {frames} frames: keyframe a second {:.0} MiB, \
         one keyframe {:.0} MiB (caps: {} MiB compressed, {} MiB decoded a thread ahead)",
        eval_peak_rss_mib(&rec),
        eval_peak_rss_mib(&rare),
        COMPRESSED_AHEAD_BYTES >> 20,
        DECODED_AHEAD_BYTES_PER_WORKER >> 20
    );
}
