//! What a recording opens on and what a catalog lists of it, read back with rerun-sdk: the
//! blueprint (one unit per plot, the kinematics per arm and unit, the endoscope view framed to
//! the frame, JPEG and video) and the recording's properties (the report's numbers).

use serde_json::Value;
use std::path::Path;

use crate::common::{bin, demo, python_script, repo_root, run_ok, sha256_hex, synth};
use esd_core::metrics::{METRICS, UNIT_INTERVAL_PANEL};

/// The blueprint's views and the properties of `rrd`.
fn layout_of(rrd: &Path) -> Value {
    serde_json::from_str(&python_script("rrd_layout.py", &[rrd.as_os_str()])).unwrap()
}

fn replay(recording: &Path, dir: &Path, extra: &[&str]) -> (Value, Value) {
    let rrd = dir.join("out.rrd");
    let report = dir.join("report.json");
    run_ok(
        bin()
            .arg("replay")
            .arg(recording)
            .arg("-o")
            .arg(&rrd)
            .arg("--json")
            .arg(&report)
            .args(extra),
    );
    let report: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (layout_of(&rrd), report)
}

fn views(layout: &Value) -> &Vec<Value> {
    layout["views"].as_array().unwrap()
}

fn view<'a>(layout: &'a Value, name: &str) -> &'a Value {
    views(layout)
        .iter()
        .find(|v| v["name"] == name)
        .unwrap_or_else(|| panic!("no view {name:?} in {:#}", layout["views"]))
}

/// The endoscope views show exactly the frame: `[0, width] x [0, height]` of the report's frame.
fn assert_framed(layout: &Value, report: &Value, names: &[&str]) {
    let [w, h] = [&report["frame_px"][0], &report["frame_px"][1]].map(|v| v.as_f64().unwrap());
    for name in names {
        let v = view(layout, name);
        assert_eq!(v["class"], "2D");
        assert_eq!(
            v["bounds"],
            serde_json::json!([[0.0, w], [0.0, h]]),
            "{name} is not framed to the {w}x{h} frame"
        );
    }
}

fn file_sha256(path: &Path) -> String {
    sha256_hex(&std::fs::read(path).unwrap())
}

#[test]
fn every_plot_holds_one_unit_and_says_it() {
    // The bugs: MAE (0..255) and MSE (0..255²) on one axis, MAE a flat line at the bottom; the
    // radians and metres of both arms on one axis; the endoscope view not framed to the image.
    let dir = tempfile::tempdir().unwrap();
    let (layout, report) = replay(&demo(), dir.path(), &[]);
    assert_framed(&layout, &report, &["Endoscope"]);

    // Each metric curve is in exactly one plot, the plot named by the metric's unit, and no plot
    // holds curves of two units.
    let unit_of = |path: &str| -> String {
        METRICS
            .iter()
            .find(|s| s.series.is_some_and(|c| format!("/{}", c.path) == path))
            .map(|s| s.unit.to_string())
            .unwrap_or_else(|| panic!("{path} is no curve of the metric table"))
    };
    let mut placed = Vec::new();
    for v in views(&layout).iter().filter(|v| v["class"] == "TimeSeries") {
        let curves: Vec<&str> = v["contents"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|c| c.as_str())
            .filter(|c| c.starts_with("/metrics/"))
            .collect();
        if curves.is_empty() {
            continue;
        }
        let units: std::collections::BTreeSet<String> = curves.iter().map(|c| unit_of(c)).collect();
        assert_eq!(units.len(), 1, "{} mixes units {units:?}", v["name"]);
        let unit = units.first().unwrap();
        let title = v["name"].as_str().unwrap();
        assert!(
            title.contains(&format!("({unit})")),
            "{title:?} does not say {unit}"
        );
        placed.extend(curves.iter().map(|c| c.to_string()));
    }
    let mut expected: Vec<String> = METRICS
        .iter()
        .filter_map(|s| s.series.map(|c| format!("/{}", c.path)))
        .collect();
    placed.sort();
    expected.sort();
    assert_eq!(placed, expected, "every curve in exactly one plot");
    assert!(
        view(&layout, UNIT_INTERVAL_PANEL)["contents"]
            .as_array()
            .unwrap()
            .contains(&"/metrics/tip_confidence".into())
    );

    // The kinematics: one plot per arm and unit, each with a unit in its title; every joint of
    // the synthetic arms in the plot of its unit.
    for side in ["left", "right"] {
        for (group, unit) in [("angles", "rad"), ("insertion", "m"), ("gripper", "rad")] {
            let v = views(&layout)
                .iter()
                .find(|v| v["origin"] == format!("/kinematics/{side}/{group}"))
                .unwrap_or_else(|| panic!("no plot of {side} {group}"));
            assert_eq!(v["class"], "TimeSeries");
            assert!(
                v["name"].as_str().unwrap().contains(&format!("({unit})")),
                "{}",
                v["name"]
            );
        }
    }
    let contents = python_script("rrd_contents.py", &[dir.path().join("out.rrd").as_os_str()]);
    let contents: Value = serde_json::from_str(&contents).unwrap();
    let joints: Vec<String> = contents["rows"]
        .as_object()
        .unwrap()
        .keys()
        .filter(|e| e.contains("kinematics/"))
        .cloned()
        .collect();
    assert_eq!(joints.len(), 10, "{joints:?}");
    for j in &joints {
        let group = j.split('/').rev().nth(1).unwrap();
        let name = j.rsplit('/').next().unwrap();
        let want = match name.rsplit('_').next().unwrap() {
            "insertion" => "insertion",
            "gripper" => "gripper",
            _ => "angles",
        };
        assert_eq!(group, want, "{j} plotted with the wrong unit");
    }
}

