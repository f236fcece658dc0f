//! The replay's speed and memory (issue 6's benchmarks), each figure with the stages measured
//! alone in the same run:
//!
//! 1. parallel efficiency: end-to-end frames/s of `replay` on the demo recording against the
//!    ceiling `cores / Σ per-frame stage costs` (read, decode, preprocess, both models, GT,
//!    metrics — one worker, in this process — plus Rerun encoding, timed alone as CPU time);
//! 2. with RCMNet at 224 as the confidence model (`ESD_REPLAY_RCMNET=…/rcmnet_224.json`):
//!    end-to-end frames/s against the model alone at the same thread budget;
//! 3. against `benches/python_baseline.py` (mcap, PIL/numpy, onnxruntime, rerun-sdk) side by side;
//! 4. peak RSS of `replay` on the demo and on the demo repeated ten times.
//!
//! `cargo bench --bench replay` (add `-- --quick` to skip 2 and the 10x memory run). Backend:
//! ONNX Runtime when found (`ESD_REPLAY_BACKEND=tract` for the embedded one).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use esd_core::cpu_clock::process_cpu_ns;
use esd_model::card::ModelCard;
use esd_model::{BackendKind, EngineOptions, ModelPaths};
use esd_pipeline::{FrameResult, Prepared, RunConfig};
use esd_report::report::{FrameReport, Report, RunSetup};
use esd_rerun::{Destination, RerunOptions, RerunSink};

#[path = "common/mod.rs"]
mod common;

fn backend() -> BackendKind {
    match std::env::var("ESD_REPLAY_BACKEND").as_deref() {
        Ok("tract") => BackendKind::Tract,
        _ => BackendKind::Auto,
    }
}

fn config(rec: &Path, models: ModelPaths, workers: usize) -> RunConfig {
    let mut cfg = RunConfig::new(vec![rec.to_path_buf()], models);
    cfg.engine = EngineOptions::default().with_backend(backend());
    cfg.workers = workers;
    cfg
}

/// Every stage alone, one thread: returns (ms per frame of the worker stages, of Rerun logging,
/// the results' stage breakdown).
fn stages_alone(
    rec: &Path,
    models: &ModelPaths,
    dir: &Path,
    frames: Option<u64>,
) -> (f64, f64, String) {
    let mut cfg = config(rec, models.clone(), 1);
    if let Some(n) = frames {
        cfg.assemble = cfg.assemble.with_range(
            None,
            Some(
                esd_recording::assemble::TimeBound::parse(&format!("{}", n as f64 / 10.0 - 0.05))
                    .unwrap(),
            ),
        );
    }
    let prepared = Prepared::new(cfg).unwrap();
    let mut results: Vec<FrameResult> = Vec::new();
    let stop = AtomicBool::new(false);
    let t = Instant::now();
    let totals = prepared
        .run::<esd_pipeline::Error>(
            &stop,
            |_| {},
            |r| {
                results.push(r.clone());
                Ok(())
            },
        )
        .unwrap();
    let n = totals.frames as f64;
    let s = totals.stages;
    let ms = |ns: u64| ns as f64 / 1e6 / n;
    let read_ms = totals.pool.read_ns as f64 / 1e6 / n;
    // Rerun encoding alone: the same results logged to a file and flushed; its cost is the
    // process's CPU time (the SDK's batcher and file-writer threads included).
    let _ = t;
    let cpu0_ns = process_cpu_ns();
    let mut sink =
        RerunSink::open(RerunOptions::new(Destination::File(dir.join("stages.rrd")))).unwrap();
    for r in &results {
        sink.log_frame(r).unwrap();
    }
    let frames = results.iter().map(FrameReport::of).collect();
    let report = Report::new(RunSetup::default(), &totals, frames, 1, None);
    sink.finish(&report, "", &[]).unwrap();
    let log_ms = (process_cpu_ns() - cpu0_ns) as f64 / 1e6 / n;
    let work_ms = (s.total_ns() + totals.pool.read_ns) as f64 / 1e6 / n;
    let breakdown = format!(
        "read {read_ms:.2}, decode {:.2}, preprocess {:.2}, trajectory {:.2}, confidence {:.2}, GT {:.2}, metrics {:.2}, log {log_ms:.2} ms/frame",
        ms(s.decode_ns),
        ms(s.preprocess_ns),
        ms(s.trajectory_ns),
        ms(s.confidence_ns),
        ms(s.gt_ns),
        ms(s.metrics_ns)
    );
    (work_ms, log_ms, breakdown)
}

