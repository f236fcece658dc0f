//! The review workflow (issue #13 items 1-3): events joined into episodes with exact bounds, in
//! the report and in the `.rrd` (read back by the official rerun-sdk); the worst frames listed
//! with their frames; A/B comparison of two model pairs on the same frames.

use crate::common;

use std::path::{Path, PathBuf};

use common::{bin, metrics_of, read_json, rrd_contents, rrd_contents_on, rrd_rows, run_ok};
use esd_recording::codec::{Unsupported, encode};
use esd_recording::messages::{ImageMsg, ImagePayload, Message};
use esd_recording::profile::WireEncoding;
use esd_recording::source::{ChannelMeta, SchemaRegistry};
use serde_json::Value;

/// 10 fps: the frames of the synthetic recordings below are 100 ms apart.
const FRAMES: u64 = 60;

/// The frames made black (the mock confidence model gives ~0.17 at the knife tip there, below
/// the default 0.3; every other frame is white, ~0.85). 9 -> 12 is 0.3 s: one episode with the
/// default 0.5 s gap; 12 -> 30 is 1.8 s: a new one; 33 -> 40 is 0.7 s: a new one.
const DARK: &[u64] = &[5, 6, 7, 8, 9, 12, 13, 30, 31, 32, 33, 40, 59];

fn uniform_png(value: u8, w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_pixel(w, h, image::Rgb([value; 3]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// A synthetic recording (tips, camera, annotations every second) whose frames are replaced by
/// uniform images: black on the `dark` frames, white on the others. Written with the official
/// Rust `mcap` writer; every other message is copied as recorded.
fn recording_with_dark_frames(dir: &Path, dark: &[u64]) -> PathBuf {
    let synth = dir.join("synth.mcap");
    run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(&synth)
            .args(["--frames", &FRAMES.to_string(), "--fps", "10"])
            .args(["--size", "160x128", "--seed", "5", "--annotate-every", "1"]),
    );
    let out = dir.join("dark.mcap");
    let bytes = std::fs::read(&synth).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(
            std::fs::File::create(&out).unwrap(),
        ))
        .unwrap();
    let mut registry = SchemaRegistry::default();
    let mut frame = 0u64;
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let mut msg = msg.unwrap();
        let schema = msg.channel.schema.as_ref();
        let channel = ChannelMeta {
            id: msg.channel.id,
            topic: msg.channel.topic.clone(),
            schema_id: schema.map_or(0, |s| s.id),
            schema_name: schema.map_or_else(String::new, |s| s.name.clone()),
            schema_encoding: schema.map_or_else(String::new, |s| s.encoding.clone()),
            schema_data: schema.map_or_else(|| Vec::new().into(), |s| s.data.to_vec().into()),
            message_encoding: msg.channel.message_encoding.clone(),
            metadata: msg.channel.metadata.clone(),
        };
        let decoded = match registry.decoder(&channel) {
            Ok(d) => Some(d.decode(&msg.data).unwrap()),
            Err(Unsupported::UnknownSchema) => None,
            Err(Unsupported::Invalid(why)) => panic!("{why}"),
        };
        if let Some(Message::Image(img)) = decoded {
            let value = if dark.contains(&frame) { 0 } else { 255 };
            let new = Message::Image(ImageMsg {
                stamp_ns: img.stamp_ns,
                frame_id: img.frame_id.clone(),
                payload: ImagePayload::Compressed {
                    format: "png".into(),
                    data: uniform_png(value, 160, 128),
                },
            });
            msg.data = encode(&new, WireEncoding::Protobuf).unwrap().into();
            frame += 1;
        }
        w.write(&msg).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(frame, FRAMES);
    out
}

fn episodes_of(report: &Value, kind: &str) -> Vec<(u64, u64, u64)> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == kind)
        .map(|e| {
            (
                e["start_frame"].as_u64().unwrap(),
                e["end_frame"].as_u64().unwrap(),
                e["frames"].as_u64().unwrap(),
            )
        })
        .collect()
}

