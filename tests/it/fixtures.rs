//! Recordings written by other writers — the official Python MCAP writers (`mcap_ros2`,
//! `mcap_protobuf` with foxglove's schemas, the plain `mcap` writer with JSON, and with ROS 1
//! messages serialised by `rosbags` as `mcap convert` lays out a rosbag) — decode to exactly the
//! values they wrote. The fixtures and their values (`tests/fixtures/expected.json`) are made by
//! `tests/python/make_fixtures.py` and committed, so only the regeneration test needs Python.

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::{bin, python, repo_root, run_ok, sha256_hex};
use esd_recording::codec::{MessageKind, Unsupported, channel_spec};
use esd_recording::messages::{ImageMsg, ImagePayload, Message, PixelEncoding};
use esd_recording::profile::WireEncoding;
use esd_recording::source::{McapFile, ReadOptions, SchemaRegistry, Source};
use serde_json::Value;

fn fixtures_dir() -> PathBuf {
    repo_root().join("tests/fixtures")
}

fn expected() -> Value {
    let text =
        std::fs::read_to_string(fixtures_dir().join("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("expected.json parses")
}

/// One file's expectations, with a variant's messages taken from the file it repeats.
fn expected_for(all: &Value, name: &str) -> (Value, Value) {
    let file = &all["files"][name];
    assert!(file.is_object(), "expected.json has no entry for {name}");
    let content = match file.get("same_messages_as") {
        Some(Value::String(other)) => &all["files"][other.as_str()],
        _ => file,
    };
    (file.clone(), content.clone())
}

/// What the library makes of a file: per topic, the decoded messages with their log times (file
/// order), and the channels it skipped as outside the profile (schema name, message count).
#[derive(Default)]
struct Decoded {
    topics: BTreeMap<String, Vec<(u64, Message)>>,
    skipped: BTreeMap<String, (String, u64)>,
}

fn decode(path: &Path) -> Decoded {
    let file = McapFile::open(path).expect("opens");
    let mut registry = SchemaRegistry::default();
    let mut out = Decoded::default();
    let mut source = Source::new(&file, ReadOptions::default());
    for msg in source.by_ref() {
        let topic = msg.channel.topic.clone();
        match registry.decoder(&msg.channel) {
            Ok(d) => {
                let decoded = d
                    .decode(&msg.data)
                    .unwrap_or_else(|e| panic!("{topic} at {}: {e}", msg.log_time_ns));
                assert_eq!(d.kind(), MessageKind::of(&decoded), "{topic}");
                out.topics
                    .entry(topic)
                    .or_default()
                    .push((msg.log_time_ns, decoded));
            }
            Err(Unsupported::UnknownSchema) => {
                let schema = msg.channel.schema_name.clone();
                out.skipped.entry(topic).or_insert((schema, 0)).1 += 1;
            }
            Err(Unsupported::Invalid(why)) => panic!("{topic}: {why}"),
        }
    }
    assert!(source.problems().is_empty(), "{:?}", source.problems());
    out
}

/// Equal, or within 1e-12 (relative): serde_json as the crate builds it (without
/// `float_roundtrip`) may read a decimal 1 ulp off, in expected.json as in JSON messages.
fn float_eq(expected: f64, got: f64) -> bool {
    expected == got || (expected - got).abs() <= 1e-12 * expected.abs().max(1.0)
}

fn assert_floats(expected: &Value, got: &[f64], at: &str) {
    let expected = expected
        .as_array()
        .unwrap_or_else(|| panic!("{at}: no array"));
    assert_eq!(expected.len(), got.len(), "{at}: lengths");
    for (i, (e, g)) in expected.iter().zip(got).enumerate() {
        let e = e.as_f64().unwrap_or_else(|| panic!("{at}[{i}]: no number"));
        assert!(float_eq(e, *g), "{at}[{i}]: expected {e}, decoded {g}");
    }
}

fn assert_points(expected: &Value, got: &[Vec<[f64; 2]>], at: &str) {
    let expected = expected.as_array().expect("a list of polylines");
    assert_eq!(expected.len(), got.len(), "{at}: lengths");
    for (i, (e, g)) in expected.iter().zip(got).enumerate() {
        let e = e.as_array().expect("a polyline");
        assert_eq!(e.len(), g.len(), "{at}[{i}]: points");
        for (j, (ep, gp)) in e.iter().zip(g).enumerate() {
            assert_floats(ep, gp, &format!("{at}[{i}][{j}]"));
        }
    }
}

fn u64_of(v: &Value, at: &str) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("{at}: no integer in expected.json"))
}

