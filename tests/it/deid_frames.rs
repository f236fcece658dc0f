//! The frames of `clip --deidentify` (issue #29 items 2 and 3): recordings framed as an
//! endoscopy monitor shows them (`synth --monitor`: a field of view in black bars, a name, an ID
//! and dates burned into the bar), JPEG and H.264, decoded with PIL and PyAV
//! (`tests/python/fov_check.py`): no pixel outside the field of view is left but black, the field
//! of view is found within a pixel or two of the one drawn (or given with `--mask`), JPEG frames
//! keep their quantisation tables, and the models' metrics stay within the stated tolerance of the
//! unmasked clip's; frames from outside the body are flagged, none of the demo's; `--blank`
//! frames decode black and their joint states and tip poses are gone.

use crate::common;

use std::path::Path;

use common::{bin, demo, metrics_of, python_script, run_ok};
use esd_recording::deid::{
    self,
    fov::{FieldOfView, FovMask},
};
use serde_json::Value;

/// Pixels outside the drawn edge that belong to the edge itself (its anti-aliased pixel, and the
/// half pixel a found field of view may be larger by): not checked.
const EDGE_PX: f64 = 2.0;
/// Beyond this many pixels outside the field of view, a de-identified frame is black: exactly
/// (0) in JPEG, where every 16x16 block wholly outside is coded black and the decoder's chroma
/// upsampling reaches a pixel into it; within 2 levels in H.264 (a lossy stream: black flat
/// macroblocks next to tissue decode a level off).
const BAND_PX: f64 = 24.0;
const H264_BLACK_WITHIN: u64 = 2;
/// Between EDGE_PX and BAND_PX the blocks the edge crosses ring: at most this (measured: 34 in
/// JPEG at 2-4 px, 10 in H.264) — the text, 220 levels and more, is gone.
const RINGING_AT_MOST: u64 = 48;

/// How far the de-identified clip's per-frame metrics may be from the unmasked clip's (the same
/// frames with the text in the bars, not encoded again). Measured on these recordings (seed 7,
/// 320x256): trajectory ADE/FDE 3.0 image px, confidence IoU 0.06, MAE 0.7, tip confidence 0.16
/// (the bars' text is in the models' inputs, and a second generation of lossy coding).
const TRAJECTORY_WITHIN_PX: f64 = 4.0;
const IOU_WITHIN: f64 = 0.1;
const MAE_WITHIN: f64 = 1.0;
const TIP_CONFIDENCE_WITHIN: f64 = 0.25;

fn synth_monitor(path: &Path, shape: &str, video: &str, extra: &[&str]) -> Value {
    let out = run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(path)
            .args([
                "--frames", "40", "--fps", "5", "--size", "320x256", "--seed", "7",
            ])
            .args(["--annotate-every", "0.4", "--monitor", shape, "--json"])
            .args(["--video", video, "--keyframe-every", "1"])
            .args(extra),
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn clip(rec: &Path, out: &Path, start: &str, end: &str, extra: &[&std::ffi::OsStr]) -> String {
    let printed = run_ok(
        bin()
            .arg("clip")
            .arg(rec)
            .args(["--start", start, "--end", end, "-o"])
            .arg(out)
            .args(extra),
    );
    String::from_utf8_lossy(&printed.stderr).into_owned()
}

fn fov_check(clip: &Path, fov_json: &Path) -> Value {
    let out = python_script(
        "fov_check.py",
        &[
            clip.as_os_str(),
            fov_json.as_os_str(),
            EDGE_PX.to_string().as_ref(),
            BAND_PX.to_string().as_ref(),
        ],
    );
    serde_json::from_str(&out).unwrap()
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("{v} is no count"))
}

fn deid_record(clip: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(clip.with_extension("deid.json")).unwrap()).unwrap()
}

fn eval(rec: &Path, json: &Path) -> Vec<Value> {
    run_ok(
        bin()
            .arg("eval")
            .arg(rec)
            .args(["--backend", "tract", "--workers", "2", "--json"])
            .arg(json),
    );
    let report: Value = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
    metrics_of(&report)
}

