//! Whole procedures (issue 12): a 2-minute 1300x1024 30 fps recording (3,600 frames) replayed
//!
//! 1. as H.264 video (`synth --video h264`), its samples passed through (`replay`, `--video auto`);
//! 2. as JPEG (`synth`), encoded into H.264 for the review file (`replay --video h264`);
//! 3. as JPEG, logged as images as before (`replay`): the figures before;
//!
//! each with frames/s, peak RSS (the replay's own `VmHWM`, from its report), the `.rrd`'s bytes
//! and the viewer store's bytes (`rerun rrd stats`, "Size (schema + data, uncompressed)") per
//! frame, and an hour at 30 fps projected from the per-frame figures. The overlays are whatever
//! the branch logs.
//!
//! `cargo bench --bench video` (`-- --frames N` for a shorter recording; the recordings are made
//! once in `target/bench-data/`). Needs `.venv` (`bash tests/python/setup.sh`) for the `rerun` CLI.

use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "common/mod.rs"]
mod common;

const FPS: u32 = 30;
const HOUR_FRAMES: f64 = 3600.0 * FPS as f64;

fn run(cmd: &mut Command) {
    let out = cmd.output().expect("runs");
    assert!(
        out.status.success(),
        "{cmd:?}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `synth` of `frames` frames at 1300x1024, 30 fps (made once per `name`).
fn recording(dir: &Path, name: &str, frames: u32, extra: &[&str]) -> PathBuf {
    let path = dir.join(format!("{name}_{frames}.mcap"));
    if !path.exists() {
        run(Command::new(common::binary())
            .arg("synth")
            .arg("-o")
            .arg(&path)
            .args(["--frames", &frames.to_string(), "--fps", &FPS.to_string()])
            .args(["--size", "1300x1024", "--seed", "12"])
            .args(extra));
    }
    path
}

/// "Size (schema + data, uncompressed)" of `rerun rrd stats`, in bytes.
fn viewer_store_bytes(root: &Path, rrd: &Path) -> f64 {
    let out = Command::new(root.join(".venv/bin/rerun"))
        .args(["rrd", "stats"])
        .arg(rrd)
        .output()
        .expect("rerun from .venv (bash tests/python/setup.sh)");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    // The section's header, then `ipc_size_bytes_total = 824 KiB` among its lines.
    let line = text
        .lines()
        .skip_while(|l| !l.contains("Size (schema + data, uncompressed)"))
        .find(|l| l.trim_start().starts_with("ipc_size_bytes_total"))
        .unwrap_or_else(|| panic!("no store size in `rerun rrd stats`:\n{text}"));
    parse_size(line.split('=').next_back().unwrap().trim())
        .unwrap_or_else(|| panic!("unreadable size in {line:?}"))
}

/// `124 MiB`, `89.3 MiB`, `1.2 GiB`, `512 KiB`, `1234 B` → bytes.
fn parse_size(s: &str) -> Option<f64> {
    let (number, unit) = s.split_once(' ')?;
    let v: f64 = number.replace(',', "").parse().ok()?;
    let scale = match unit.trim() {
        "B" => 1.0,
        "KiB" => 1024.0,
        "MiB" => 1024.0 * 1024.0,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        "kB" | "KB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        _ => return None,
    };
    Some(v * scale)
}

struct Figures {
    label: &'static str,
    frames: f64,
    frames_per_s: f64,
    peak_rss_mib: f64,
    rrd_bytes: f64,
    store_bytes: f64,
}

fn replay(root: &Path, rec: &Path, out: &Path, label: &'static str, extra: &[&str]) -> Figures {
    let rrd = out.with_extension("rrd");
    let report = out.with_extension("json");
    run(Command::new(common::binary())
        .arg("replay")
        .arg(rec)
        .arg("-o")
        .arg(&rrd)
        .arg("--report")
        .arg(&report)
        .args(extra));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let frames = r["frames_total"].as_f64().unwrap();
    Figures {
        label,
        frames,
        frames_per_s: r["frames_per_s"].as_f64().unwrap(),
        peak_rss_mib: r["peak_rss_mib"].as_f64().unwrap_or(f64::NAN),
        rrd_bytes: std::fs::metadata(&rrd).unwrap().len() as f64,
        store_bytes: viewer_store_bytes(root, &rrd),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames: u32 = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .map_or(3600, |n| n.parse().expect("--frames N"));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let data = common::data_dir(&root);
    let h264 = recording(&data, "video_h264", frames, &["--video", "h264"]);
    let jpeg = recording(&data, "video_jpeg", frames, &[]);
    let out = tempfile::tempdir().unwrap();
    let runs = [
        replay(
            &root,
            &h264,
            &out.path().join("passthrough"),
            "H.264 input, passed through",
            &[],
        ),
        replay(
            &root,
            &jpeg,
            &out.path().join("encoded"),
            "JPEG input, --video h264",
            &["--video", "h264"],
        ),
        replay(
            &root,
            &jpeg,
            &out.path().join("images"),
            "JPEG input, images (before)",
            &[],
        ),
    ];
    println!(
        "{frames} frames, 1300x1024, {FPS} fps ({} s); an hour = {HOUR_FRAMES} frames\n",
        frames / FPS
    );
    println!(
        "| replay | frames/s | peak RSS MiB | .rrd KB/frame | viewer store KB/frame | hour: .rrd GB | hour: viewer GB |"
    );
    println!("|---|---|---|---|---|---|---|");
    for f in &runs {
        let (rrd, store) = (f.rrd_bytes / f.frames, f.store_bytes / f.frames);
        println!(
            "| {} | {:.1} | {:.0} | {:.1} | {:.1} | {:.2} | {:.2} |",
            f.label,
            f.frames_per_s,
            f.peak_rss_mib,
            rrd / 1e3,
            store / 1e3,
            rrd * HOUR_FRAMES / 1e9,
            store * HOUR_FRAMES / 1e9
        );
    }
}