fn str_of<'a>(v: &'a Value, at: &str) -> &'a str {
    v.as_str()
        .unwrap_or_else(|| panic!("{at}: no string in expected.json"))
}

fn assert_image_header(e: &Value, img: &ImageMsg, at: &str) {
    assert_eq!(img.stamp_ns, u64_of(&e["stamp_ns"], at), "{at}: stamp_ns");
    assert_eq!(img.frame_id, str_of(&e["frame_id"], at), "{at}: frame_id");
}

fn assert_bytes(e: &Value, data: &[u8], at: &str) {
    assert_eq!(data.len() as u64, u64_of(&e["bytes"], at), "{at}: bytes");
    assert_eq!(sha256_hex(data), str_of(&e["sha256"], at), "{at}: sha256");
}

/// One decoded message against its expected values (`kind` as `MessageKind`'s variant name).
fn assert_message(e: &Value, kind: &str, got: &Message, at: &str) {
    assert_eq!(format!("{:?}", MessageKind::of(got)), kind, "{at}: kind");
    match got {
        Message::Image(img) => {
            assert_image_header(e, img, at);
            match &img.payload {
                ImagePayload::Compressed { format, data } => {
                    assert_eq!(format, str_of(&e["format"], at), "{at}: format");
                    assert_bytes(e, data, at);
                    // The bytes are a real image of the size written.
                    let decoded = image::load_from_memory(data)
                        .unwrap_or_else(|err| panic!("{at}: {format} does not decode: {err}"));
                    assert_eq!(
                        (decoded.width(), decoded.height()),
                        (
                            u64_of(&e["pixels"]["width"], at) as u32,
                            u64_of(&e["pixels"]["height"], at) as u32
                        ),
                        "{at}: pixel size"
                    );
                }
                ImagePayload::Video { format, data } => {
                    assert_eq!(format, str_of(&e["format"], at), "{at}: format");
                    assert_bytes(e, data, at);
                }
                ImagePayload::Raw {
                    width,
                    height,
                    encoding,
                    step,
                    data,
                } => {
                    assert_eq!(u64::from(*width), u64_of(&e["width"], at), "{at}: width");
                    assert_eq!(u64::from(*height), u64_of(&e["height"], at), "{at}: height");
                    assert_eq!(encoding, str_of(&e["encoding"], at), "{at}: encoding");
                    assert_eq!(u64::from(*step), u64_of(&e["step"], at), "{at}: step");
                    assert_bytes(e, data, at);
                    // The replay understands the layout: a known encoding, rows that fit the step.
                    let px = PixelEncoding::parse(encoding)
                        .unwrap_or_else(|| panic!("{at}: encoding {encoding:?} not understood"));
                    assert!(
                        *step >= width * px.bytes_per_pixel(),
                        "{at}: step too short"
                    );
                    assert_eq!(data.len(), (step * height) as usize, "{at}: data size");
                }
            }
        }
        Message::JointState(j) => {
            assert_eq!(j.stamp_ns, u64_of(&e["stamp_ns"], at), "{at}: stamp_ns");
            assert_eq!(j.frame_id, str_of(&e["frame_id"], at), "{at}: frame_id");
            let names: Vec<&str> = e["name"]
                .as_array()
                .expect("names")
                .iter()
                .map(|n| str_of(n, at))
                .collect();
            assert_eq!(j.name, names, "{at}: names");
            assert_floats(&e["position"], &j.position, &format!("{at}: position"));
            assert_floats(&e["velocity"], &j.velocity, &format!("{at}: velocity"));
            assert_floats(&e["effort"], &j.effort, &format!("{at}: effort"));
        }
        Message::TipPose(t) => {
            assert_eq!(t.stamp_ns, u64_of(&e["stamp_ns"], at), "{at}: stamp_ns");
            assert_eq!(t.frame_id, str_of(&e["frame_id"], at), "{at}: frame_id");
            assert_floats(&e["position"], &t.position_m, &format!("{at}: position"));
            assert_floats(
                &e["orientation"],
                &t.orientation_xyzw,
                &format!("{at}: orientation"),
            );
        }
        Message::CameraModel(c) => {
            assert_eq!(c.stamp_ns, u64_of(&e["stamp_ns"], at), "{at}: stamp_ns");
            assert_eq!(c.frame_id, str_of(&e["frame_id"], at), "{at}: frame_id");
            assert_eq!(u64::from(c.width), u64_of(&e["width"], at), "{at}: width");
            assert_eq!(
                u64::from(c.height),
                u64_of(&e["height"], at),
                "{at}: height"
            );
            assert_eq!(
                c.distortion_model,
                str_of(&e["distortion_model"], at),
                "{at}: distortion_model"
            );
            assert_floats(&e["D"], &c.d, &format!("{at}: D"));
            assert_floats(&e["K"], &c.k, &format!("{at}: K"));
            assert_floats(&e["R"], &c.r, &format!("{at}: R"));
            assert_floats(&e["P"], &c.p, &format!("{at}: P"));
        }
        Message::Annotation(a) => {
            assert_eq!(
                a.image_timestamp_ns,
                u64_of(&e["image_timestamp_ns"], at),
                "{at}: image_timestamp_ns"
            );
            assert_eq!(
                u64::from(a.image_width),
                u64_of(&e["image_width"], at),
                "{at}: image_width"
            );
            assert_eq!(
                u64::from(a.image_height),
                u64_of(&e["image_height"], at),
                "{at}: image_height"
            );
            assert_points(
                &e["trajectories"],
                &a.trajectories,
                &format!("{at}: trajectories"),
            );
            assert_points(
                &e["safety_margins"],
                &a.safety_margins,
                &format!("{at}: safety_margins"),
            );
            assert_eq!(a.clip.as_deref(), e["clip"].as_str(), "{at}: clip");
        }
    }
}

