//! Per-frame latency and frames/s of each model on each engine (1 and 2 intra-op threads), and of
//! the exported RCMNet at 224 on ONNX Runtime when `ESD_REPLAY_RCMNET=path/rcmnet_224.json` is set
//! (`training/export_rcmnet.py`). Inputs are real preprocessed demo frames.
//!
//! Then the ONNX Runtime settings study: each model with each graph optimisation level, without
//! the CPU arena, without the memory pattern, with two intra-op threads spinning or not, and the
//! throughput of two one-thread sessions running at once (the replay's 2 workers) against one
//! session with two threads (`-- --settings-only` skips the first table).
//!
//! `cargo bench --bench models` (ONNX Runtime from ORT_DYLIB_PATH or the `.venv` wheel).

use std::path::{Path, PathBuf};
use std::time::Instant;

use esd_model::card::ModelCard;
use esd_model::onnxruntime::{Optimization, OrtSettings};
use esd_model::{BackendKind, Engine, EngineOptions, Model};

#[path = "common/mod.rs"]
mod common;
use common::{demo_frame, input_for};

/// Median milliseconds per run over `runs` runs (after 3 warm-up runs).
fn time(model: &mut Model, input: &[f32], runs: usize) -> f64 {
    for _ in 0..3 {
        model.run(input).expect("the model runs");
    }
    let mut ms: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            model.run(input).expect("the model runs");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    ms[ms.len() / 2]
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let frame = demo_frame(root);
    let mut cards: Vec<(String, PathBuf, usize)> = vec![
        (
            "trajectory (BC CNN-MLP, 3x128x128)".into(),
            root.join("models/trajectory.json"),
            200,
        ),
        (
            "confidence (enc-dec, 224x224)".into(),
            root.join("models/confidence.json"),
            100,
        ),
    ];
    // One card or several, `:`-separated (e.g. the float32 and int8 exports).
    for p in std::env::var("ESD_REPLAY_RCMNET")
        .iter()
        .flat_map(|v| v.split(':'))
    {
        let file = Path::new(p)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned());
        let label = format!("RCMNet ViT-B/14 ({})", file.unwrap_or_default());
        cards.push((label, PathBuf::from(p), 10));
    }
    let ort = EngineOptions::default()
        .with_backend(BackendKind::Onnxruntime)
        .resolve();
    if let Err(e) = &ort {
        eprintln!("ONNX Runtime not found ({e}): tract only");
    }
    if std::env::args().any(|a| a == "--settings-only") {
        match &ort {
            Ok(engine) => settings_study(&cards, engine),
            Err(e) => eprintln!("no settings study without ONNX Runtime ({e})"),
        }
        return;
    }
    println!("| model | engine | threads | ms/frame (median) | frames/s |");
    println!("|---|---|---|---|---|");
    let mut ratios = Vec::new();
    for (name, card, runs) in &cards {
        let is_rcmnet = name.starts_with("RCMNet");
        let mut engines: Vec<(Engine, usize)> = Vec::new();
        if !is_rcmnet {
            engines.push((Engine::tract(), 1));
        }
        if let Ok(engine) = &ort {
            for threads in [1, 2] {
                let mut e = engine.clone();
                e.intra_threads = threads;
                engines.push((e, threads));
            }
        }
        let mut tract_ms = None;
        for (engine, threads) in engines {
            let mut model = Model::load(card, &engine).expect("the model loads");
            let input = input_for(&model.card, &frame);
            let ms = time(&mut model, &input, *runs);
            println!(
                "| {name} | {} | {threads} | {ms:.2} | {:.1} |",
                engine.name(),
                1e3 / ms
            );
            if engine.kind == BackendKind::Tract {
                tract_ms = Some(ms);
            } else if threads == 1
                && let Some(t) = tract_ms
            {
                ratios.push(format!(
                    "{name}: onnxruntime is {:.1}x tract (1 thread)",
                    t / ms
                ));
            }
        }
    }
    for r in ratios {
        println!("{r}");
    }
    if let Ok(engine) = &ort {
        settings_study(&cards, engine);
    }
}

/// The ONNX Runtime settings study (see the module's doc).
fn settings_study(cards: &[(String, PathBuf, usize)], ort: &Engine) {
    println!();
    println!("| model | setting | intra-op threads | ms/frame (median) | vs the default |");
    println!("|---|---|---|---|---|");
    let default = OrtSettings::default();
    let frame = demo_frame(Path::new(env!("CARGO_MANIFEST_DIR")));
    for (name, card, runs) in cards {
        let input = input_for(&ModelCard::load(card).expect("the card loads"), &frame);
        let variants: Vec<(String, OrtSettings, usize)> = [
            Optimization::All,
            Optimization::Layout,
            Optimization::Extended,
            Optimization::Basic,
            Optimization::Disable,
        ]
        .into_iter()
        .map(|o| {
            (
                format!("optimisation {o:?}"),
                default.with_optimization(o),
                1,
            )
        })
        .chain([
            ("no CPU arena".to_string(), default.with_cpu_arena(false), 1),
            (
                "no memory pattern".to_string(),
                default.with_memory_pattern(false),
                1,
            ),
            ("spinning".to_string(), default.with_spinning(true), 2),
            ("no spinning".to_string(), default.with_spinning(false), 2),
        ])
        .collect();
        let mut base_ms = None;
        for (setting, settings, threads) in variants {
            let mut engine = ort.clone();
            engine.ort = settings;
            engine.intra_threads = threads;
            let mut model = Model::load(card, &engine).expect("the model loads");
            let ms = time(&mut model, &input, *runs);
            let base = *base_ms.get_or_insert(ms);
            println!(
                "| {name} | {setting} | {threads} | {ms:.2} | {:.2}x |",
                ms / base
            );
        }
        let runs = (*runs).max(20);
        let parallel = common::model_only_fps(card, ort, &input, 2, 1, runs);
        let threaded = common::model_only_fps(card, ort, &input, 1, 2, 2 * runs);
        println!(
            "{name}: 2 sessions x 1 thread at once {parallel:.1} frames/s, 1 session x 2 threads \
             {threaded:.1} frames/s ({:.2}x)",
            parallel / threaded
        );
    }
}