/// Every per-frame metric of `b` within the tolerances of `a`'s, frame by frame (rows of
/// `common::metrics_of`: frame, log time, trajectory, confidence, tip confidence; the log times
/// not compared).
pub(crate) fn metrics_within(name: &str, a: &[Value], b: &[Value]) {
    assert_eq!(a.len(), b.len(), "{name}: frames");
    let close = |what: &str, x: &Value, y: &Value, within: f64, frame: &Value| {
        let (x, y) = (x.as_f64(), y.as_f64());
        assert_eq!(x.is_some(), y.is_some(), "{name} frame {frame}: {what}");
        if let (Some(x), Some(y)) = (x, y) {
            assert!(
                (x - y).abs() <= within,
                "{name} frame {frame}: {what} {x} unmasked, {y} de-identified (within {within})"
            );
        }
    };
    for (fa, fb) in a.iter().zip(b) {
        let frame = &fa[0];
        assert_eq!(fa[0], fb[0], "{name}: frame numbers");
        for m in ["ade", "fde"] {
            close(
                m,
                &fa[2]["image_px"][m],
                &fb[2]["image_px"][m],
                TRAJECTORY_WITHIN_PX,
                frame,
            );
        }
        close("iou", &fa[3]["iou"], &fb[3]["iou"], IOU_WITHIN, frame);
        close("mae", &fa[3]["mae"], &fb[3]["mae"], MAE_WITHIN, frame);
        close(
            "tip confidence",
            &fa[4],
            &fb[4],
            TIP_CONFIDENCE_WITHIN,
            frame,
        );
    }
}

/// The frames outside the field of view: black after `--deidentify`, bright text before.
fn assert_black_outside(name: &str, plain: &Value, deid: &Value, video: bool) {
    assert_eq!(
        u(&plain["outside_bright_frames"]),
        u(&plain["frames"]),
        "{name}: the unmasked clip shows the text in every frame: {plain}"
    );
    assert_eq!(deid["frames"], plain["frames"], "{name}");
    let far = u(&deid["outside_far_max"]);
    if video {
        assert!(
            far <= H264_BLACK_WITHIN,
            "{name}: {far} beyond {BAND_PX} px"
        );
    } else {
        assert_eq!(
            far, 0,
            "{name}: {} values not 0",
            deid["outside_far_nonzero"]
        );
    }
    let near = u(&deid["outside_near_max"]);
    assert!(near <= RINGING_AT_MOST, "{name}: {near} near the edge");
    assert_eq!(u(&deid["outside_bright_frames"]), 0, "{name}");
}

