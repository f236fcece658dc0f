//! Model cards, preprocessing and the mock engine (the ONNX engines are tested on the
//! PyTorch-exported fixtures in `tests/it/backends.rs`).

use std::path::Path;

use esd_model::card::{ModelCard, Normalization, TensorSpec};
use esd_model::mock::MockBackend;
use esd_model::preprocess::{normalize_into, stacked_input, to_image_px};
use esd_model::{Engine, InferenceError, Model};

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const TRAJECTORY: &str = r#"{"task": "trajectory", "name": "t", "input": "frames", "output": "points", "frames": 3,
  "frame_interval_s": 1.0, "height": 32, "width": 32, "layout": "frames_on_channels_oldest_first",
  "normalization": {"scale": 0.00392156862745098, "mean": [0.5, 0.5, 0.5], "std": [0.25, 0.25, 0.25]},
  "points": 6, "coordinates": "model_input_pixels"}"#;

const CONFIDENCE: &str = r#"{"task": "confidence", "input": "image", "output": "confidence", "height": 28, "width": 28,
  "normalization": {"scale": 0.00392156862745098, "mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225]}, "scale": 255}"#;

#[test]
fn cards_parse_and_state_their_tensor_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let t = ModelCard::load(&write(dir.path(), "t.json", TRAJECTORY)).unwrap();
    assert_eq!(t.input_shape(), [1, 9, 32, 32]);
    assert_eq!(t.output_shape(), vec![1, 6, 2]);
    let c = ModelCard::load(&write(dir.path(), "c.json", CONFIDENCE)).unwrap();
    assert_eq!(c.input_shape(), [1, 3, 28, 28]);
    assert_eq!(c.output_shape(), vec![1, 1, 28, 28]);
    assert_eq!(
        ModelCard::onnx_path(Path::new("models/c.json")),
        Path::new("models/c.onnx")
    );
}

