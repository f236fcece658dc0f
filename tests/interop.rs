//! Our MCAP files read back by the official Python reader and decoders (`mcap`, `mcap_ros2`,
//! `mcap_protobuf`), compared with `inspect --json` and with this crate's own decoding.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{bin, decode_all, python_script, run_ok, synth};
use esd_replay::recording::messages::Message;
use serde_json::Value;

fn read_with_python(path: &Path) -> Value {
    serde_json::from_str(&python_script("read_mcap.py", &[path.as_os_str()])).expect("json")
}

fn expected_schemas(encoding: &str) -> BTreeMap<&'static str, &'static str> {
    let (image, tip, camera) = match encoding {
        "ros2" => (
            "sensor_msgs/msg/CompressedImage",
            "geometry_msgs/msg/PoseStamped",
            "sensor_msgs/msg/CameraInfo",
        ),
        _ => (
            "foxglove.CompressedImage",
            "foxglove.PoseInFrame",
            "foxglove.CameraCalibration",
        ),
    };
    BTreeMap::from([
        ("/endoscope/image/compressed", image),
        ("/robot/left/tip", tip),
        ("/robot/right/tip", tip),
        ("/endoscope/camera_info", camera),
        ("/robot/left/joint_states", "sensor_msgs/msg/JointState"),
        ("/robot/right/joint_states", "sensor_msgs/msg/JointState"),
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
    for encoding in ["protobuf", "ros2", "json"] {
        let path = dir.path().join(format!("{encoding}.mcap"));
        synth(&path, &["--encoding", encoding]);
        let official = read_with_python(&path);
        let inspect: Value =
            serde_json::from_slice(&run_ok(bin().arg("inspect").arg("--json").arg(&path)).stdout)
                .unwrap();

        assert_eq!(
            official["profile"],
            if encoding == "ros2" { "ros2" } else { "" }
        );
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
    // The three encodings carry the same content (images byte for byte: same JPEG digests).
    let reference = &decoded["protobuf"]["topics"];
    for encoding in ["ros2", "json"] {
        for topic in expected_schemas("protobuf").keys() {
            assert_same(
                &reference[*topic]["messages"],
                &decoded[encoding]["topics"][*topic]["messages"],
                &format!("{encoding} {topic}"),
            );
        }
    }
}
