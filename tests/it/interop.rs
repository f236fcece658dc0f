//! Our MCAP files read back by the official Python reader and decoders (`mcap`, `mcap_ros2`,
//! `mcap_ros1`, `mcap_protobuf`), compared with `inspect --json` and with this crate's own
//! decoding; a ROS 1 recording, ours and one written by outside writers, replays like the others.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{bin, decode_all, metrics_of, python_script, run_ok, synth};
use esd_recording::messages::Message;
use serde_json::Value;

fn read_with_python(path: &Path) -> Value {
    serde_json::from_str(&python_script("read_mcap.py", &[path.as_os_str()])).expect("json")
}

fn expected_schemas(encoding: &str) -> BTreeMap<&'static str, &'static str> {
    let (image, tip, camera, joints) = match encoding {
        "ros2" => (
            "sensor_msgs/msg/CompressedImage",
            "geometry_msgs/msg/PoseStamped",
            "sensor_msgs/msg/CameraInfo",
            "sensor_msgs/msg/JointState",
        ),
        "ros1" => (
            "sensor_msgs/CompressedImage",
            "geometry_msgs/PoseStamped",
            "sensor_msgs/CameraInfo",
            "sensor_msgs/JointState",
        ),
        _ => (
            "foxglove.CompressedImage",
            "foxglove.PoseInFrame",
            "foxglove.CameraCalibration",
            "sensor_msgs/msg/JointState",
        ),
    };
    BTreeMap::from([
        ("/endoscope/image/compressed", image),
        ("/robot/left/tip", tip),
        ("/robot/right/tip", tip),
        ("/endoscope/camera_info", camera),
        ("/robot/left/joint_states", joints),
        ("/robot/right/joint_states", joints),
        ("/annotations/dissection", "esd.DissectionAnnotation"),
    ])
}

