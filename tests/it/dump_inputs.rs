//! `eval --dump-inputs`: the models' input tensors as `.npy`, read back by numpy (the
//! calibration set of `training/quantize.py`).

use crate::common;

use common::{bin, demo, python_script, repo_root, run_ok};
use esd_recording::messages::{ImageMsg, ImagePayload, Message};

/// Catches a dump that numpy cannot read (a bad header), the wrong shapes or dtype, values not
/// normalised as the cards say (they must be whole 0..255 levels once de-normalised), and context
/// planes that are not the frames they stand for (each context triple equals the current-frame
/// triple of the frame one or two seconds earlier).
#[test]
fn dumped_inputs_are_what_the_models_see_context_triples_included() {
    let dir = tempfile::tempdir().unwrap();
    let dump = dir.path().join("inputs");
    // The first 4.05 s of the demo (10 fps): 41 frames, context 1 s and 2 s back.
    run_ok(
        bin()
            .args(["eval"])
            .arg(demo())
            .args(["--end", "4.05", "--backend", "tract", "--workers", "2"])
            .arg("--dump-inputs")
            .arg(&dump),
    );
    let models = repo_root().join("models");
    let out = python_script(
        "check_npy_inputs.py",
        &[
            dump.as_os_str(),
            models.join("trajectory.json").as_os_str(),
            models.join("confidence.json").as_os_str(),
            "10".as_ref(),
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (c, t) = (&v["confidence"], &v["trajectory"]);
    assert_eq!(c["files"], 41, "{v}");
    assert_eq!(t["files"], 41, "{v}");
    assert_eq!(c["shapes"], serde_json::json!(["[1, 3, 224, 224]"]), "{v}");
    assert_eq!(t["shapes"], serde_json::json!(["[1, 9, 128, 128]"]), "{v}");
    assert_eq!(c["dtypes"], serde_json::json!(["float32"]), "{v}");
    for task in [c, t] {
        assert!(task["off_level"].as_f64().unwrap() < 1e-3, "{v}");
    }
    // Frames 10..40 have their 1 s context, 20..40 also the 2 s one: 31 + 21 triples.
    assert_eq!(t["context_checked"], 52, "{v}");
    assert_eq!(t["context_diff"].as_f64().unwrap(), 0.0, "{v}");
}

/// Catches the models fed a full-size decode of a large JPEG (the cost the scaled decode removes),
/// a reduction that does not cover the model's input (1/8 of 1300x1024 is 163x128, too small
/// for 224x224), or libjpeg's output mishandled (rows, channels). PIL decodes the same JPEG with
/// libjpeg-turbo's DCT scaling (`draft`) and resizes it; the input must match that within a
/// level, and not the full decode (which differs by up to ~14 levels on this frame).
#[test]
fn a_1300x1024_jpeg_reaches_the_models_decoded_at_a_quarter_by_libjpeg() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("big.mcap");
    // common::synth's small defaults, overridden (later flags win).
    common::synth(
        &rec,
        &["--frames", "3", "--size", "1300x1024", "--seed", "5"],
    );
    let dump = dir.path().join("inputs");
    run_ok(
        bin()
            .arg("eval")
            .arg(&rec)
            .args(["--backend", "tract", "--workers", "1"])
            .arg("--dump-inputs")
            .arg(&dump),
    );
    let jpeg = common::decode_all(&rec)
        .into_iter()
        .find_map(|(_, _, m)| match m {
            Message::Image(ImageMsg {
                payload: ImagePayload::Compressed { data, .. },
                ..
            }) => Some(data),
            _ => None,
        })
        .expect("the first frame's JPEG");
    let jpeg_path = dir.path().join("frame0.jpg");
    std::fs::write(&jpeg_path, jpeg).unwrap();
    let card = repo_root().join("models/confidence.json");
    let out = python_script(
        "check_reduced_inputs.py",
        &[
            jpeg_path.as_os_str(),
            dump.join("confidence/000000.npy").as_os_str(),
            card.as_os_str(),
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["draft_size"], serde_json::json!([325, 256]), "{v}");
    let (reduced, full) = (&v["reduced"], &v["full"]);
    assert!(reduced["max"].as_f64().unwrap() <= 1.0, "{v}");
    assert!(reduced["mean"].as_f64().unwrap() < 0.2, "{v}");
    // The frame tells the two decodes apart (else the assertions above prove nothing).
    assert!(full["max"].as_f64().unwrap() >= 4.0, "{v}");
}