#[test]
fn a_video_replay_and_an_ab_replay_are_framed_to_their_frames() {
    // The bug: a 650x512 H.264 replay showed its image in the top-left quarter of the view.
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("video.mcap");
    synth(
        &video,
        &["--video", "h264", "--size", "650x512", "--frames", "8"],
    );
    let (layout, report) = replay(&video, dir.path(), &[]);
    assert_eq!(report["frame_px"], serde_json::json!([650, 512]));
    assert_framed(&layout, &report, &["Endoscope"]);

    let models = repo_root().join("models");
    let (layout, report) = replay(
        &demo(),
        dir.path(),
        &[
            "--compare-models",
            models.to_str().unwrap(),
            "--every",
            "10",
        ],
    );
    assert_framed(&layout, &report, &["Endoscope (A)", "Endoscope (B)"]);
    // The A/B deltas: one plot per unit too.
    for v in views(&layout)
        .iter()
        .filter(|v| v["name"].as_str().unwrap().starts_with("A/B Δ"))
    {
        let units: std::collections::BTreeSet<&str> = v["contents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let key = c.as_str().unwrap().rsplit('/').next().unwrap();
                METRICS.iter().find(|s| s.key == key).unwrap().unit
            })
            .collect();
        assert_eq!(units.len(), 1, "{} mixes {units:?}", v["name"]);
    }
}

/// Catches: a random recording id (a catalog's link dies with every re-run), one that ignores the
/// run's arguments (another run taken for the same), or a report that names another id.
#[test]
fn a_replay_run_again_keeps_its_recording_id() {
    let dir = tempfile::tempdir().unwrap();
    // the demo copied elsewhere: the same procedure under another path
    let copy = dir.path().join("copy.mcap");
    std::fs::copy(demo(), &copy).unwrap();
    let ids: Vec<(Value, Value)> = [
        ("a", demo(), &["--every", "10"][..]),
        // another path and another worker count (a Ray retry may get another): the same frames
        ("b", copy, &["--every", "10", "--workers", "1"][..]),
        ("c", demo(), &["--every", "10", "--opacity", "0.3"][..]),
    ]
    .iter()
    .map(|(sub, recording, extra)| {
        let d = dir.path().join(sub);
        std::fs::create_dir(&d).unwrap();
        let (layout, report) = replay(recording, &d, extra);
        (
            layout["recording_id"].clone(),
            report["recording_id"].clone(),
        )
    })
    .collect();
    for (rrd, report) in &ids {
        assert!(rrd.as_str().unwrap().starts_with("rec_"), "{rrd}");
        assert_eq!(rrd, report, "the report names the recording's id");
    }
    assert_eq!(
        ids[0].0, ids[1].0,
        "the same replay of a copy into other files, with another --workers: the same id"
    );
    assert_ne!(ids[0].0, ids[2].0, "another --opacity: another id");
}