/// Catches: one event per frame instead of episodes, wrong bounds (gap not joined, or joined
/// past `--episode-gap`), episodes missing from the `.rrd` or logged at the wrong frame, and
/// per-frame events or metrics lost on the way.
#[test]
fn low_confidence_runs_become_episodes_with_exact_bounds_in_the_report_and_the_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let rec = recording_with_dark_frames(dir.path(), DARK);
    let (rrd, report) = (dir.path().join("out.rrd"), dir.path().join("report.json"));
    run_ok(
        bin()
            .arg("replay")
            .arg(&rec)
            .args(["--backend", "mock", "--workers", "2", "-o"])
            .arg(&rrd)
            .arg("--report")
            .arg(&report),
    );
    let r = read_json(&report);
    assert_eq!(r["frames_total"], FRAMES);
    // The precondition: the tip is low on exactly the dark frames, per frame as before.
    let low: Vec<u64> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| {
            f["events"]
                .as_array()
                .is_some_and(|e| e.iter().any(|e| e["kind"] == "tip_low_confidence"))
        })
        .map(|f| f["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(
        low, DARK,
        "the mock's tip confidence does not follow the frames"
    );
    assert_eq!(r["event_frames"]["tip_low_confidence"], DARK.len());
    // default gap 0.5 s: 5-13 joined over 10, 11 (0.3 s); 30-33; 40 alone (0.7 s after 33); 59
    let want = [(5, 13, 7), (30, 33, 4), (40, 40, 1), (59, 59, 1)];
    assert_eq!(episodes_of(&r, "tip_low_confidence"), want);
    let first = r["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "tip_low_confidence")
        .unwrap();
    let ns = |f: u64| r["frames"][f as usize]["log_time_ns"].as_u64().unwrap();
    assert_eq!(first["start_ns"].as_u64(), Some(ns(5)));
    assert_eq!(first["end_ns"].as_u64(), Some(ns(13)));
    let worst = first["worst"].as_f64().unwrap();
    let lowest = (5..=13)
        .filter_map(|f| r["frames"][f]["tip_confidence"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(worst, lowest);

    // The .rrd: one TextLog row per episode at its start frame, and the 0/1 curve.
    let contents = rrd_contents(&rrd, &[]);
    let episodes = r["events"].as_array().unwrap();
    let mut starts: Vec<u64> = episodes
        .iter()
        .map(|e| e["start_frame"].as_u64().unwrap())
        .collect();
    starts.sort();
    let mut rows: Vec<u64> = contents["rows"]["events"]["TextLog"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    rows.sort();
    assert_eq!(rows, starts, "one event row per episode, at its start");
    let curve: Vec<u64> = contents["rows"]["episodes/tip_low_confidence"]["Scalars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let mut expected: Vec<u64> = want
        .iter()
        .flat_map(|&(s, e, _)| [s - 1, s, e, e + 1])
        .collect();
    let mut got = curve.clone();
    got.sort();
    expected.sort();
    assert_eq!(got, expected);

    // The worst frames (catches: a Summary without them, or rows at other frames than the
    // ones listed): one `worst` row at each listed frame, ranked on the `worst` timeline.
    let mut listed: Vec<u64> = r["worst_frames"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|w| w.as_array().unwrap().iter())
        .map(|w| w["frame"].as_u64().unwrap())
        .collect();
    assert!(!listed.is_empty());
    let mae: Vec<f64> = r["worst_frames"]["mae"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["value"].as_f64().unwrap())
        .collect();
    assert!(mae.windows(2).all(|w| w[0] >= w[1]), "worst first: {mae:?}");
    listed.sort();
    let mut worst_rows: Vec<u64> = contents["rows"]["worst"]["TextLog"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    worst_rows.sort();
    assert_eq!(worst_rows, listed);
    assert!(
        contents["timelines"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t == "worst")
    );

    // A shorter gap splits 5-9 from 12-13 (0.3 s apart); per-frame metrics do not change.
    let report0 = dir.path().join("report0.json");
    run_ok(
        bin()
            .arg("eval")
            .arg(&rec)
            .args(["--backend", "mock", "--episode-gap", "0.2", "--json"])
            .arg(&report0),
    );
    let r0 = read_json(&report0);
    assert_eq!(
        episodes_of(&r0, "tip_low_confidence"),
        [
            (5, 9, 5),
            (12, 13, 2),
            (30, 33, 4),
            (40, 40, 1),
            (59, 59, 1)
        ]
    );
    assert_eq!(metrics_of(&r0), metrics_of(&r));
}

/// Catches: a `worst` timeline that holds only the *Worst frames* rows (every view empty when a
/// reviewer steps through it: the bug found by hand in the viewer), views logged at the wrong
/// step (another frame's image or overlay), a frame's views lost because it left one metric's
/// list, and a video recording's worst frame logged as a lone H.264 sample (which does not
/// decode without its GOP) instead of an image, or as the image of a neighbouring frame (matched
/// by PSNR against the frames FFmpeg decodes, not by mean and spread, which a neighbour shares).
#[test]
fn stepping_through_the_worst_timeline_shows_each_worst_frame_with_its_views() {
    let dir = tempfile::tempdir().unwrap();
    for video in [false, true] {
        let rec = dir.path().join(format!("synth-{video}.mcap"));
        let mut args = vec!["--frames", "40", "--fps", "10", "--seed", "9"];
        args.extend(["--annotate-every", "1"]);
        if video {
            args.extend(["--video", "h264"]);
        }
        common::synth(&rec, &args);
        let rrd = dir.path().join(format!("out-{video}.rrd"));
        run_ok(
            bin()
                .arg("replay")
                .arg(&rec)
                .args(["--backend", "mock", "--workers", "2", "-o"])
                .arg(&rrd),
        );
        let pixels = ["endoscope/image"];
        let (by_frame, by_step) = (
            rrd_contents_on(&rrd, "frame", &pixels),
            rrd_contents_on(&rrd, "worst", &pixels),
        );
        // The rows of the Worst-frames log carry both timelines: step -> frame.
        let frames = rrd_rows(&by_frame, "worst", "TextLog");
        let steps = rrd_rows(&by_step, "worst", "TextLog");
        assert_eq!(steps, (0..steps.len() as u64).collect::<Vec<_>>());
        assert!(
            frames.len() >= 20,
            "six metrics, five frames each: {frames:?}"
        );
        // Every step has the frame, and whatever that frame has of the overlays, the
        // trajectories and the tips on the frame timeline.
        assert_eq!(rrd_rows(&by_step, "endoscope/image", "EncodedImage"), steps);
        for (entity, archetype) in [
            ("endoscope/confidence/predicted", "EncodedImage"),
            ("endoscope/confidence/ground_truth", "EncodedImage"),
            ("endoscope/trajectory/predicted", "LineStrips2D"),
            ("endoscope/trajectory/ground_truth", "LineStrips2D"),
            ("endoscope/tip/right", "Points2D"),
        ] {
            let on_frames = rrd_rows(&by_frame, entity, archetype);
            let want: Vec<u64> = steps
                .iter()
                .zip(&frames)
                .filter(|(_, f)| on_frames.contains(f))
                .map(|(s, _)| *s)
                .collect();
            assert!(want.len() * 2 >= steps.len(), "{entity}: {want:?}");
            assert_eq!(
                rrd_rows(&by_step, entity, archetype),
                want,
                "{entity} {archetype} (video {video})"
            );
        }
        // ... and is that frame: the JPEG run's image of the same frame (the recorded bytes,
        // passed through: exactly equal); from the video, the frame FFmpeg (PyAV) decodes from
        // the `.rrd`'s own VideoStream that the step's image is closest to (highest PSNR) must be
        // that frame: a neighbouring frame of this slowly changing scene has about the same
        // mean and spread (within 3 of the right one's), so only a per-pixel match tells them
        // apart (the right frame at ~43 dB, the next best at ≤ 33 dB).
        if video {
            the_worst_steps_show_their_video_frames(dir.path(), &rrd, &steps, &frames);
        } else {
            let image_of_frame = &by_frame["pixels"]["endoscope/image"];
            for (step, frame) in steps.iter().zip(&frames) {
                let at_step = &by_step["pixels"]["endoscope/image"][step.to_string()];
                let want = &image_of_frame[frame.to_string()];
                assert!(!want.is_null(), "frame {frame} has an image");
                assert_eq!(at_step, want, "step {step} is frame {frame}");
            }
        }
        // The frame timeline is as before: the video still a VideoStream, one sample per frame.
        let view = if video { "VideoStream" } else { "EncodedImage" };
        assert_eq!(
            rrd_rows(&by_frame, "endoscope/image", view).len(),
            40,
            "video {video}"
        );
    }
}

/// The lowest PSNR (dB) of a worst step's image against the video frame it is: the step's JPEG
/// (quality 90 of the decoded frame) is ~43 dB from it.
const WORST_FRAME_MIN_PSNR_DB: f64 = 35.0;

/// Each worst step's image (decoded by PIL) against every frame FFmpeg (PyAV) decodes from the
/// `.rrd`'s VideoStream: the closest (highest PSNR) must be the step's frame.
fn the_worst_steps_show_their_video_frames(dir: &Path, rrd: &Path, steps: &[u64], frames: &[u64]) {
    let images = dir.join("worst-images");
    let decoded = dir.join("decoded.rgb");
    common::python_script(
        "rrd_contents.py",
        &[
            rrd.as_os_str(),
            "--timeline".as_ref(),
            "worst".as_ref(),
            "--pixels".as_ref(),
            "endoscope/image".as_ref(),
            "--save-images".as_ref(),
            images.as_os_str(),
        ],
    );
    let video: Value = serde_json::from_str(&common::python_script(
        "rrd_video.py",
        &[rrd.as_os_str(), "--decoded".as_ref(), decoded.as_os_str()],
    ))
    .unwrap();
    // The decoded pictures in order, each with the frame of its sample (no reordering: no
    // B-frames).
    let sample_frames: Vec<u64> = video["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["frame"].as_u64().unwrap())
        .collect();
    let (w, h) = (
        video["decoded"]["size"][0].as_u64().unwrap() as u32,
        video["decoded"]["size"][1].as_u64().unwrap() as u32,
    );
    let bytes = std::fs::read(&decoded).unwrap();
    let pictures: Vec<image::RgbImage> = bytes
        .chunks_exact((w * h * 3) as usize)
        .map(|c| image::RgbImage::from_raw(w, h, c.to_vec()).unwrap())
        .collect();
    assert_eq!(
        pictures.len(),
        sample_frames.len(),
        "one picture per sample"
    );
    for (step, frame) in steps.iter().zip(frames) {
        let path = images.join("endoscope__image").join(format!("{step}.png"));
        let at_step = image::open(&path)
            .unwrap_or_else(|e| panic!("step {step}: {}: {e}", path.display()))
            .to_rgb8();
        let db: Vec<(f64, u64)> = pictures
            .iter()
            .zip(&sample_frames)
            .map(|(p, f)| (crate::video::psnr_db(&at_step, p), *f))
            .collect();
        let (best_db, best) = db
            .iter()
            .copied()
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        let right_db = db
            .iter()
            .find(|(_, f)| f == frame)
            .map_or(f64::NAN, |d| d.0);
        assert_eq!(
            best, *frame,
            "step {step} shows frame {best} ({best_db:.1} dB), not its frame {frame} \
             ({right_db:.1} dB)"
        );
        assert!(
            best_db >= WORST_FRAME_MIN_PSNR_DB,
            "step {step} (frame {frame}): {best_db:.1} dB from its frame"
        );
    }
}

/// A copy of the checkout's models with another normalisation in both cards (the mock's
/// outputs depend on its normalised input): model pair B.
fn models_b(dir: &Path) -> PathBuf {
    let b = dir.join("models_b");
    std::fs::create_dir(&b).unwrap();
    for task in ["trajectory", "confidence"] {
        let src = common::repo_root().join("models");
        std::fs::copy(
            src.join(format!("{task}.onnx")),
            b.join(format!("{task}.onnx")),
        )
        .unwrap();
        let mut card: Value =
            serde_json::from_slice(&std::fs::read(src.join(format!("{task}.json"))).unwrap())
                .unwrap();
        card["name"] = Value::from(format!("{task}-b"));
        card["normalization"]["mean"] = serde_json::json!([0.2, 0.3, 0.6]);
        std::fs::write(
            b.join(format!("{task}.json")),
            serde_json::to_vec(&card).unwrap(),
        )
        .unwrap();
    }
    b
}

fn eval(rec: &Path, extra: &[&std::ffi::OsStr], json: &Path) -> Value {
    run_ok(
        bin()
            .arg("eval")
            .arg(rec)
            .args(["--backend", "mock", "--workers", "2", "--json"])
            .arg(json)
            .args(extra),
    );
    read_json(json)
}

/// The A/B metrics of the metric table, by report key.
const AB_METRICS: [&str; 7] = [
    "ade_128",
    "fde_128",
    "frechet_128",
    "mae",
    "mse",
    "iou",
    "tip_confidence",
];

/// Catches: B − A not exactly 0 for a model against itself (B run on other inputs, another
/// ground truth, or its metrics mixed with A's), and a tie reported as "better" with an
/// interval other than [0, 0].
#[test]
fn a_model_compared_with_itself_gives_exactly_zero() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    common::synth(&rec, &["--annotate-every", "0.2"]);
    let models = common::repo_root().join("models");
    let r = eval(
        &rec,
        &["--compare-models".as_ref(), models.as_os_str()],
        &dir.path().join("self.json"),
    );
    let mut deltas = 0;
    for f in r["frames"].as_array().unwrap() {
        let c = &f["compare"];
        assert_eq!(c["trajectory"], f["trajectory"]);
        assert_eq!(c["confidence"], f["confidence"]);
        for m in AB_METRICS {
            if let Some(d) = c["delta"][m].as_f64() {
                assert_eq!(d, 0.0, "frame {} {m}", f["frame"]);
                deltas += 1;
            }
        }
    }
    assert!(deltas > 0, "no annotated frame: nothing compared");
    for m in AB_METRICS {
        assert_eq!(r["compare"]["run"]["delta"][m].as_f64(), Some(0.0), "{m}");
        let s = &r["compare"]["stats"][m];
        assert_eq!(
            s["interval"],
            serde_json::json!({"low": 0.0, "high": 0.0}),
            "{m}"
        );
        assert!(s["wilcoxon"].is_null(), "{m}: {s}");
    }
    // a tie is no change (it was reported "better")
    assert_eq!(r["compare"]["verdict"], "no_change");
    assert!(r["compare"]["regressions"].as_array().unwrap().is_empty());
}

/// Catches: B's metrics not B's (A's again, or of other frames), deltas of the wrong sign or
/// frames, and a comparison that changes A's own metrics; the `.rrd` without B's overlays,
/// the delta curves or B's view.
#[test]
fn another_model_gives_the_difference_of_the_two_single_runs_and_both_overlays() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    common::synth(&rec, &["--annotate-every", "0.2"]);
    let b = models_b(dir.path());
    let single_a = eval(&rec, &[], &dir.path().join("a.json"));
    let single_b = eval(
        &rec,
        &["--models".as_ref(), b.as_os_str()],
        &dir.path().join("b.json"),
    );
    let ab = eval(
        &rec,
        &["--compare-models".as_ref(), b.as_os_str()],
        &dir.path().join("ab.json"),
    );
    assert_eq!(
        metrics_of(&ab),
        metrics_of(&single_a),
        "A's metrics changed"
    );
    let metric = |rec: &Value, m: &str| -> Option<f64> {
        match m {
            "ade_128" => rec["trajectory"]["model_128"]["ade"].as_f64(),
            "fde_128" => rec["trajectory"]["model_128"]["fde"].as_f64(),
            "frechet_128" => rec["trajectory"]["model_128"]["frechet"].as_f64(),
            "mae" => rec["confidence"]["mae"].as_f64(),
            "mse" => rec["confidence"]["mse"].as_f64(),
            "tip_confidence" => rec["tip_confidence"].as_f64(),
            _ => rec["confidence"]["iou"].as_f64(),
        }
    };
    let mut nonzero = 0;
    let frames = ab["frames"].as_array().unwrap();
    assert_eq!(frames.len(), single_b["frames"].as_array().unwrap().len());
    for (i, f) in frames.iter().enumerate() {
        let (fa, fb) = (&single_a["frames"][i], &single_b["frames"][i]);
        let c = &f["compare"];
        assert_eq!(c["trajectory"], fb["trajectory"], "frame {i}");
        assert_eq!(c["confidence"], fb["confidence"], "frame {i}");
        assert_eq!(c["tip_confidence"], fb["tip_confidence"], "frame {i}");
        for m in AB_METRICS {
            let want = match (metric(fa, m), metric(fb, m)) {
                (Some(a), Some(b)) => Some(b - a),
                _ => None,
            };
            assert_eq!(c["delta"][m].as_f64(), want, "frame {i} {m}");
            nonzero += usize::from(want.is_some_and(|d| d != 0.0));
        }
    }
    assert!(
        nonzero > 0,
        "B gives the same metrics as A: nothing was tested"
    );
    // The knife-tip confidence (every frame has one) is compared where the other metrics are:
    // on the frames with a ground truth (its delta on the others does not count).
    let annotated = |f: &&Value| f["trajectory"].is_object() || f["confidence"].is_object();
    let tip = |f: &Value| f["compare"]["delta"]["tip_confidence"].as_f64();
    assert!(
        frames.iter().any(|f| !annotated(&f) && tip(f).is_some()),
        "no tip delta on a frame without a ground truth: nothing tested"
    );
    let on_gt: Vec<f64> = frames.iter().filter(annotated).filter_map(tip).collect();
    let mean = on_gt.iter().sum::<f64>() / on_gt.len() as f64;
    let run = ab["compare"]["run"]["delta"]["tip_confidence"]
        .as_f64()
        .unwrap();
    assert!(
        (run - mean).abs() <= 1e-12 * mean.abs().max(1.0),
        "ΔTip conf. over the run {run}, over the annotated frames {mean}"
    );
    assert_eq!(
        ab["compare"]["stats"]["tip_confidence"]["clips"], ab["compare"]["stats"]["mae"]["clips"],
        "the tip confidence over other clips than the metrics"
    );
    let verdict = ab["compare"]["verdict"].as_str().unwrap();
    assert!(
        ["better", "worse", "mixed", "no_change", "too_few_clips"].contains(&verdict),
        "{verdict}"
    );

    // The .rrd: B's overlays beside A's on the frames, the delta curves, B's view.
    let rrd = dir.path().join("ab.rrd");
    let ab_report = dir.path().join("ab-replay.json");
    let out = run_ok(
        bin()
            .arg("replay")
            .arg(&rec)
            .args(["--backend", "mock", "--compare-models"])
            .arg(&b)
            .arg("-o")
            .arg(&rrd)
            .arg("--report")
            .arg(&ab_report),
    );
    // every curve's values, the delta curves B − A among them, read back with the official SDK
    // against the report (an A − B or another frame's delta fails it)
    let findings = crate::replay::check_rrd(&rrd, &ab_report);
    for m in AB_METRICS {
        let checked = &findings["metrics"][format!("metrics/delta/{m}")]["expected"];
        assert!(
            checked.as_u64().unwrap() > 0,
            "no delta of {m} checked: {findings}"
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("A/B") && stdout.contains("Verdict: "),
        "{stdout}"
    );
    let contents = rrd_contents(&rrd, &[]);
    let rows = |entity: &str, archetype: &str| -> usize {
        contents["rows"][entity][archetype]
            .as_array()
            .map_or(0, Vec::len)
    };
    let n = frames.len();
    assert_eq!(rows("endoscope/confidence/predicted", "EncodedImage"), n);
    assert_eq!(rows("endoscope/compare/confidence", "EncodedImage"), n);
    assert_eq!(rows("endoscope/trajectory/predicted", "LineStrips2D"), n);
    assert_eq!(rows("endoscope/compare/trajectory", "LineStrips2D"), n);
    let with_delta = frames
        .iter()
        .filter(|f| f["compare"]["delta"]["mae"].is_number())
        .count();
    assert!(with_delta > 0);
    assert_eq!(rows("metrics/delta/mae", "Scalars"), with_delta);
    let views: Vec<String> = contents["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v[0].as_str().unwrap_or_default().to_string())
        .collect();
    for view in ["Endoscope (A)", "Endoscope (B)", "A/B Δ B − A (0..255)"] {
        assert!(views.iter().any(|v| v == view), "{view} not in {views:?}");
    }
}

/// Catches: a bootstrap interval that is not the percentiles of the resampled clips'
/// frame-weighted means (frames resampled one by one, clip means averaged unweighted, another
/// percentile rule), and a Wilcoxon p-value that is not scipy's (zeros kept, ties not averaged,
/// the exact distribution or the tie correction wrong): checked against numpy fed the same
/// resample indices and `scipy.stats.wilcoxon`.
#[test]
fn ab_statistics_match_numpy_and_scipy() {
    use esd_core::stats::{
        BootstrapOptions, ClipDeltas, bootstrap_interval, resample_indices, wilcoxon,
    };
    use rand::{Rng as _, SeedableRng as _};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let options = BootstrapOptions {
        resamples: 2000,
        ..BootstrapOptions::default()
    };
    // no ties (exact), ties and a zero (approximation), many clips (approximation), and a
    // one-sided shift
    let mut cases: Vec<Vec<ClipDeltas>> = Vec::new();
    let random = |rng: &mut rand_chacha::ChaCha8Rng, n: usize, shift: f64| -> Vec<ClipDeltas> {
        (0..n)
            .map(|_| {
                let frames = rng.random_range(1..12);
                ClipDeltas {
                    sum: (rng.random::<f64>() - 0.5 + shift) * frames as f64,
                    frames,
                }
            })
            .collect()
    };
    cases.push(random(&mut rng, 9, 0.0));
    cases.push(random(&mut rng, 60, 0.1));
    cases.push(random(&mut rng, 7, 0.6));
    let tied: Vec<ClipDeltas> = [1.0, -1.0, 2.0, 2.0, 0.0, 3.0, -2.0, 1.0]
        .iter()
        .map(|&d| ClipDeltas {
            sum: d * 2.0,
            frames: 2,
        })
        .collect();
    cases.push(tied);
    let mut methods = Vec::new();
    let json: Vec<Value> = cases
        .iter()
        .map(|clips| {
            let means: Vec<f64> = clips.iter().map(ClipDeltas::mean).collect();
            let w = wilcoxon(&means).expect("non-zero deltas");
            methods.push(w.method);
            serde_json::json!({
                "clips": clips.iter().map(|c| serde_json::json!({"sum": c.sum, "frames": c.frames})).collect::<Vec<_>>(),
                "indices": resample_indices(clips.len(), &options),
                "level": options.level,
                "interval": bootstrap_interval(clips, &options).unwrap(),
                "wilcoxon": w,
            })
        })
        .collect();
    use esd_core::stats::WilcoxonMethod::{Approx, Exact};
    assert_eq!(
        methods,
        [Exact, Approx, Exact, Approx],
        "the cases cover both methods"
    );
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cases.json");
    std::fs::write(&input, serde_json::to_vec(&json).unwrap()).unwrap();
    let out = std::process::Command::new(common::python())
        .arg(common::repo_root().join("tests/python/check_ab_stats.py"))
        .arg(&input)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "esd-replay's statistics differ from numpy/scipy:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Model pair B: A's graphs, with the trajectory card's normalisation mean moved to 0.95 (the
/// real model then sees shifted inputs and predicts far worse) and, when given, its frame
/// interval.
fn shifted_models(dir: &Path, frame_interval_s: Option<f64>) -> PathBuf {
    let b = dir.join(format!("shifted-{frame_interval_s:?}"));
    std::fs::create_dir(&b).unwrap();
    let src = common::repo_root().join("models");
    for task in ["trajectory", "confidence"] {
        std::fs::copy(
            src.join(format!("{task}.onnx")),
            b.join(format!("{task}.onnx")),
        )
        .unwrap();
        let mut card: Value =
            serde_json::from_slice(&std::fs::read(src.join(format!("{task}.json"))).unwrap())
                .unwrap();
        card["name"] = Value::from(format!("{task}-shifted"));
        if task == "trajectory" {
            card["normalization"]["mean"] = serde_json::json!([0.95, 0.95, 0.95]);
            if let Some(s) = frame_interval_s {
                card["frame_interval_s"] = s.into();
            }
        }
        std::fs::write(
            b.join(format!("{task}.json")),
            serde_json::to_vec(&card).unwrap(),
        )
        .unwrap();
    }
    b
}

/// Catches, through the CLI with the real models on 8 clips: a worse model B not called worse
/// (or its regressions not listed, or listed frames that are none), `--regression-ade` not
/// moving the verdict, `--compare-trajectory-model` alone not comparing (or changing the
/// confidence side), and a B whose card takes its context frames at another interval run
/// anyway instead of refused as documented (exit 2, `CompareContext`).
#[test]
fn a_worse_model_b_is_worse_and_the_thresholds_and_cards_count() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    run_ok(bin().arg("synth").arg("-o").arg(&rec).args([
        "--frames", "80", "--fps", "1", "--size", "650x512", "--seed", "3",
    ]));
    let b = shifted_models(dir.path(), None);
    let ab = |extra: &[&std::ffi::OsStr], name: &str| -> (Value, String) {
        let json = dir.path().join(name);
        let out = run_ok(
            bin()
                .arg("eval")
                .arg(&rec)
                .args(["--workers", "2", "--json"])
                .arg(&json)
                .args(extra),
        );
        (
            read_json(&json),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (worse, stdout) = ab(&["--compare-models".as_ref(), b.as_os_str()], "worse.json");
    let c = &worse["compare"];
    assert_eq!(c["verdict"], "worse", "{stdout}");
    assert!(stdout.contains("Verdict: worse"), "{stdout}");
    assert_eq!(c["clips"].as_array().unwrap().len(), 8);
    let ade = &c["stats"]["ade_128"];
    assert!(ade["interval"]["low"].as_f64().unwrap() > 0.0, "{ade}");
    assert!(ade["wilcoxon"]["p_value"].as_f64().unwrap() < 0.05, "{ade}");
    // the regressions are exactly the frames whose ΔADE (128) is over 1 px (ΔMAE is 0: B's
    // confidence model is A's)
    let over: Vec<u64> = worse["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| {
            f["compare"]["delta"]["ade_128"]
                .as_f64()
                .is_some_and(|d| d > 1.0)
        })
        .map(|f| f["frame"].as_u64().unwrap())
        .collect();
    let listed: Vec<u64> = c["regressions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["frame"].as_u64().unwrap())
        .collect();
    assert!(
        over.len() > 40,
        "B is not much worse: {} frames",
        over.len()
    );
    assert_eq!(listed, over);
    assert_eq!(c["stats"]["mae"]["mean_delta"].as_f64(), Some(0.0));

    // a regression the thresholds tolerate: measurably worse, not "worse"
    let (tolerated, _) = ab(
        &[
            "--compare-models".as_ref(),
            b.as_os_str(),
            "--regression-ade".as_ref(),
            "1000".as_ref(),
        ],
        "tolerated.json",
    );
    assert_eq!(tolerated["compare"]["verdict"], "mixed");
    assert!(
        tolerated["compare"]["regressions"]
            .as_array()
            .unwrap()
            .is_empty()
    );

    // B's trajectory model alone: the same trajectory deltas, the confidence side A's own
    let (trajectory_only, _) = ab(
        &[
            "--compare-trajectory-model".as_ref(),
            b.join("trajectory.onnx").as_os_str(),
        ],
        "trajectory-only.json",
    );
    let t = &trajectory_only["compare"];
    assert_eq!(t["verdict"], "worse");
    assert_eq!(t["confidence_model_b"], worse["confidence_model"]);
    assert_eq!(t["run"]["delta"]["ade_128"], c["run"]["delta"]["ade_128"]);
    assert_eq!(t["run"]["delta"]["mae"].as_f64(), Some(0.0));

    // B's card takes its context frames every 0.5 s, A's every 1 s: refused before any frame
    let other = shifted_models(dir.path(), Some(0.5));
    let out = bin()
        .arg("eval")
        .arg(&rec)
        .arg("--compare-models")
        .arg(&other)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("every 0.5 s"), "{stderr}");

    // two procedures of 4 clips each: too few alone; `merge` pools their 8 clips (ids prefixed
    // by the recording) into the dataset's verdict
    let mut reports = Vec::new();
    for seed in ["4", "5"] {
        let rec = dir.path().join(format!("half-{seed}.mcap"));
        run_ok(bin().arg("synth").arg("-o").arg(&rec).args([
            "--frames", "40", "--fps", "1", "--size", "650x512", "--seed", seed,
        ]));
        let json = dir.path().join(format!("half-{seed}.json"));
        run_ok(
            bin()
                .arg("eval")
                .arg(&rec)
                .args(["--workers", "2", "--compare-models"])
                .arg(&b)
                .arg("--json")
                .arg(&json),
        );
        assert_eq!(read_json(&json)["compare"]["verdict"], "too_few_clips");
        reports.push(json);
    }
    let dataset = dir.path().join("dataset.json");
    run_ok(
        bin()
            .arg("merge")
            .args(&reports)
            .arg("--json")
            .arg(&dataset),
    );
    let pooled = &read_json(&dataset)["compare"];
    assert_eq!(pooled["verdict"], "worse", "{pooled}");
    let ids: Vec<&str> = pooled["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["clip"].as_str().unwrap())
        .collect();
    assert_eq!(ids.len(), 8, "{ids:?}");
    assert!(ids[..4].iter().all(|c| c.starts_with("half-4/")), "{ids:?}");
    assert!(ids[4..].iter().all(|c| c.starts_with("half-5/")), "{ids:?}");
}