/// Bugs caught: text in the bars kept (no mask, a mask not applied to video or to JPEG, a mask
/// that takes the text's region in, the blacking undone by a lossy encoder); the field of view
/// found in the wrong place or shape; `--mask` ignored; JPEG frames re-encoded at another quality
/// (other tables) or H.264 at another colour (the models' metrics drift past the tolerance).
#[test]
fn deidentify_blacks_out_the_burned_in_text_outside_the_field_of_view() {
    let dir = tempfile::tempdir().unwrap();
    for (shape, video) in [
        ("circle", "jpeg"),
        ("rounded-rect", "jpeg"),
        ("circle", "h264"),
        ("rounded-rect", "h264"),
    ] {
        let name = format!("{shape}-{video}");
        let rec = dir.path().join(format!("{name}.mcap"));
        let summary = synth_monitor(&rec, shape, video, &[]);
        let fov_json = dir.path().join(format!("{name}-fov.json"));
        std::fs::write(&fov_json, summary["field_of_view"].to_string()).unwrap();
        let drawn: FieldOfView = serde_json::from_value(summary["field_of_view"].clone()).unwrap();
        let (plain_path, deid_path) = (
            dir.path().join(format!("{name}-plain.mcap")),
            dir.path().join(format!("{name}-deid.mcap")),
        );
        clip(&rec, &plain_path, "4", "6", &[]);
        let printed = clip(&rec, &deid_path, "4", "6", &["--deidentify".as_ref()]);
        assert!(printed.contains("field of view: found from"), "{printed}");
        let (plain, deid) = (
            fov_check(&plain_path, &fov_json),
            fov_check(&deid_path, &fov_json),
        );
        assert_black_outside(&name, &plain, &deid, video == "h264");
        // the field of view found: the shape drawn, within 2 px all along its edge
        let record = deid_record(&deid_path);
        assert_eq!(record["mask"]["source"], "found", "{name}");
        let found: FieldOfView =
            serde_json::from_value(record["mask"]["geometry"].clone()).unwrap();
        assert_eq!(
            std::mem::discriminant(&found),
            std::mem::discriminant(&drawn),
            "{name}: {found:?}"
        );
        let off = found.edge_distance_px(&drawn);
        assert!(
            off <= 2.0,
            "{name}: found {found:?}, drawn {drawn:?}: {off} px"
        );
        if video == "jpeg" {
            // the recorded quality: the same quantisation tables
            assert_eq!(
                deid["jpeg_quantization"], plain["jpeg_quantization"],
                "{name}"
            );
            assert_eq!(record["images"]["jpeg_quality"], 75, "{name}");
            assert_eq!(record["images"]["jpeg_quality_exact"], true, "{name}");
        } else {
            assert_eq!(u(&record["images"]["video_frames"]), u(&deid["frames"]));
        }
        // the models see the same tissue
        let (a, b) = (
            eval(&plain_path, &dir.path().join(format!("{name}-plain.json"))),
            eval(&deid_path, &dir.path().join(format!("{name}-deid.json"))),
        );
        assert!(
            a.iter().filter(|m| m[3].is_object()).count() >= 10,
            "{name}"
        );
        metrics_within(&name, &a, &b);
        // --mask: the drawn field of view as a PNG
        let mask_png = dir.path().join(format!("{name}-mask.png"));
        let mask = FovMask::of(&drawn, 320, 256);
        image::GrayImage::from_fn(320, 256, |x, y| {
            image::Luma([if mask.keeps(x, y) { 255 } else { 0 }])
        })
        .save(&mask_png)
        .unwrap();
        let given_path = dir.path().join(format!("{name}-given.mcap"));
        let printed = clip(
            &rec,
            &given_path,
            "4",
            "6",
            &[
                "--deidentify".as_ref(),
                "--mask".as_ref(),
                mask_png.as_os_str(),
            ],
        );
        assert!(printed.contains("field of view: --mask"), "{printed}");
        let given = fov_check(&given_path, &fov_json);
        assert_black_outside(&format!("{name} --mask"), &plain, &given, video == "h264");
        let record = deid_record(&given_path);
        assert_eq!(record["mask"]["source"], "given", "{name}");
        assert_eq!(u(&record["mask"]["kept_px"]), mask.kept_px(), "{name}");
    }
}

