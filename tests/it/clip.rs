//! `esd-replay clip` (issue #13 item 5): a clip's frames give the same predictions and metrics as
//! the same frames of the whole recording, in every encoding and as H.264 video (a video clip
//! starts at the keyframe before its context); the official Python reader reads the clip;
//! `--deidentify` (issue #29) leaves no metadata, attachment, channel outside the profile or
//! private string in a file whose private records were written by the official Python writers,
//! and no recorded time (every time shifted to the epoch, the metrics kept within the
//! tolerance of its frames blacked out and encoded again, `deid_frames`).

use crate::common;

use std::path::Path;

use common::{bin, metrics_of, python_script, run_ok};
use esd_recording::deid;
use esd_recording::video::h264;
use serde_json::Value;

fn eval_json(rec: &Path, range: Option<(u64, u64)>, json: &Path) -> Value {
    let mut cmd = bin();
    cmd.arg("eval")
        .arg(rec)
        .args(["--backend", "tract", "--workers", "2", "--json"])
        .arg(json);
    if let Some((start, end)) = range {
        cmd.args(["--start", &start.to_string(), "--end", &end.to_string()]);
    }
    run_ok(&mut cmd);
    serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap()
}

/// A recording of 8 s at 5 fps, annotated every 0.4 s.
fn recording(path: &Path, encoding: &str) {
    run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(path)
            .args([
                "--frames", "40", "--fps", "5", "--size", "160x128", "--seed", "7",
            ])
            .args(["--annotate-every", "0.4", "--encoding", encoding]),
    );
}

fn clip(rec: &Path, out: &Path, start: &str, end: &str, extra: &[&str]) {
    run_ok(
        bin()
            .arg("clip")
            .arg(rec)
            .args(["--start", start, "--end", end, "-o"])
            .arg(out)
            .args(extra),
    );
}

