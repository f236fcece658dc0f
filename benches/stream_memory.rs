//! Peak resident memory while streaming a recording, against one 10x longer.
//!
//! `cargo bench --bench stream_memory` builds `target/bench-data/demo_x10.mcap` (the demo recording
//! repeated ten times on one timeline, annotations re-timed), then streams each file in a child
//! process through the frame assembler (what `replay` reads) and prints the child's peak RSS.

use std::path::{Path, PathBuf};
use std::process::Command;

use esd_recording::assemble::{AssembleOptions, Frames};
use esd_recording::stream::Recording;

#[path = "common/mod.rs"]
mod common;

fn peak_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// The child: stream every frame (touching the image bytes) and report.
fn stream(path: &Path) {
    let recording = Recording::open(&[path]).expect("opens");
    let mut frames = Frames::new(&recording, AssembleOptions::default());
    let (mut n, mut bytes) = (0u64, 0u64);
    for f in frames.by_ref() {
        n += 1;
        if let esd_recording::messages::ImagePayload::Compressed { data, .. } = &f.image.payload {
            bytes += data
                .iter()
                .step_by(4096)
                .map(|b| u64::from(*b))
                .sum::<u64>()
                % 7;
        }
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or("")
            .split_whitespace()
            .nth(1)
            .unwrap_or("0")
            .to_owned()
    };
    println!(
        "{n} {} {bytes} {} {}",
        peak_rss_kib(),
        field("RssAnon:"),
        field("RssFile:")
    );
}

fn measure(exe: &Path, path: &Path) -> (u64, u64) {
    let out = Command::new(exe)
        .arg("--stream")
        .arg(path)
        .output()
        .expect("child runs");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "  (child: frames, peak kB, checksum, anon kB at end, file kB at end: {})",
        text.trim()
    );
    let mut it = text
        .split_whitespace()
        .map(|v| v.parse::<u64>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--stream") {
        stream(Path::new(&args[i + 1]));
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let demo = root.join("recordings/demo.mcap");
    let dir = PathBuf::from(
        std::env::var("CARGO_TARGET_DIR")
            .unwrap_or_else(|_| root.join("target").display().to_string()),
    )
    .join("bench-data");
    std::fs::create_dir_all(&dir).unwrap();
    let long = common::demo_x10(&root);
    let exe = std::env::current_exe().unwrap();
    let (n1, rss1) = measure(&exe, &demo);
    let (n10, rss10) = measure(&exe, &long);
    let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len()) as f64 / 1e6;
    println!("stream_memory: peak RSS while streaming every frame through the assembler");
    println!(
        "  demo      {:>6} frames {:>7.1} MB file  peak RSS {:>7.1} MiB",
        n1,
        size(&demo),
        rss1 as f64 / 1024.0
    );
    println!(
        "  demo x10  {:>6} frames {:>7.1} MB file  peak RSS {:>7.1} MiB",
        n10,
        size(&long),
        rss10 as f64 / 1024.0
    );
    println!(
        "  ratio x10/x1: {:.3} (target <= 1.10)",
        rss10 as f64 / rss1.max(1) as f64
    );
}