/// Bugs caught: room frames not flagged (a rule that counts grey as tissue, or skin blobs enough
/// to pass), flagged frames reported at recorded instead of clip times, tissue frames flagged (a
/// hue range that misses the demo's pink or the dye's blue), or the flag acted on (frames
/// blanked without --blank).
#[test]
fn frames_from_outside_the_body_are_flagged_and_none_of_the_demos() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("room.mcap");
    // recording seconds 5.0-6.0: frames 25..=30
    let summary = synth_monitor(&rec, "circle", "jpeg", &["--out-of-body", "5-6"]);
    assert_eq!(summary["out_of_body_frames"], 6);
    let out = dir.path().join("room-deid.mcap");
    let printed = clip(&rec, &out, "4", "7", &["--deidentify".as_ref()]);
    // the clip starts at 4 - 2.5 s of context: the room at 3.5..=4.5 s of the clip
    let record = deid_record(&out);
    let flagged: Vec<f64> = record["out_of_body"]["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["t_s"].as_f64().unwrap())
        .collect();
    let want: Vec<f64> = (0..6).map(|i| 3.5 + 0.2 * f64::from(i)).collect();
    assert_eq!(flagged.len(), want.len(), "{flagged:?}");
    for (a, b) in flagged.iter().zip(&want) {
        assert!((a - b).abs() < 1e-6, "{flagged:?} vs {want:?}");
    }
    assert!(
        printed.contains("warning: 6 frames from 3.500 s to 4.500 s")
            && printed.contains("--blank 3.500-4.500"),
        "{printed}"
    );
    // a warning, not acted on: the room frames are still there
    let fov_json = dir.path().join("fov.json");
    std::fs::write(&fov_json, summary["field_of_view"].to_string()).unwrap();
    let frames = fov_check(&out, &fov_json);
    assert!(
        frames["frame_max"]
            .as_array()
            .unwrap()
            .iter()
            .all(|m| u(m) > 100),
        "{frames}"
    );
    assert!(record["blanked"]["frames_s"].as_array().unwrap().is_empty());

    let demo_clip = dir.path().join("demo-deid.mcap");
    let printed = clip(&demo(), &demo_clip, "0", "30", &["--deidentify".as_ref()]);
    let record = deid_record(&demo_clip);
    assert_eq!(record["images"]["frames"], 300, "{printed}");
    assert_eq!(
        record["out_of_body"]["frames"],
        serde_json::json!([]),
        "{printed}"
    );
    assert!(!printed.contains("warning"), "{printed}");
}

/// Bugs caught: blanked frames left as they were or dropped (instead of black frames at their
/// times), their joint states and tip poses kept (or those around them dropped), ranges read as
/// recorded instead of clip seconds, H.264 blanking that breaks the stream.
#[test]
fn blank_replaces_frames_by_black_ones_and_drops_their_kinematics() {
    let dir = tempfile::tempdir().unwrap();
    for video in ["jpeg", "h264"] {
        let rec = dir.path().join(format!("{video}.mcap"));
        let summary = synth_monitor(&rec, "rounded-rect", video, &[]);
        let fov_json = dir.path().join(format!("{video}-fov.json"));
        std::fs::write(&fov_json, summary["field_of_view"].to_string()).unwrap();
        let out = dir.path().join(format!("{video}-blank.mcap"));
        let ranges = [(1.0, 1.5), (3.0, 3.1)];
        let printed = clip(
            &rec,
            &out,
            "4",
            "6",
            &[
                "--deidentify".as_ref(),
                "--blank".as_ref(),
                "1-1.5,3-3.1".as_ref(),
            ],
        );
        let blanked = |t: f64| ranges.iter().any(|(a, b)| t >= a - 1e-9 && t <= b + 1e-9);
        let frames = fov_check(&out, &fov_json);
        let times: Vec<f64> = frames["frame_times_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect();
        let maxima: Vec<u64> = frames["frame_max"]
            .as_array()
            .unwrap()
            .iter()
            .map(u)
            .collect();
        assert_eq!(times.len(), maxima.len(), "{video}: one picture a frame");
        let black_within = if video == "h264" {
            H264_BLACK_WITHIN
        } else {
            0
        };
        let mut n_blank = 0;
        for (t, max) in times.iter().zip(&maxima) {
            if blanked(*t) {
                n_blank += 1;
                assert!(*max <= black_within, "{video}: frame at {t} s has {max}");
            } else {
                assert!(*max > 100, "{video}: frame at {t} s is dark ({max})");
            }
        }
        // (JPEG: frames at 0.1, 0.3, ... s of the clip, which starts at the context's start;
        // H.264: at 0.0, 0.2, ..., from the keyframe before it)
        assert_eq!(n_blank, 4, "{video}: {times:?}");
        // no joint state or tip pose in the ranges, and those around them kept
        let log_times = frames["log_times_s"].as_object().unwrap();
        for topic in [
            "/robot/left/joint_states",
            "/robot/right/joint_states",
            "/robot/left/tip",
            "/robot/right/tip",
        ] {
            let t: Vec<f64> = log_times[topic]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| t.as_f64().unwrap())
                .collect();
            assert!(!t.iter().any(|t| blanked(*t)), "{video} {topic}: {t:?}");
            assert!(t.iter().any(|t| (0.9..1.0).contains(t)), "{video} {topic}");
            assert!(t.iter().any(|t| (1.5..1.6).contains(t) && *t > 1.5 + 1e-6));
        }
        let record = deid_record(&out);
        assert_eq!(record["blanked"]["frames_s"].as_array().unwrap().len(), 4);
        // 2 arms' joints and tips at 50 Hz: 26 samples in 1.0..=1.5 s, 6 in 3.0..=3.1 s
        let dropped = u(&record["blanked"]["kinematics_messages_left_out"]);
        assert_eq!(dropped, 4 * (26 + 6), "{video}: {printed}");
        assert!(printed.contains("blanked: 4 frames"), "{printed}");
    }
}