/// End-to-end `replay` (the binary) frames/s, and its peak RSS in MiB.
fn replay(exe: &Path, rec: &Path, out: &Path, args: &[&str]) -> (f64, f64) {
    let report = out.with_extension("json");
    let status = Command::new(exe)
        .arg("replay")
        .arg(rec)
        .arg("-o")
        .arg(out)
        .arg("--report")
        .arg(&report)
        .args(args)
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .status()
        .expect("replay runs");
    assert!(status.success(), "replay failed");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (
        r["frames_per_s"].as_f64().unwrap(),
        r["peak_rss_mib"].as_f64().unwrap_or(f64::NAN),
    )
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let demo = root.join("recordings/demo.mcap");
    let exe = common::binary();
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let models = ModelPaths::in_dir(&root.join("models"));
    let engine = EngineOptions::default()
        .with_backend(backend())
        .resolve()
        .unwrap();
    let backend_arg = if engine.kind == BackendKind::Onnxruntime {
        "onnxruntime"
    } else {
        "tract"
    };
    println!("engine: {} ({cores} cores)", engine.name());

    // 1. Parallel efficiency on the demo.
    let (work_ms, log_ms, breakdown) = stages_alone(&demo, &models, dir.path(), None);
    let ceiling = cores as f64 * 1e3 / (work_ms + log_ms);
    let (fps, rss_demo) = replay(
        &exe,
        &demo,
        &dir.path().join("demo.rrd"),
        &["--backend", backend_arg, "--workers", &cores.to_string()],
    );
    println!("stages alone: {breakdown}");
    println!(
        "1. parallel efficiency: replay {fps:.1} frames/s, ceiling {ceiling:.1} frames/s ({cores} cores / {:.2} ms per frame): {:.2} of the ceiling (target >= 0.85)",
        work_ms + log_ms,
        fps / ceiling
    );

    // 3. The Python pipeline, side by side.
    let python = root.join(".venv/bin/python");
    if python.exists() {
        let out = Command::new(&python)
            .arg(root.join("benches/python_baseline.py"))
            .arg(&demo)
            .arg("--models")
            .arg(root.join("models"))
            .arg("-o")
            .arg(dir.path().join("python.rrd"))
            .output()
            .expect("python runs");
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text
            .lines()
            .rev()
            .find(|l| l.starts_with('{'))
            .unwrap_or("{}");
        let py: serde_json::Value = serde_json::from_str(line).unwrap_or_default();
        if let Some(py_fps) = py["frames_per_s"].as_f64() {
            let (fps_again, _) = replay(
                &exe,
                &demo,
                &dir.path().join("demo2.rrd"),
                &["--backend", backend_arg, "--workers", &cores.to_string()],
            );
            println!(
                "3. against Python: esd-replay {fps_again:.1} frames/s, Python baseline {py_fps:.1} frames/s (stages {}): {:.1}x (target >= 3x)",
                py["stages_s"],
                fps_again / py_fps
            );
        } else {
            println!(
                "3. the Python baseline failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    } else {
        println!("3. skipped: no .venv (run tests/python/setup.sh)");
    }

    if quick {
        println!("4. peak RSS, demo: {rss_demo:.1} MiB (10x skipped with --quick)");
        return;
    }
    // 2. RCMNet at 224, compute-bound.
    match std::env::var("ESD_REPLAY_RCMNET") {
        Ok(card) if engine.kind == BackendKind::Onnxruntime => {
            let frames = 40u64;
            // The model alone: one session per core, all running at once, on a real frame.
            let card_path = PathBuf::from(&card);
            let rcm_card = esd_model::card::ModelCard::load(&card_path).unwrap();
            if !matches!(rcm_card, ModelCard::Confidence(_)) {
                panic!("{card} is not a confidence model")
            }
            let input = common::input_for(&rcm_card, &common::demo_frame(&root));
            let model_fps = common::model_only_fps(&card_path, &engine, &input, cores, 1, 12);
            let end = format!("{}", frames as f64 / 10.0 - 0.05);
            let (fps, _) = replay(
                &exe,
                &demo,
                &dir.path().join("rcm.rrd"),
                &[
                    "--backend",
                    "onnxruntime",
                    "--workers",
                    &cores.to_string(),
                    "--confidence-model",
                    &card,
                    "--end",
                    &end,
                ],
            );
            println!(
                "2. RCMNet 224: replay {fps:.2} frames/s, the model alone {model_fps:.2} frames/s ({cores} sessions x 1 thread): {:.2} (target >= 0.90)",
                fps / model_fps
            );
        }
        _ => println!(
            "2. skipped: set ESD_REPLAY_RCMNET to rcmnet_224.json (training/export_rcmnet.py) with ONNX Runtime"
        ),
    }
    // 4. Peak RSS, demo against ten times the demo.
    let long = common::demo_x10(&root);
    let (fps10, rss_long) = replay(
        &exe,
        &long,
        &dir.path().join("long.rrd"),
        &["--backend", backend_arg, "--workers", &cores.to_string()],
    );
    println!(
        "4. peak RSS: demo {rss_demo:.1} MiB, 10x demo {rss_long:.1} MiB ({fps10:.1} frames/s): ratio {:.2} (target <= 1.10)",
        rss_long / rss_demo
    );
}