/// Every message of a fixture decodes to the values written, topic by topic and in log-time
/// order; the channels outside the profile are skipped, not fatal; the layout is the one claimed.
fn check_fixture(name: &str) {
    let all = expected();
    let (file, content) = expected_for(&all, name);
    let path = fixtures_dir().join(name);
    let decoded = decode(&path);

    let topics = content["topics"].as_object().expect("topics");
    assert_eq!(
        decoded.topics.keys().collect::<Vec<_>>(),
        topics.keys().collect::<Vec<_>>(),
        "{name}: decoded topics"
    );
    let mut total = 0;
    for (topic, t) in topics {
        let messages = t["messages"].as_array().expect("messages");
        let got = &decoded.topics[topic];
        assert_eq!(got.len(), messages.len(), "{name} {topic}: message count");
        for (i, (e, (log_time, m))) in messages.iter().zip(got).enumerate() {
            let at = format!("{name} {topic} #{i}");
            assert_eq!(*log_time, u64_of(&e["log_time_ns"], &at), "{at}: log time");
            assert_message(e, str_of(&t["kind"], &at), m, &at);
        }
        total += got.len() as u64;
    }

    let skipped: BTreeMap<String, (String, u64)> = content["skipped"]
        .as_object()
        .expect("skipped")
        .iter()
        .map(|(topic, s)| {
            let schema = str_of(&s["schema"], topic).to_owned();
            (topic.clone(), (schema, u64_of(&s["messages"], topic)))
        })
        .collect();
    assert!(
        !skipped.is_empty(),
        "{name}: every fixture has a channel to skip"
    );
    assert_eq!(decoded.skipped, skipped, "{name}: skipped channels");
    total += skipped.values().map(|(_, n)| n).sum::<u64>();

    let summary = mcap::Summary::read(McapFile::open(&path).unwrap().bytes())
        .expect("summary reads")
        .expect("the writers write a summary");
    assert_eq!(
        summary.stats.as_ref().map(|s| s.message_count),
        Some(total),
        "{name}: statistics"
    );
    let compressions: Vec<&str> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.as_str())
        .collect();
    if file["chunked"] == true {
        assert!(!compressions.is_empty(), "{name}: chunks");
        assert!(
            compressions.iter().all(|c| *c == file["compression"]),
            "{name}: chunk compression {compressions:?}"
        );
    } else {
        assert!(compressions.is_empty(), "{name}: no chunks");
    }
}