/// Bugs caught: a mask of another size than the frames applied anyway (a panic, or a clip
/// written with the wrong pixels kept), or `--mask`/`--blank` silently ignored without
/// `--deidentify`.
#[test]
fn a_mask_of_another_size_or_without_deidentify_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    common::synth(&rec, &[]);
    let mask = dir.path().join("mask.png");
    image::GrayImage::from_pixel(100, 80, image::Luma([255]))
        .save(&mask)
        .unwrap();
    let out = dir.path().join("clip.mcap");
    let run = bin()
        .arg("clip")
        .arg(&rec)
        .args(["--start", "0", "--end", "1", "--deidentify", "--mask"])
        .arg(&mask)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(
        stderr.contains("a 160x128 frame, but the field-of-view mask is 100x80"),
        "{stderr}"
    );
    assert!(!out.exists() && !out.with_extension("deid.json").exists());
    for extra in [["--mask", mask.to_str().unwrap()], ["--blank", "0-1"]] {
        let run = bin()
            .arg("clip")
            .arg(&rec)
            .args(["--start", "0", "--end", "1"])
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains("--deidentify"), "{stderr}");
    }
}

/// Every time and string of a replay's `.rrd`, read with the official rerun-sdk
/// (`rrd_deid_check.py`).
fn rrd_times_and_strings(rrd: &Path) -> Value {
    serde_json::from_str(&python_script("rrd_deid_check.py", &[rrd.as_os_str()])).unwrap()
}