#[test]
fn bad_cards_and_missing_models_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (r#"{"task": "segmentation"}"#, "invalid model card"),
        (
            &TRAJECTORY.replace("\"height\": 32", "\"height\": 0"),
            "height must be at least 1, not 0",
        ),
        (
            &CONFIDENCE.replace("[0.229, 0.224, 0.225]", "[0.229, 0.0, 0.225]"),
            "normalization.std must hold 3 positive numbers",
        ),
        ("{", "invalid model card"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let err = ModelCard::load(&write(dir.path(), &format!("{i}.json"), text))
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{err}");
    }
    let card = write(dir.path(), "alone.json", CONFIDENCE);
    let err = Model::load(&card, &Engine::tract())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("model file not found"), "{err}");
    let err = ModelCard::load(&dir.path().join("absent.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("absent.json"), "{err}");
}

#[test]
fn graph_checks_name_rank_size_and_dtype() {
    let dir = tempfile::tempdir().unwrap();
    let c = ModelCard::load(&write(dir.path(), "c.json", CONFIDENCE)).unwrap();
    let spec = |name: &str, shape: &[Option<usize>], f32: bool| TensorSpec {
        name: name.into(),
        shape: shape.to_vec(),
        is_f32: f32,
    };
    let good_in = spec("image", &[Some(1), Some(3), Some(28), Some(28)], true);
    let good_out = spec("confidence", &[Some(1), Some(1), Some(28), Some(28)], true);
    assert!(c.check_graph(&good_in, &good_out).is_ok());
    // A symbolic batch is fine.
    assert!(
        c.check_graph(
            &spec("image", &[None, Some(3), Some(28), Some(28)], true),
            &good_out
        )
        .is_ok()
    );
    for (input, output, needle) in [
        (
            spec("x", &[Some(1), Some(3), Some(28), Some(28)], true),
            good_out.clone(),
            "named \"x\"",
        ),
        (
            spec("image", &[Some(1), Some(3), Some(32), Some(32)], true),
            good_out.clone(),
            "[1, 3, 32, 32]",
        ),
        (
            spec("image", &[Some(3), Some(28), Some(28)], true),
            good_out.clone(),
            "the card needs",
        ),
        (
            good_in.clone(),
            spec("confidence", &[Some(1), Some(1), Some(28), Some(28)], false),
            "not float32",
        ),
    ] {
        let err = c.check_graph(&input, &output).unwrap_err();
        assert!(err.to_string().contains(needle), "{err}");
    }
}

#[test]
fn normalisation_is_scale_then_mean_and_std_per_rgb_plane() {
    let norm = Normalization {
        scale: 1.0 / 255.0,
        mean: [0.485, 0.456, 0.406],
        std: [0.229, 0.224, 0.225],
    };
    let img = image::RgbImage::from_fn(2, 1, |x, _| {
        if x == 0 {
            image::Rgb([255, 0, 51])
        } else {
            image::Rgb([0, 255, 102])
        }
    });
    let mut out = vec![0.0; 6];
    normalize_into(&img, &norm, &mut out);
    let expect = |v: f32, c: usize| (v / 255.0 - norm.mean[c]) / norm.std[c];
    let want = [
        expect(255.0, 0),
        expect(0.0, 0),
        expect(0.0, 1),
        expect(255.0, 1),
        expect(51.0, 2),
        expect(102.0, 2),
    ];
    for (o, w) in out.iter().zip(want) {
        assert!((o - w).abs() < 1e-5, "{o} vs {w}");
    }
    // Frames stack on channels, oldest first.
    let a = image::RgbImage::from_pixel(4, 4, image::Rgb([0, 0, 0]));
    let b = image::RgbImage::from_pixel(4, 4, image::Rgb([255, 255, 255]));
    let s = stacked_input(&[&a, &b], 2, 2, &norm);
    assert_eq!(s.len(), 2 * 3 * 4);
    assert!((s[0] - expect(0.0, 0)).abs() < 1e-5 && (s[12] - expect(255.0, 0)).abs() < 1e-5);
}

#[test]
fn predictions_map_back_to_image_pixels() {
    let p = to_image_px(&[[64.0, 32.0], [128.0, 128.0]], 128, 128, 1300, 1024);
    assert_eq!(p, vec![[650.0, 256.0], [1300.0, 1024.0]]);
}

#[test]
fn the_mock_is_deterministic_and_its_nan_output_is_an_inference_error() {
    let dir = tempfile::tempdir().unwrap();
    let card = ModelCard::load(&write(dir.path(), "t.json", TRAJECTORY)).unwrap();
    let input: Vec<f32> = (0..9 * 32 * 32).map(|i| (i % 17) as f32 / 17.0).collect();
    let mut m = Model::with_backend(card.clone(), Box::new(MockBackend::new(card.clone())));
    let a = m.run(&input).unwrap();
    assert_eq!(a.len(), 12);
    assert_eq!(a, m.run(&input).unwrap());
    let other: Vec<f32> = input.iter().map(|v| v + 1.0).collect();
    assert_ne!(a, m.run(&other).unwrap());
    let mut nan = Model::with_backend(
        card.clone(),
        Box::new(MockBackend::new(card).with_nan(true)),
    );
    assert_eq!(
        nan.run(&input),
        Err(InferenceError::NonFinite {
            count: 12,
            total: 12
        })
    );
    assert!(matches!(
        m.run(&input[..10]),
        Err(InferenceError::Backend { .. })
    ));
}

/// Defect: the confidence metrics ignored the card's `scale` — MAE/MSE/IoU compared the raw
/// output with 255·GT, so a model regressing 0..1 (`scale: 1`) scored as if it predicted almost
/// nothing. The same weights with and without the x255 (PyTorch-exported) must score the same.
#[test]
fn a_model_regressing_0_to_1_is_scored_like_its_0_to_255_twin() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixtures = root.join("tests/fixtures/onnx");
    let dir = tempfile::tempdir().unwrap();
    let eval = |confidence: &str| -> serde_json::Value {
        let json = dir.path().join(format!("{confidence}.json"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_esd-replay"))
            .arg("eval")
            .arg(root.join("recordings/demo.mcap"))
            .args(["--end", "6", "--backend", "tract", "--workers", "2"])
            .arg("--trajectory-model")
            .arg(fixtures.join("tiny_trajectory.onnx"))
            .arg("--confidence-model")
            .arg(fixtures.join(format!("{confidence}.onnx")))
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap()
    };
    let (on_255, on_unit) = (eval("tiny_confidence"), eval("unit_confidence"));
    let scored = |r: &serde_json::Value| -> Vec<(f64, f64, f64)> {
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|f| {
                let c = f.get("confidence")?;
                Some((c["mae"].as_f64()?, c["mse"].as_f64()?, c["iou"].as_f64()?))
            })
            .collect()
    };
    let (a, b) = (scored(&on_255), scored(&on_unit));
    assert!(a.len() >= 5, "annotated frames: {}", a.len());
    assert_eq!(a.len(), b.len());
    for ((mae_a, mse_a, iou_a), (mae_b, mse_b, iou_b)) in a.iter().zip(&b) {
        assert!(
            (mae_a - mae_b).abs() <= 1e-3 * mae_a.max(1.0),
            "MAE {mae_a} vs {mae_b}"
        );
        assert!(
            (mse_a - mse_b).abs() <= 1e-3 * mse_a.max(1.0),
            "MSE {mse_a} vs {mse_b}"
        );
        assert_eq!(iou_a, iou_b);
    }
    // The tip confidence (0..1) was already scaled by the card: it agrees too.
    let tips = |r: &serde_json::Value| -> Vec<f64> {
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|f| f["tip_confidence"].as_f64())
            .collect()
    };
    for (x, y) in tips(&on_255).iter().zip(tips(&on_unit)) {
        assert!((x - y).abs() < 1e-4, "{x} vs {y}");
    }
}
