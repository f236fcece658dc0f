//! The ONNX engines on models exported by PyTorch (`tests/fixtures/onnx/`, made by its
//! `make.py`): both load them and give PyTorch's numbers, both give the same numbers on the
//! default models, preprocessing matches PIL/numpy, and bad models are clear errors or events.
//!
//! ONNX Runtime is found as `esd-replay` finds it (ORT_DYLIB_PATH, or the `onnxruntime` wheel
//! in `.venv`, which these tests create through `tests/python/setup.sh` before looking, so the
//! first `cargo test` on a fresh machine tests it too). Without it (the set-up failed, or a
//! machine with no PyPI) these tests run the tract half only, unless `ESD_REPLAY_REQUIRE_ORT=1`
//! (as `.ci/run` sets) makes that a failure.

use crate::common;

use std::path::{Path, PathBuf};

use esd_image::resize_bilinear;
use esd_model::card::ModelCard;
use esd_model::preprocess::normalize_into;
use esd_model::{BackendKind, Engine, EngineOptions, InferenceError, Model};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/onnx")
        .join(name)
}

fn reference() -> Value {
    serde_json::from_slice(&std::fs::read(fixture("reference.json")).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn pattern() -> image::RgbImage {
    image::open(fixture("pattern.png")).unwrap().to_rgb8()
}

/// ONNX Runtime, when its library can be found (after the test environment with its wheel is
/// set up); `None` (and a note) otherwise.
fn onnxruntime() -> Option<Engine> {
    common::python();
    match EngineOptions::default()
        .with_backend(BackendKind::Onnxruntime)
        .resolve()
    {
        Ok(engine) => Some(engine),
        Err(e) => {
            assert!(
                std::env::var("ESD_REPLAY_REQUIRE_ORT").as_deref() != Ok("1"),
                "ONNX Runtime is required here (ESD_REPLAY_REQUIRE_ORT=1): {e}"
            );
            eprintln!("note: ONNX Runtime not found, its half of this test is skipped: {e}");
            None
        }
    }
}

/// A real frame of the demo recording's kind: the committed example frame.
fn demo_frame() -> image::RgbImage {
    image::open(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/demo-frame.png"))
        .unwrap()
        .to_rgb8()
}

fn engines() -> Vec<Engine> {
    let mut v = vec![Engine::tract()];
    v.extend(onnxruntime());
    v
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn card_input(card: &ModelCard, img: &image::RgbImage) -> (image::RgbImage, Vec<f32>) {
    let [_, _, h, w] = card.input_shape();
    let norm = match card {
        ModelCard::Trajectory(c) => c.normalization.clone(),
        ModelCard::Confidence(c) => c.normalization.clone(),
    };
    let resized = resize_bilinear(img, w as u32, h as u32);
    let mut t = vec![0.0; 3 * w * h];
    normalize_into(&resized, &norm, &mut t);
    (resized, t)
}

#[test]
fn preprocessing_matches_pil_and_numpy() {
    let r = reference();
    let img = pattern();
    for name in ["tiny_trajectory", "tiny_confidence"] {
        let card = ModelCard::load(&fixture(&format!("{name}.json"))).unwrap();
        let (resized, tensor) = card_input(&card, &img);
        let want_rgb: Vec<i32> = r["inputs"][name]["resized_rgb_hwc"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap() as i32)
            .collect();
        let diff = resized
            .as_raw()
            .iter()
            .zip(&want_rgb)
            .map(|(a, b)| (i32::from(*a) - b).abs())
            .max()
            .unwrap();
        assert!(
            diff <= 1,
            "{name}: resized pixels differ from PIL's bilinear by {diff}"
        );
        let exact = resized
            .as_raw()
            .iter()
            .zip(&want_rgb)
            .filter(|(a, b)| i32::from(**a) == **b)
            .count();
        assert!(
            exact * 10 >= want_rgb.len() * 7,
            "{name}: only {exact} of {} pixels equal PIL's",
            want_rgb.len()
        );
        let want = floats(&r["inputs"][name]["tensor"]);
        let d = max_abs_diff(&tensor, &want);
        assert!(
            d <= 1.0 / 255.0 / 0.224 + 1e-5,
            "{name}: tensor differs by {d}"
        );
        // From PIL's own pixels the normalisation agrees within 1e-6.
        let pil = image::RgbImage::from_raw(
            resized.width(),
            resized.height(),
            want_rgb.iter().map(|v| *v as u8).collect(),
        )
        .unwrap();
        let mut t = vec![0.0; tensor.len()];
        let norm = match &card {
            ModelCard::Trajectory(c) => &c.normalization,
            ModelCard::Confidence(c) => &c.normalization,
        };
        normalize_into(&pil, norm, &mut t);
        assert!(
            max_abs_diff(&t, &want) < 1e-5,
            "{name}: normalisation differs"
        );
    }
    // The default models' sizes: sums and samples of numpy's tensors.
    for (name, card) in [
        ("trajectory_128", "trajectory.json"),
        ("confidence_224", "confidence.json"),
    ] {
        let card = ModelCard::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("models")
                .join(card),
        )
        .unwrap();
        let [_, _, h, w] = card.input_shape();
        let want = &r["inputs"][name];
        let (resized, tensor) = card_input(&card, &img);
        let sum: u64 = resized.as_raw().iter().map(|v| u64::from(*v)).sum();
        let want_sum = want["resized_rgb_sum"].as_u64().unwrap();
        assert!(
            sum.abs_diff(want_sum) * 1000 < want_sum,
            "{name}: pixel sum {sum} vs {want_sum}"
        );
        for s in want["samples"].as_array().unwrap() {
            let (c, y, x) = (
                s["c"].as_u64().unwrap() as usize,
                s["y"].as_u64().unwrap() as usize,
                s["x"].as_u64().unwrap() as usize,
            );
            let got = tensor[c * w * h + y * w + x];
            let v = s["value"].as_f64().unwrap() as f32;
            assert!(
                (got - v).abs() <= 0.0176,
                "{name} c{c} y{y} x{x}: {got} vs {v}"
            );
        }
    }
}

#[test]
fn pytorch_exported_models_load_and_give_pytorchs_numbers_on_every_engine() {
    let r = reference();
    let traj_in = floats(&r["inputs"]["tiny_trajectory"]["tensor"]);
    let stacked: Vec<f32> = traj_in
        .iter()
        .chain(&traj_in)
        .chain(&traj_in)
        .copied()
        .collect();
    let conf_in = floats(&r["inputs"]["tiny_confidence"]["tensor"]);
    for engine in engines() {
        let mut t = Model::load(&fixture("tiny_trajectory.json"), &engine).unwrap();
        assert_eq!(t.backend_name(), engine.name());
        let got = t.run(&stacked).unwrap();
        let d = max_abs_diff(&got, &floats(&r["outputs"]["tiny_trajectory"]["points"]));
        assert!(
            d < 3e-5,
            "{}: trajectory differs from PyTorch by {d}",
            engine.name()
        );
        let mut c = Model::load(&fixture("tiny_confidence.json"), &engine).unwrap();
        let got = c.run(&conf_in).unwrap();
        let d = max_abs_diff(
            &got,
            &floats(&r["outputs"]["tiny_confidence"]["confidence"]),
        );
        assert!(
            d < 3e-5,
            "{}: confidence differs from PyTorch by {d}",
            engine.name()
        );
        eprintln!("{}: PyTorch fixtures match", engine.name());
    }
}

/// Catches a session setting that breaks the session: the CPU arena turned off (through `ort`'s
/// CPU execution provider: a failing registration fails the load), or a
/// setting that changes the numbers rather than the speed. Every setting the settings study
/// varies loads the default confidence model and gives the default settings' outputs.
#[test]
fn every_onnxruntime_setting_loads_and_gives_the_same_numbers() {
    use esd_model::onnxruntime::{Optimization, OrtSettings};
    let Some(ort) = onnxruntime() else { return };
    let card = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/confidence.json");
    let frame = demo_frame();
    let mut default = Model::load(&card, &ort).unwrap();
    let (_, input) = card_input(&default.card, &frame);
    let want = default.run(&input).unwrap();
    let base = OrtSettings::default();
    let optimisations = [
        Optimization::Disable,
        Optimization::Basic,
        Optimization::Extended,
        Optimization::Layout,
    ];
    let variants = optimisations
        .into_iter()
        .map(|o| base.with_optimization(o))
        .chain([
            base.with_cpu_arena(false),
            base.with_memory_pattern(false),
            base.with_spinning(false),
        ]);
    for settings in variants {
        let mut engine = ort.clone();
        engine.ort = settings;
        engine.intra_threads = 2;
        let mut model = Model::load(&card, &engine)
            .unwrap_or_else(|e| panic!("{settings:?} does not load: {e}"));
        let got = model.run(&input).unwrap();
        // Fusions reorder float sums: measured up to ~1e-4 on outputs up to ~300.
        let d = max_abs_diff(&want, &got);
        assert!(d <= 1e-3, "{settings:?}: outputs differ by {d}");
    }
}

#[test]
fn both_engines_give_the_same_numbers_on_the_default_models() {
    let Some(ort) = onnxruntime() else { return };
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let frame = demo_frame();
    for name in ["trajectory.json", "confidence.json"] {
        let mut a = Model::load(&models.join(name), &Engine::tract()).unwrap();
        let mut b = Model::load(&models.join(name), &ort).unwrap();
        let (_, one) = card_input(&a.card, &frame);
        let input: Vec<f32> = one
            .iter()
            .cycle()
            .take(a.card.input_shape().iter().product())
            .copied()
            .collect();
        let (x, y) = (a.run(&input).unwrap(), b.run(&input).unwrap());
        let d = max_abs_diff(&x, &y);
        let range = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        eprintln!(
            "{name}: tract vs onnxruntime max abs difference {d:.3e} (outputs up to {range:.1})"
        );
        // Measured: 3.8e-6 (trajectory, outputs up to 78) and 1.2e-4 (confidence, up to 306),
        // about 5e-8 and 4e-7 of the range: 1e-5 of the range leaves another CPU or ONNX
        // Runtime version an order of magnitude, and still catches a wrong input layout, a
        // missing normalisation or a different opset semantics.
        assert!(d <= 1e-5 * range.max(1.0), "{name}: engines differ by {d}");
    }
}

#[test]
fn a_card_graph_mismatch_and_a_truncated_model_are_clear_errors_on_every_engine() {
    for engine in engines() {
        let err = Model::load(&fixture("mismatch.json"), &engine)
            .err()
            .expect("mismatch loads")
            .to_string();
        assert!(
            err.contains("card does not match the graph") && err.contains("56"),
            "{}: {err}",
            engine.name()
        );
        let err = Model::load(&fixture("truncated.json"), &engine)
            .err()
            .expect("truncated loads")
            .to_string();
        assert!(err.contains("truncated.onnx"), "{}: {err}", engine.name());
        // The card of one task where the other is needed.
        let paths = esd_model::ModelPaths {
            trajectory: fixture("tiny_confidence.json"),
            confidence: fixture("tiny_confidence.json"),
        };
        let err = esd_model::ModelPair::load(&paths, &engine)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("a trajectory model is needed"), "{err}");
    }
}

#[test]
fn a_nan_output_is_an_inference_error_on_every_engine() {
    let conf_in = floats(&reference()["inputs"]["tiny_confidence"]["tensor"]);
    for engine in engines() {
        let mut m = Model::load(&fixture("nan_confidence.json"), &engine).unwrap();
        assert_eq!(
            m.run(&conf_in),
            Err(InferenceError::NonFinite {
                count: 784,
                total: 784
            }),
            "{}",
            engine.name()
        );
    }
}

#[test]
fn onnxruntime_without_a_library_is_a_clear_error() {
    // A library path that is no ONNX Runtime (tested in-process only when ORT was not loaded
    // yet by another test in this binary: the process keeps the first library).
    use esd_model::ModelError;
    let err = esd_model::onnxruntime::library_version(&fixture("pattern.png")).unwrap_err();
    assert!(
        matches!(&err, ModelError::LibraryLoad { path, .. } if path.ends_with("pattern.png")),
        "{err}"
    );
    assert!(err.to_string().contains("cannot load"), "{err}");
}