#[test]
fn ros2_mcap_decodes_to_the_values_mcap_ros2_wrote() {
    check_fixture("ros2.mcap");
}

#[test]
fn ros2_lz4_mcap_decodes_to_the_same_values() {
    check_fixture("ros2_lz4.mcap");
}

#[test]
fn ros1_mcap_decodes_to_the_values_rosbags_wrote() {
    check_fixture("ros1.mcap");
}

/// Catches a ROS 1 definition of the writer that differs from what a ROS 1 recorder stores (ROS 2
/// field names, ROS 2's Quaternion defaults, a missing dependency): `synth --encoding ros1` writes
/// for each kind the full definition rosbags generates for it, byte for byte.
#[test]
fn the_ros1_writer_stores_the_definitions_rosbags_generates() {
    let path = fixtures_dir().join("ros1.mcap");
    let summary = mcap::Summary::read(McapFile::open(&path).unwrap().bytes())
        .expect("summary reads")
        .expect("a summary");
    let mut checked = Vec::new();
    for schema in summary.schemas.values() {
        let Some(kind) = MessageKind::from_schema_name(&schema.name) else {
            continue;
        };
        let spec = channel_spec(kind, WireEncoding::Ros1).unwrap();
        assert_eq!(spec.schema_name, schema.name);
        assert_eq!(spec.schema_encoding.as_ref(), schema.encoding);
        assert_eq!(
            String::from_utf8_lossy(&spec.schema_data),
            String::from_utf8_lossy(&schema.data),
            "{}",
            schema.name
        );
        checked.push(kind);
    }
    checked.sort();
    checked.dedup();
    assert_eq!(
        checked,
        [
            MessageKind::CompressedImage,
            MessageKind::RawImage,
            MessageKind::JointState,
            MessageKind::TipPose,
            MessageKind::CameraModel
        ]
    );
}

#[test]
fn foxglove_protobuf_mcap_decodes_to_the_values_mcap_protobuf_wrote() {
    check_fixture("foxglove_protobuf.mcap");
}

#[test]
fn json_mcap_decodes_to_the_values_the_mcap_writer_wrote() {
    check_fixture("json.mcap");
}

#[test]
fn json_unchunked_mcap_decodes_to_the_same_values() {
    check_fixture("json_unchunked.mcap");
}

fn fixture_files() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(fixtures_dir())
        .expect("tests/fixtures")
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".mcap"))
        .collect();
    names.sort();
    names
}

#[test]
fn every_fixture_file_has_expected_values_and_a_test() {
    let all = expected();
    let listed: Vec<&String> = all["files"].as_object().unwrap().keys().collect();
    assert_eq!(fixture_files().iter().collect::<Vec<_>>(), listed);
    // The per-file tests above name each one.
    let this = std::fs::read_to_string(repo_root().join("tests/it/fixtures.rs")).unwrap();
    for name in &listed {
        assert!(
            this.contains(&format!("check_fixture(\"{name}\")")),
            "{name} has no test"
        );
    }
}