/// Bugs caught: a clip without the trajectory model's context before --start (the first frames'
/// context frames would be the clip's first frame repeated: other predictions, other ADE); the
/// camera model (logged once, at the recording's start) or the latest joint states and tip poses
/// not carried to the clip's start (no tip confidence, other overlays); annotations left out (no
/// trajectory metrics); an encoding whose messages are re-encoded or lost.
#[test]
fn clip_frames_have_the_metrics_of_the_same_frames_of_the_whole_recording() {
    let dir = tempfile::tempdir().unwrap();
    for encoding in ["protobuf", "ros2", "ros1", "json"] {
        let rec = dir.path().join(format!("{encoding}.mcap"));
        recording(&rec, encoding);
        // the frames from 4 s to 6 s of the whole recording
        let whole_all = eval_json(&rec, None, &dir.path().join("all.json"));
        let times: Vec<u64> = whole_all["frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["log_time_ns"].as_u64().unwrap())
            .collect();
        let (start, end) = (times[20], times[30]);
        let whole = eval_json(
            &rec,
            Some((start, end)),
            &dir.path().join(format!("{encoding}-whole.json")),
        );
        let out = dir.path().join(format!("{encoding}-clip.mcap"));
        clip(&rec, &out, &start.to_string(), &end.to_string(), &[]);
        let clipped = eval_json(
            &out,
            Some((start, end)),
            &dir.path().join(format!("{encoding}-clip.json")),
        );
        let (a, b) = (metrics_of(&whole), metrics_of(&clipped));
        assert_eq!(a.len(), 11, "{encoding}: frames 20..=30");
        assert_eq!(
            a, b,
            "{encoding}: the clip's frames differ from the whole's"
        );
        // what the equality covers: predictions scored on annotated frames, tips found
        let annotated = a.iter().filter(|m| !m[2].is_null()).count();
        let tips = a.iter().filter(|m| !m[4].is_null()).count();
        assert!(annotated >= 4, "{encoding}: {annotated} annotated frames");
        assert_eq!(tips, 11, "{encoding}: tip confidence on every frame");
        // the clip is a clip: it starts at --start less the card's context (2 s) and margin
        let clip_all = eval_json(&out, None, &dir.path().join("clip-all.json"));
        let clip_frames = clip_all["frames"].as_array().unwrap();
        let first = clip_frames[0]["log_time_ns"].as_u64().unwrap();
        assert_eq!(
            first, times[8],
            "{encoding}: the clip starts 2.5 s before --start"
        );
        assert_eq!(clip_frames.len(), 23, "{encoding}: frames 8..=30");
        // its first frames (1.6 s, 1.8 s) come before its first camera model (2 s): the one of
        // 1 s carried to its start gives them their tips; the confidence model (no context)
        // gives every frame of the clip the whole recording's confidence metrics
        let whole_from_8 = eval_json(
            &rec,
            Some((times[8], end)),
            &dir.path().join(format!("{encoding}-whole8.json")),
        );
        let no_context = |m: &[Value]| -> Vec<Value> {
            m.iter()
                .map(|f| Value::Array(vec![f[1].clone(), f[3].clone(), f[4].clone()]))
                .collect()
        };
        let (a, b) = (metrics_of(&whole_from_8), metrics_of(&clip_all));
        assert_eq!(no_context(&a), no_context(&b), "{encoding}");
        assert!(
            b[0][4].is_number(),
            "{encoding}: tip confidence on the clip's first frame"
        );
    }
}

/// Bugs caught: a clip the official reader rejects (bad chunk, index or summary), messages on a
/// channel re-declared with another schema, or lost; counts that do not add up.
#[test]
fn the_official_python_reader_reads_a_clip() {
    let dir = tempfile::tempdir().unwrap();
    for encoding in ["protobuf", "ros1"] {
        let rec = dir.path().join(format!("{encoding}.mcap"));
        recording(&rec, encoding);
        let out = dir.path().join(format!("{encoding}-clip.mcap"));
        clip(&rec, &out, "4", "6", &[]);
        let whole: Value =
            serde_json::from_str(&python_script("read_mcap.py", &[rec.as_os_str()])).unwrap();
        let official: Value =
            serde_json::from_str(&python_script("read_mcap.py", &[out.as_os_str()])).unwrap();
        assert_eq!(official["profile"], whole["profile"]);
        let topics = official["topics"].as_object().unwrap();
        assert_eq!(
            topics.keys().collect::<Vec<_>>(),
            whole["topics"]
                .as_object()
                .unwrap()
                .keys()
                .collect::<Vec<_>>(),
            "{encoding}: every channel"
        );
        for (topic, t) in topics {
            assert_eq!(
                t["errors"].as_array().unwrap().len(),
                0,
                "{encoding} {topic}"
            );
            assert_eq!(
                t["schema"], whole["topics"][topic]["schema"],
                "{encoding} {topic}"
            );
        }
        // 1.5 s .. 6 s at 5 fps: 23 images; the camera model (once a second) of 2 s .. 6 s and
        // the one of 1 s carried to the clip's start
        let images = &topics["/endoscope/image/compressed"];
        assert_eq!(images["count"], 23, "{encoding}");
        assert_eq!(topics["/endoscope/camera_info"]["count"], 6, "{encoding}");
        // the images are the recorded ones, byte for byte
        let recorded: Vec<&Value> = whole["topics"]["/endoscope/image/compressed"]["messages"]
            .as_array()
            .unwrap()
            .iter()
            .collect();
        let clipped: Vec<&Value> = images["messages"].as_array().unwrap().iter().collect();
        assert_eq!(clipped, recorded[8..31].to_vec(), "{encoding}");
    }
}

/// The log times of the video samples of `path` and whether each is a keyframe.
fn video_samples(path: &Path) -> Vec<(u64, bool)> {
    common::video_samples(path)
        .into_iter()
        .map(|(t, data)| (t, h264::inspect(&data).keyframe))
        .collect()
}

/// Bugs caught: a video clip cut at the context's start, mid-GOP (its first samples cannot be
/// decoded: BeforeKeyframe problems, frames lost from the clip's replay), or one that starts at a
/// later keyframe (context frames missing); samples re-encoded instead of copied; a clip of video
/// refused, as before video landed.
#[test]
fn a_video_clip_starts_at_the_keyframe_before_its_context() {
    let dir = tempfile::tempdir().unwrap();
    for encoding in ["protobuf", "ros2"] {
        // 8 s at 5 fps, a keyframe every second (frames 0, 5, 10, ...)
        let rec = dir.path().join(format!("{encoding}-video.mcap"));
        run_ok(
            bin()
                .arg("synth")
                .arg("-o")
                .arg(&rec)
                .args([
                    "--frames", "40", "--fps", "5", "--size", "160x128", "--seed", "7",
                ])
                .args(["--annotate-every", "0.4", "--encoding", encoding])
                .args(["--video", "h264", "--keyframe-every", "1"]),
        );
        let samples = video_samples(&rec);
        assert_eq!(samples.len(), 40, "{encoding}");
        let keyframes: Vec<usize> = (0..40).filter(|i| samples[*i].1).collect();
        assert_eq!(keyframes, [0, 5, 10, 15, 20, 25, 30, 35], "{encoding}");
        let times: Vec<u64> = samples.iter().map(|s| s.0).collect();
        // --start 4.4 s (frame 22): the context (2 s) and margin (0.5 s) begin at 1.9 s, between
        // the keyframes of 1 s and 2 s: the clip starts at frame 5
        let (start, end) = (times[22], times[32]);
        let out = dir.path().join(format!("{encoding}-video-clip.mcap"));
        clip(&rec, &out, &start.to_string(), &end.to_string(), &[]);
        let clipped = video_samples(&out);
        assert_eq!(clipped.len(), 28, "{encoding}: samples 5..=32");
        assert!(
            clipped[0].1,
            "{encoding}: the clip's first sample is a keyframe"
        );
        assert_eq!(clipped[0].0, times[5], "{encoding}");
        // the samples are the recorded ones, byte for byte
        let bytes = |p: &Path| -> Vec<Vec<u8>> {
            common::video_samples(p)
                .into_iter()
                .map(|(_, d)| d)
                .collect()
        };
        assert_eq!(bytes(&out), bytes(&rec)[5..33].to_vec(), "{encoding}");

        // the clip's frames have the whole recording's metrics, trajectory included
        let whole = eval_json(
            &rec,
            Some((start, end)),
            &dir.path().join(format!("{encoding}-video-whole.json")),
        );
        let from_clip = eval_json(
            &out,
            Some((start, end)),
            &dir.path().join(format!("{encoding}-video-clip.json")),
        );
        let (a, b) = (metrics_of(&whole), metrics_of(&from_clip));
        assert_eq!(a.len(), 11, "{encoding}: frames 22..=32");
        assert!(
            a.iter().filter(|m| !m[2].is_null()).count() >= 4,
            "{encoding}"
        );
        assert_eq!(
            a, b,
            "{encoding}: the clip's frames differ from the whole's"
        );
        // the whole clip replays without a sample it cannot decode
        let clip_all = eval_json(&out, None, &dir.path().join("video-clip-all.json"));
        assert_eq!(
            clip_all["frames"].as_array().unwrap().len(),
            28,
            "{encoding}: every sample of the clip gives a frame; problems: {}",
            clip_all["problems"]
        );
    }
}

fn private_records(path: &Path) -> Value {
    serde_json::from_str(&python_script(
        "private_records.py",
        &["list".as_ref(), path.as_os_str()],
    ))
    .unwrap()
}

/// The identifying strings `private_records.py add` writes: those a clip without `--deidentify`
/// copies (the private topic, its schema's name, the metadata records' names and values, the
/// attachment, the notes' text, the image channel's device serial, the payloads' frame id, the
/// annotations' clip id), and the header's library (which no clip copies).
pub(crate) fn private_strings() -> (Vec<String>, Vec<String>) {
    let v: Value =
        serde_json::from_str(&python_script("private_records.py", &["private".as_ref()])).unwrap();
    let list = |k: &str| -> Vec<String> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_owned())
            .collect()
    };
    (list("copied"), list("header"))
}