/// Floats compared with a relative tolerance, everything else exactly.
fn assert_same(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-9 * x.abs().max(1.0), "{at}: {x} != {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_same(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}: fields"
            );
            for (k, v) in x {
                assert_same(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn every_encoding_decodes_with_the_official_readers_to_the_same_content() {
    let dir = tempfile::tempdir().unwrap();
    let mut decoded = BTreeMap::new();
    for encoding in ["protobuf", "ros2", "ros1", "json"] {
        let path = dir.path().join(format!("{encoding}.mcap"));
        synth(&path, &["--encoding", encoding]);
        let official = read_with_python(&path);
        let inspect: Value =
            serde_json::from_slice(&run_ok(bin().arg("inspect").arg("--json").arg(&path)).stdout)
                .unwrap();

        let profile = match encoding {
            "ros2" | "ros1" => encoding,
            _ => "",
        };
        assert_eq!(official["profile"], profile);
        let topics = official["topics"].as_object().unwrap();
        let schemas = expected_schemas(encoding);
        assert_eq!(
            topics.keys().map(String::as_str).collect::<Vec<_>>().len(),
            schemas.len()
        );
        let mut total = 0;
        for (topic, schema) in &schemas {
            let t = &topics[*topic];
            assert_eq!(t["schema"], *schema, "{encoding} {topic}");
            assert_eq!(
                t["errors"].as_array().unwrap().len(),
                0,
                "{encoding} {topic}: {}",
                t["errors"]
            );
            let count = t["count"].as_u64().unwrap();
            assert_eq!(t["messages"].as_array().unwrap().len() as u64, count);
            let ours = inspect["channels"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["topic"] == *topic)
                .expect("inspect lists the channel");
            assert_eq!(ours["messages"].as_u64(), Some(count), "{encoding} {topic}");
            assert_eq!(ours["schema"], *schema);
            assert_eq!(ours["decoder"], "ok");
            total += count;
        }
        assert_eq!(inspect["messages"].as_u64(), Some(total));
        assert_eq!(official["summary_message_count"].as_u64(), Some(total));
        assert_eq!(inspect["image"]["frames"], 12);
        assert_eq!(inspect["image"]["width"], 160);
        assert_eq!(
            inspect["annotations"]["count"].as_u64(),
            Some(topics["/annotations/dissection"]["count"].as_u64().unwrap())
        );

        // The official decoding equals ours, field by field.
        let ours = decode_all(&path);
        let tips: Vec<&Message> = ours
            .iter()
            .filter(|(t, ..)| t == "/robot/right/tip")
            .map(|(_, _, m)| m)
            .collect();
        for (m, theirs) in tips
            .iter()
            .zip(topics["/robot/right/tip"]["messages"].as_array().unwrap())
        {
            let Message::TipPose(p) = m else { panic!() };
            assert_same(
                &serde_json::json!(p.position_m),
                &theirs["position"],
                "tip position",
            );
            assert_same(
                &serde_json::json!(p.orientation_xyzw),
                &theirs["orientation"],
                "tip orientation",
            );
            assert_eq!(theirs["stamp_ns"].as_u64(), Some(p.stamp_ns));
        }
        let annotations: Vec<Value> = ours
            .iter()
            .filter_map(|(_, _, m)| match m {
                Message::Annotation(a) => Some(serde_json::to_value(a).unwrap()),
                _ => None,
            })
            .collect();
        for (a, theirs) in annotations.iter().zip(
            topics["/annotations/dissection"]["messages"]
                .as_array()
                .unwrap(),
        ) {
            let mut theirs = theirs.clone();
            theirs.as_object_mut().unwrap().remove("log_time_ns");
            assert_same(a, &theirs, "annotation");
        }
        decoded.insert(encoding, official);
    }
    // The encodings carry the same content (images byte for byte: same JPEG digests).
    let reference = &decoded["protobuf"]["topics"];
    for encoding in ["ros2", "ros1", "json"] {
        for topic in expected_schemas("protobuf").keys() {
            assert_same(
                &reference[*topic]["messages"],
                &decoded[encoding]["topics"][*topic]["messages"],
                &format!("{encoding} {topic}"),
            );
        }
    }
}

fn inspect_json(path: &Path) -> Value {
    serde_json::from_slice(&run_ok(bin().arg("inspect").arg("--json").arg(path)).stdout).unwrap()
}

/// `eval` on a recording: the report's per-frame metrics (frame, log time, trajectory,
/// confidence and tip metrics).
fn per_frame_metrics(path: &Path, dir: &Path) -> Vec<Value> {
    let json = dir.join(format!(
        "{}.json",
        path.file_stem().unwrap().to_string_lossy()
    ));
    run_ok(bin().arg("eval").arg(path).arg("--json").arg(&json));
    let report: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    metrics_of(&report)
}

/// Catches a ROS 1 recording that decodes but does not replay (a channel without its role, a
/// kind read with another's form): `synth --encoding ros1` finds every role and gives, frame by
/// frame, the metrics of the protobuf and ros2 recordings of the same seed.
#[test]
fn a_ros1_recording_replays_with_every_role_and_the_same_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let mut metrics = BTreeMap::new();
    for encoding in ["protobuf", "ros2", "ros1"] {
        let path = dir.path().join(format!("{encoding}.mcap"));
        synth(&path, &["--encoding", encoding]);
        let roles = &inspect_json(&path)["roles"];
        for role in [
            "image",
            "joints_left",
            "joints_right",
            "tip_left",
            "tip_right",
            "camera_info",
            "annotation",
        ] {
            assert!(roles[role].is_string(), "{encoding}: no {role} in {roles}");
        }
        metrics.insert(encoding, per_frame_metrics(&path, dir.path()));
    }
    assert_eq!(metrics["ros1"].len(), 12);
    assert!(
        metrics["ros1"].iter().any(|m| m[2].is_object()),
        "annotated frames have trajectory metrics: {:?}",
        metrics["ros1"]
    );
    assert_eq!(metrics["ros1"], metrics["protobuf"]);
    assert_eq!(metrics["ros1"], metrics["ros2"]);
}

/// Catches an outside-written ROS 1 recording (rosbags' messages in `mcap convert`'s layout) that
/// loses a role or a value on the way to the models: it replays with the roles and the per-frame
/// metrics of the ROS 2 fixture holding the same content.
#[test]
fn the_outside_written_ros1_fixture_replays_like_the_ros2_one() {
    let dir = tempfile::tempdir().unwrap();
    let fixtures = common::repo_root().join("tests/fixtures");
    let (ros1, ros2) = (fixtures.join("ros1.mcap"), fixtures.join("ros2.mcap"));
    let roles = inspect_json(&ros1)["roles"].clone();
    assert_eq!(roles, inspect_json(&ros2)["roles"]);
    for role in [
        "image",
        "joints_left",
        "joints_right",
        "tip_left",
        "tip_right",
        "camera_info",
        "gt_confidence",
    ] {
        assert!(roles[role].is_string(), "no {role} in {roles}");
    }
    let metrics = per_frame_metrics(&ros1, dir.path());
    assert_eq!(metrics.len(), 4);
    // The tip confidence needs the image, the right tip pose and the camera model.
    assert!(
        metrics.iter().all(|m| m[4].is_number() || m[0] == 0),
        "every frame after the first has a tip confidence: {metrics:?}"
    );
    assert_eq!(metrics, per_frame_metrics(&ros2, dir.path()));
}
