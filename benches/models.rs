//! Per-frame latency and frames/s of each model on each engine (1 and 2 intra-op threads), and of
//! the exported RCMNet at 224 on ONNX Runtime when `ESD_REPLAY_RCMNET=path/rcmnet_224.json` is set
//! (`training/export_rcmnet.py`). Inputs are real preprocessed demo frames.
//!
//! `cargo bench --bench models` (ONNX Runtime from ORT_DYLIB_PATH or the `.venv` wheel).

use std::path::{Path, PathBuf};
use std::time::Instant;

use esd_replay::model::card::ModelCard;
use esd_replay::model::preprocess::{normalize_into, resize_bilinear};
use esd_replay::model::{BackendKind, Engine, EngineOptions, Model};

fn input_for(card: &ModelCard, frame: &image::RgbImage) -> Vec<f32> {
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
    let frame = image::open(root.join("docs/demo-frame.png"))
        .expect("docs/demo-frame.png")
        .to_rgb8();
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
    if let Ok(p) = std::env::var("ESD_REPLAY_RCMNET") {
        cards.push(("RCMNet ViT-B/14 at 224".into(), PathBuf::from(p), 10));
    }
    let ort = EngineOptions::default()
        .with_backend(BackendKind::Onnxruntime)
        .resolve();
    if let Err(e) = &ort {
        eprintln!("ONNX Runtime not found ({e}): tract only");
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
}