#[test]
fn the_recording_properties_are_the_reports_numbers() {
    // The bug: a replay's .rrd carried no property but Rerun's own name and start time, so a
    // catalog could not sort the procedures by MAE or name their models.
    let dir = tempfile::tempdir().unwrap();
    let models = repo_root().join("models");
    let (layout, report) = replay(
        &demo(),
        dir.path(),
        &["--compare-models", models.to_str().unwrap()],
    );
    let p = &layout["properties"];
    let procedure = &p["procedure"];
    assert_eq!(procedure["recording_sha256"], file_sha256(&demo()));
    assert_eq!(
        procedure["frames"],
        report["frames_total"].as_f64().unwrap()
    );
    assert_eq!(procedure["frames"], 300.0);
    assert_eq!(
        procedure["frames_annotated"],
        report["frames_annotated"].as_f64().unwrap()
    );
    assert_eq!(
        procedure["frame_width"],
        report["frame_px"][0].as_f64().unwrap()
    );
    assert_eq!(
        procedure["frame_height"],
        report["frame_px"][1].as_f64().unwrap()
    );
    assert!(
        (procedure["duration_s"].as_f64().unwrap() - report["duration_s"].as_f64().unwrap()).abs()
            < 1e-9
    );
    assert!(
        report["duration_s"].as_f64().unwrap() > 9.0,
        "300 frames at 30 fps"
    );

    let m = &p["models"];
    assert_eq!(
        m["trajectory_sha256"],
        file_sha256(&models.join("trajectory.onnx"))
    );
    assert_eq!(
        m["confidence_sha256"],
        file_sha256(&models.join("confidence.onnx"))
    );
    assert_eq!(m["trajectory_sha256"], report["trajectory_model_sha256"]);
    assert_eq!(m["backend"], report["backend"]);

    // Every metric of the table: the summary's four numbers.
    let mut compared = 0;
    for spec in METRICS {
        let s = &report["summary"]["metrics"][spec.key];
        for stat in ["mean", "median", "p90", "max"] {
            let (Some(want), got) = (
                s[stat].as_f64(),
                &p["metrics"][format!("{}_{stat}", spec.key)],
            ) else {
                continue;
            };
            let got = got
                .as_f64()
                .unwrap_or_else(|| panic!("no {}_{stat}", spec.key));
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{}_{stat}: {got} vs {want}",
                spec.key
            );
            compared += 1;
        }
    }
    assert_eq!(
        compared,
        4 * METRICS.len(),
        "every metric has its four numbers"
    );

    // Episodes per kind, and their seconds.
    let events = report["events"].as_array().unwrap();
    assert!(!events.is_empty(), "the demo has episodes");
    for kind in ["tip_low_confidence", "tip_outside_margin", "decode"] {
        let of: Vec<&Value> = events.iter().filter(|e| e["kind"] == kind).collect();
        assert_eq!(p["episodes"][kind], of.len() as f64, "{kind}");
        let s: f64 = of.iter().map(|e| e["duration_s"].as_f64().unwrap()).sum();
        assert!((p["episodes"][format!("{kind}_s")].as_f64().unwrap() - s).abs() < 1e-9);
    }

    // The worst frame of each of the paper's metrics.
    for (key, worst) in report["worst_frames"].as_object().unwrap() {
        assert_eq!(
            p["worst"][format!("{key}_frame")],
            worst[0]["frame"].as_f64().unwrap(),
            "{key}"
        );
        assert_eq!(
            p["worst"][format!("{key}_value")],
            worst[0]["value"],
            "{key}"
        );
    }

    // The A/B verdict with its intervals: the same models, so no change and [0, 0].
    let c = &report["compare"];
    assert_eq!(c["verdict"], "no_change");
    assert_eq!(p["compare"]["verdict"], c["verdict"]);
    for (key, st) in c["stats"].as_object().unwrap() {
        assert_eq!(
            p["compare"][format!("{key}_clips")],
            st["clips"].as_f64().unwrap()
        );
        assert_eq!(
            p["compare"][format!("{key}_delta")],
            st["mean_delta"],
            "{key}"
        );
        assert_eq!(
            p["compare"][format!("{key}_low")],
            st["interval"]["low"],
            "{key}"
        );
        assert_eq!(
            p["compare"][format!("{key}_high")],
            st["interval"]["high"],
            "{key}"
        );
    }
}