#[test]
fn inspect_lists_the_channels_outside_the_profile_as_skipped() {
    let all = expected();
    for name in fixture_files() {
        let (file, content) = expected_for(&all, &name);
        let out = run_ok(
            bin()
                .arg("inspect")
                .arg("--json")
                .arg(fixtures_dir().join(&name)),
        );
        let report: Value = serde_json::from_slice(&out.stdout).expect("inspect --json");
        assert_eq!(report["profile"], file["profile"], "{name}: profile");
        // Channels outside the profile are reported as skipped, roles a fixture lacks as missing;
        // nothing else is a problem in these files.
        for p in report["problems"].as_array().expect("problems") {
            assert!(
                p["kind"] == "unknown_schema" || p["kind"] == "missing_channel",
                "{name}: {p}"
            );
        }
        assert!(
            report["problem_counts"]["unknown_schema"].as_u64() > Some(0),
            "{name}"
        );
        let channels = report["channels"].as_array().expect("channels");
        let channel = |topic: &str| {
            channels
                .iter()
                .find(|c| c["topic"] == topic)
                .unwrap_or_else(|| panic!("{name}: inspect does not list {topic}"))
        };
        let mut total = 0;
        for (topic, t) in content["topics"].as_object().unwrap() {
            let c = channel(topic);
            let count = t["messages"].as_array().unwrap().len() as u64;
            assert_eq!(c["decoder"], "ok", "{name} {topic}");
            assert_eq!(c["schema"], t["schema"], "{name} {topic}");
            assert_eq!(c["messages"].as_u64(), Some(count), "{name} {topic}");
            assert_eq!(c["decode_errors"], 0, "{name} {topic}");
            total += count;
        }
        for (topic, s) in content["skipped"].as_object().unwrap() {
            let c = channel(topic);
            assert_eq!(c["decoder"], "unknown schema (skipped)", "{name} {topic}");
            assert_eq!(c["schema"], s["schema"], "{name} {topic}");
            assert_eq!(c["messages"], s["messages"], "{name} {topic}");
            assert_eq!(c["role"], Value::Null, "{name} {topic}");
            total += s["messages"].as_u64().unwrap();
        }
        assert_eq!(
            channels.len(),
            content["topics"].as_object().unwrap().len()
                + content["skipped"].as_object().unwrap().len()
        );
        assert_eq!(report["messages"].as_u64(), Some(total), "{name}: messages");
        // Chunked files with a summary are read through the chunk index.
        assert_eq!(
            report["read_mode"] == "indexed",
            file["chunked"] == true,
            "{name}: read mode"
        );
        // The profile's default topics take their roles.
        assert_eq!(
            report["roles"]["image"], "/endoscope/image/compressed",
            "{name}"
        );
        assert_eq!(
            report["roles"]["camera_info"], "/endoscope/camera_info",
            "{name}"
        );
    }
}

/// The script still writes exactly the committed fixtures (needs the Python environment of
/// `tests/python/setup.sh`, like the interop tests).
#[test]
fn make_fixtures_reproduces_the_committed_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(python())
        .arg(repo_root().join("tests/python/make_fixtures.py"))
        .arg(dir.path())
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "make_fixtures.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut written: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    written.sort();
    let mut committed = fixture_files();
    committed.push("expected.json".into());
    committed.sort();
    assert_eq!(written, committed);
    for name in &written {
        let fresh = std::fs::read(dir.path().join(name)).unwrap();
        let kept = std::fs::read(fixtures_dir().join(name)).unwrap();
        assert!(
            fresh == kept,
            "tests/fixtures/{name} differs from what make_fixtures.py writes now: regenerate with \
             `.venv/bin/python tests/python/make_fixtures.py` and review the diff"
        );
    }
}