/// Every time and string field of every record and decoded payload of `path`, read with the
/// official readers and decoders (`deid_check.py`).
fn times_and_strings(path: &Path) -> Value {
    let v: Value =
        serde_json::from_str(&python_script("deid_check.py", &[path.as_os_str()])).unwrap();
    assert_eq!(v["errors"], Value::Array(vec![]), "{}", path.display());
    v
}

/// Every record of `path` read by the official reader, chunks decompressed, searched for
/// `strings`: `{"records": {type: count}, "hits": [[string, record type, field]]}`.
fn search_records(path: &Path, strings: &[String]) -> Value {
    let mut args: Vec<&std::ffi::OsStr> = vec!["search".as_ref(), path.as_os_str()];
    args.extend(strings.iter().map(std::ffi::OsStr::new));
    serde_json::from_str(&python_script("private_records.py", &args)).unwrap()
}

/// The topics of the Channel records.
fn channels(records: &Value) -> Vec<&str> {
    records["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect()
}

/// Bugs caught: `--deidentify` that keeps a metadata record (the patient's name), an attachment
/// (a consent form) or a channel outside the profile (the operator's notes) — its messages, or
/// only its Channel or Schema record (declared, no message) — or any of their strings anywhere
/// in the file (every record read decompressed by the official reader: a zstd chunk hides them
/// from a search of the raw bytes, and the summary's indexes repeat names); that keeps a kept
/// channel's private metadata (a device serial), the recorder's name in the header's library,
/// a payload's frame id (written by mcap-ros2-support's serialiser) or an annotation's clip id;
/// and, without it, a clip that silently drops them; a clip that drops the channels' QoS (a ROS 2
/// bag's, which rosbag2 needs), with or without `--deidentify`; a `CLIP.deid.json` that miscounts
/// what was left out or names any of it.
#[test]
fn deidentify_leaves_no_metadata_attachment_or_foreign_channel() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    recording(&rec, "ros2");
    let private = dir.path().join("private.mcap");
    python_script(
        "private_records.py",
        &["add".as_ref(), rec.as_os_str(), private.as_os_str()],
    );
    let before = private_records(&private);
    assert_eq!(before["metadata"].as_array().unwrap().len(), 2);
    assert_eq!(before["attachments"].as_array().unwrap().len(), 1);
    assert!(channels(&before).contains(&"/operator/notes"), "{before}");

    let kept_path = dir.path().join("kept.mcap");
    clip(&private, &kept_path, "4", "6", &[]);
    let kept = private_records(&kept_path);
    assert_eq!(kept["metadata"], before["metadata"]);
    assert_eq!(kept["attachments"], before["attachments"]);
    assert!(kept["topics"].get("/operator/notes").is_some(), "{kept}");
    assert_eq!(channels(&kept), channels(&before));
    let image_metadata = &before["channel_metadata"]["/endoscope/image/compressed"];
    assert!(
        image_metadata.get("offered_qos_profiles").is_some(),
        "{before}"
    );
    assert_eq!(kept["channel_metadata"], before["channel_metadata"]);

    let clean_path = dir.path().join("clean.mcap");
    clip(&private, &clean_path, "4", "6", &["--deidentify"]);
    let clean = private_records(&clean_path);
    assert_eq!(clean["metadata"], Value::Array(vec![]), "{clean}");
    assert_eq!(clean["attachments"], Value::Array(vec![]), "{clean}");
    let topics = clean["topics"].as_object().unwrap();
    assert!(topics.get("/operator/notes").is_none(), "{clean}");
    assert!(image_metadata.get("device_serial").is_some(), "{before}");
    assert_eq!(
        clean["channel_metadata"]["/endoscope/image/compressed"],
        serde_json::json!({
            "offered_qos_profiles": image_metadata["offered_qos_profiles"]
        }),
        "the QoS kept, the device serial left out"
    );
    assert!(
        topics.contains_key("/endoscope/image/compressed"),
        "{clean}"
    );
    // The channels are those of the Channel records (one declared without a message counts):
    // the kept clip's, less the notes; no schema but the profile's.
    let want: Vec<&str> = channels(&kept)
        .into_iter()
        .filter(|t| *t != "/operator/notes")
        .collect();
    assert_eq!(
        channels(&clean),
        want,
        "the Channel records of the de-identified clip"
    );
    assert!(
        !clean["schemas"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s == "operator.Note"),
        "the Schema records of the de-identified clip: {}",
        clean["schemas"]
    );
    // Every record, decompressed: the search finds each private string in the private file and
    // in the clip without `--deidentify`, and none in the de-identified clip.
    let (copied, header) = private_strings();
    let strings: Vec<String> = copied.iter().chain(&header).cloned().collect();
    for (path, what, expected) in [
        (&private, "the private file", &strings),
        (&kept_path, "the kept clip", &copied),
    ] {
        let found = search_records(path, &strings);
        for s in expected {
            assert!(
                found["hits"].as_array().unwrap().iter().any(|h| h[0] == *s),
                "{what}: the search does not find {s:?}: {found}"
            );
        }
    }
    let found = search_records(&clean_path, &strings);
    assert!(
        found["records"]["Message"].as_u64().unwrap() > 0,
        "the search read the clip's messages: {found}"
    );
    assert_eq!(
        found["hits"],
        Value::Array(vec![]),
        "private strings in the de-identified clip's records"
    );
    // the bytes of the file hold no trace of them either
    let bytes = std::fs::read(&clean_path).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    for s in &strings {
        assert!(!text.contains(s.as_str()), "{s:?} in the clip's bytes");
    }
    // the decoded payloads' strings are the fixed ones; the header names the tool
    let decoded = times_and_strings(&clean_path);
    assert!(
        decoded["library"]
            .as_str()
            .unwrap()
            .starts_with("esd-replay clip "),
        "{}",
        decoded["library"]
    );
    let fields = decoded["strings"].as_object().unwrap();
    let frame_ids: Vec<&String> = fields.keys().filter(|k| k.ends_with("frame_id")).collect();
    assert_eq!(
        frame_ids.len(),
        4,
        "every payload schema's frame_id: {fields:?}"
    );
    for k in frame_ids {
        assert_eq!(fields[k], serde_json::json!([deid::FRAME_ID]), "{k}");
    }
    assert_eq!(
        fields["esd.DissectionAnnotation:clip"],
        serde_json::json!(["clip-1"])
    );
    // what was done, beside the clip: counts, no recorded value
    let record_path = clean_path.with_extension("deid.json");
    let record: Value = serde_json::from_slice(&std::fs::read(&record_path).unwrap()).unwrap();
    assert_eq!(record["epoch_ns"], deid::EPOCH_NS, "{record}");
    assert_eq!(record["times_shifted"], true, "{record}");
    assert_eq!(
        record["left_out"],
        serde_json::json!({"metadata_records": 2, "attachments": 1, "channels": 1,
                           "undecodable_messages": 0}),
    );
    let record_text = record.to_string();
    for s in &strings {
        assert!(!record_text.contains(s.as_str()), "{s:?} in {record_text}");
    }
    assert!(
        !kept_path.with_extension("deid.json").exists(),
        "a record beside a clip that was not de-identified"
    );
}