fn replay(rec: &Path, rrd: &Path, json: &Path, extra: &[&str]) -> String {
    let out = run_ok(
        bin()
            .arg("replay")
            .arg(rec)
            .args(["--backend", "tract", "--workers", "2", "-o"])
            .arg(rrd)
            .arg("--json")
            .arg(json)
            .args(extra),
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Bugs caught (`replay --deidentify`, issue #29): a replay's `.rrd` that keeps a date (the
/// `capture_time` timeline at the recorded log times, the recording's start time), the recorded
/// file's name (which names the patient and the day: the recording's name, the `recordings`
/// property, the summary), a private string of the recording (its metadata, frame ids, the notes
/// channel, a device serial, the recorder's name) or the burned-in text outside the field of view
/// (JPEG images logged as recorded, H.264 samples passed through); a replay that is not of the
/// de-identified recording (its per-frame metrics differ from `eval` of `clip --deidentify` of
/// the whole recording); no `OUT.deid.json`. The same checks on the replay without
/// `--deidentify` find the dates, the name and the text (so they can fail).
#[test]
fn replay_deidentify_leaves_no_date_name_private_string_or_burned_in_text() {
    let dir = tempfile::tempdir().unwrap();
    let (copied, header) = crate::clip::private_strings();
    for video in ["jpeg", "h264"] {
        let synth = dir.path().join(format!("synth-{video}.mcap"));
        let summary = synth_monitor(&synth, "circle", video, &["--encoding", "ros2"]);
        let fov_json = dir.path().join(format!("{video}-fov.json"));
        std::fs::write(&fov_json, summary["field_of_view"].to_string()).unwrap();
        // (an archive's name for it: the patient and the day)
        let stem = format!("Doe-Jane_2025-12-06_{video}");
        let rec = dir.path().join(format!("{stem}.mcap"));
        python_script(
            "private_records.py",
            &["add".as_ref(), synth.as_os_str(), rec.as_os_str()],
        );
        let path = |suffix: &str| dir.path().join(format!("{video}-{suffix}"));
        replay(&rec, &path("plain.rrd"), &path("plain.json"), &[]);
        let printed = replay(
            &rec,
            &path("deid.rrd"),
            &path("deid.json"),
            &["--deidentify"],
        );
        assert!(printed.contains("field of view: found from"), "{printed}");

        let (plain, deid) = (
            rrd_times_and_strings(&path("plain.rrd")),
            rrd_times_and_strings(&path("deid.rrd")),
        );
        // without --deidentify: the recorded dates, the run's start time, the file's name
        let capture = &plain["times"]["capture_time"];
        let (first_ns, last_ns) = (capture[0].as_u64().unwrap(), capture[1].as_u64().unwrap());
        assert!(first_ns > 1_700_000_000_000_000_000, "{video}: {plain}");
        assert!(
            plain["times"].get("RecordingInfo:start_time").is_some(),
            "{video}: {}",
            plain["times"]
        );
        let has = |v: &Value, needle: &str| {
            v["strings"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s.as_str().unwrap().contains(needle))
        };
        assert!(has(&plain, &stem), "{video}: the name in {plain}");
        // with it: every time within the epoch plus the recording's length, no start time
        let window = deid::EPOCH_NS..=deid::EPOCH_NS + (last_ns - first_ns);
        let times = deid["times"].as_object().unwrap();
        assert!(times.contains_key("capture_time"), "{video}: {times:?}");
        for (column, range) in times {
            let (lo, hi) = (range[0].as_u64().unwrap(), range[1].as_u64().unwrap());
            assert!(
                window.contains(&lo) && window.contains(&hi),
                "{video}: {column} spans {lo}..={hi} ns, not within {window:?}"
            );
        }
        for needle in ["Doe", "Jane", "2025", "2026", &stem]
            .into_iter()
            .chain(copied.iter().map(String::as_str))
            .chain(header.iter().map(String::as_str))
        {
            assert!(
                !has(&deid, needle),
                "{video}: {needle:?} in the de-identified .rrd"
            );
        }
        // the frames the viewer shows: black outside the field of view
        let (plain_px, deid_px) = (
            fov_check(&path("plain.rrd"), &fov_json),
            fov_check(&path("deid.rrd"), &fov_json),
        );
        assert_black_outside(video, &plain_px, &deid_px, video == "h264");
        // the record beside the .rrd, and the report
        let record: Value =
            serde_json::from_slice(&std::fs::read(path("deid.deid.json")).unwrap()).unwrap();
        assert_eq!(
            record["recordings"][0]["mask"]["source"], "found",
            "{record}"
        );
        assert_eq!(record["recordings"][0]["times_shifted"], true, "{record}");
        let report: Value =
            serde_json::from_slice(&std::fs::read(path("deid.json")).unwrap()).unwrap();
        assert_eq!(
            report["recordings"],
            serde_json::json!(["deidentified.mcap"])
        );
        assert!(
            report["deidentified"].is_string(),
            "{}",
            report["deidentified"]
        );
        // the replay of the de-identified recording: the metrics of `eval` of its clip
        let clip_path = path("clip.mcap");
        clip(&rec, &clip_path, "0", "1000", &["--deidentify".as_ref()]);
        let of_clip = eval(&clip_path, &path("clip.json"));
        assert!(
            of_clip.iter().filter(|m| m[3].is_object()).count() >= 10,
            "{video}"
        );
        assert_eq!(metrics_of(&report), of_clip, "{video}");
    }
}