/// Bugs caught: a time left as recorded (a date) anywhere in a de-identified clip — a record's
/// (log, publish, chunk, index, statistics times) or a payload's (ROS 2 and ROS 1
/// `header.stamp`, foxglove `timestamp`, the annotations' `image_timestamp_ns`, video samples) —
/// read with the official readers and decoders (mcap, mcap-protobuf-support,
/// mcap-ros2-support, rosbags for ROS 1), in every encoding and for H.264 video; a time field lost
/// on the way (re-encoded without it); times shifted by other offsets (the images' and the
/// annotations' apart: no trajectory metrics) or not exactly (other intervals); per-frame metrics
/// that differ from the same clip's not de-identified by more than the tolerance of its frames
/// encoded again (`deid_frames::metrics_within`); `clip` printing a recorded time, or a
/// `--start`/`--end` that does not replay the window asked for in the de-identified clip.
#[test]
fn deidentify_shifts_every_time_to_the_epoch_and_keeps_the_metrics() {
    let dir = tempfile::tempdir().unwrap();
    for (encoding, video) in [
        ("protobuf", false),
        ("ros2", false),
        ("ros1", false),
        ("json", false),
        ("protobuf", true),
    ] {
        let name = format!("{encoding}{}", if video { "-video" } else { "" });
        let rec = dir.path().join(format!("{name}.mcap"));
        let mut synth = bin();
        synth
            .arg("synth")
            .arg("-o")
            .arg(&rec)
            .args([
                "--frames", "40", "--fps", "5", "--size", "160x128", "--seed", "7",
            ])
            .args(["--annotate-every", "0.4", "--encoding", encoding]);
        if video {
            synth.args(["--video", "h264", "--keyframe-every", "1"]);
        }
        run_ok(&mut synth);
        let plain_path = dir.path().join(format!("{name}-plain.mcap"));
        let deid_path = dir.path().join(format!("{name}-deid.mcap"));
        clip(&rec, &plain_path, "4", "6", &[]);
        let printed = run_ok(
            bin()
                .arg("clip")
                .arg(&rec)
                .args(["--start", "4", "--end", "6", "--deidentify", "-o"])
                .arg(&deid_path),
        );
        let stderr = String::from_utf8_lossy(&printed.stderr).into_owned();
        let plain = times_and_strings(&plain_path);
        let deid = times_and_strings(&deid_path);
        let log_times = &plain["times"]["Message.log_time"];
        let (first_ns, last_ns) = (
            log_times[0].as_u64().unwrap(),
            log_times[1].as_u64().unwrap(),
        );
        assert!(
            first_ns > 1_700_000_000_000_000_000,
            "{name}: a recorded date"
        );
        let length_ns = last_ns - first_ns;
        let times = deid["times"].as_object().unwrap();
        assert_eq!(
            times.keys().collect::<Vec<_>>(),
            plain["times"]
                .as_object()
                .unwrap()
                .keys()
                .collect::<Vec<_>>(),
            "{name}: every time field of the clip is in the de-identified clip"
        );
        // (`header.stamp` in ROS, `timestamp` in foxglove schemas)
        for payload in ["stamp", "image_timestamp_ns"] {
            assert!(
                times
                    .keys()
                    .any(|k| k.contains(':') && k.ends_with(payload)),
                "{name}: no payload field {payload}: {times:?}"
            );
        }
        let window = deid::EPOCH_NS..=deid::EPOCH_NS + length_ns;
        for (field, range) in times {
            let (lo, hi) = (range[0].as_u64().unwrap(), range[1].as_u64().unwrap());
            assert!(
                window.contains(&lo) && window.contains(&hi),
                "{name}: {field} spans {lo}..={hi} ns, not within the epoch plus the clip's \
                 {length_ns} ns"
            );
        }
        // the same frames, the same metrics, at the same intervals
        let a = metrics_of(&eval_json(
            &plain_path,
            None,
            &dir.path().join("plain.json"),
        ));
        let b = metrics_of(&eval_json(&deid_path, None, &dir.path().join("deid.json")));
        assert_eq!(
            a.len(),
            if video { 26 } else { 23 },
            "{name}: frames 8..=30 (video: 5..=30)"
        );
        assert!(a.iter().filter(|m| !m[2].is_null()).count() >= 4, "{name}");
        for (x, y) in a.iter().zip(&b) {
            let shifted = x[1].as_u64().unwrap() - first_ns + deid::EPOCH_NS;
            assert_eq!(y[1].as_u64().unwrap(), shifted, "{name}: frame {}", x[0]);
        }
        // (the frames are blacked outside the field of view and encoded again, item 2: their
        // metrics within the stated tolerance)
        crate::deid_frames::metrics_within(&name, &a, &b);
        // what `clip` prints: no recorded time (no absolute nanoseconds), and the --start/--end
        // (seconds from the clip's start) that replay the window asked for: frames 20..=30
        assert!(
            stderr
                .split(|c: char| !c.is_ascii_digit())
                .all(|digits| digits.len() < 13),
            "{name}: an absolute time printed: {stderr}"
        );
        let words: Vec<&str> = stderr
            .split("replay its frames with ")
            .nth(1)
            .unwrap_or_else(|| panic!("{name}: {stderr}"))
            .split_whitespace()
            .collect();
        assert_eq!((words[0], words[2]), ("--start", "--end"), "{stderr}");
        let window_json = dir.path().join("deid-window.json");
        run_ok(
            bin()
                .arg("eval")
                .arg(&deid_path)
                .args(["--backend", "tract", "--workers", "2", "--json"])
                .arg(&window_json)
                .args(["--start", words[1], "--end", words[3]]),
        );
        let window: Value = serde_json::from_slice(&std::fs::read(&window_json).unwrap()).unwrap();
        // (the same frames and metrics; a ranged replay numbers its frames from 0)
        let unnumbered = |m: &[Value]| -> Vec<Value> {
            m.iter()
                .map(|f| Value::Array(f.as_array().unwrap()[1..].to_vec()))
                .collect()
        };
        assert_eq!(
            unnumbered(&metrics_of(&window)),
            unnumbered(&b[b.len() - 11..]),
            "{name}: the printed --start {} --end {}",
            words[1],
            words[3]
        );
    }
}

/// Bug caught: a clip outside the recording written empty instead of refused (with the span).
#[test]
fn clip_outside_the_recording_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    recording(&rec, "protobuf");
    let out = dir.path().join("out.mcap");
    let o = bin()
        .arg("clip")
        .arg(&rec)
        .args(["--start", "100", "--end", "200", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--start/--end select nothing"));
    assert!(!out.exists());
}
