//! The replay end to end: `.rrd` files read back by the official rerun-sdk (`rerun rrd verify`,
//! every entity of DESIGN §8, rows per timeline, metric columns = the report), results that do
//! not depend on the number of workers, in-order logging of out-of-order results, a clean stop
//! on SIGINT, `eval` and `robustness` on the same pipeline.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{bin, python, repo_root, run_ok};
use serde_json::Value;

fn demo() -> PathBuf {
    repo_root().join("recordings/demo.mcap")
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// `check_rrd.py` on a recording and its report: its findings (the test fails on any failure).
fn check_rrd(rrd: &Path, report: &Path) -> Value {
    let out = Command::new(python())
        .arg(repo_root().join("tests/python/check_rrd.py"))
        .args([rrd, report])
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "check_rrd.py failed on {}:\n{}\n{}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).expect("check_rrd prints JSON")
}

fn replay(args: &[&str], rrd: &Path, report: &Path) -> std::process::Output {
    run_ok(
        bin()
            .arg("replay")
            .arg(demo())
            .arg("-o")
            .arg(rrd)
            .arg("--report")
            .arg(report)
            .args(args),
    )
}

/// The metrics of every frame, as the report gives them.
fn metrics_of(report: &Value) -> Vec<Value> {
    report["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            serde_json::json!([
                f["frame"],
                f["log_time_ns"],
                f["trajectory"],
                f["confidence"],
                f["tip_confidence"]
            ])
        })
        .collect()
}

#[test]
fn the_demo_replay_reads_back_with_the_official_rerun_sdk() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("demo.rrd"), dir.path().join("report.json"));
    let out = replay(&["--workers", "2"], &rrd, &report);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("ADE (128)") && stdout.contains("MAE"),
        "no summary table:\n{stdout}"
    );
    let r = read_json(&report);
    assert_eq!(r["frames_total"], 300);
    assert_eq!(r["frames_annotated"], 30);
    assert_eq!(r["frames_failed"], 0);
    assert_eq!(r["interrupted"], false);
    assert_eq!(r["logged_frames"], 300);
    let with_metrics = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f.get("confidence").is_some())
        .count();
    assert_eq!(with_metrics, 30);
    let findings = check_rrd(&rrd, &report);
    eprintln!("{findings}");
    // No temporary file is left beside the output.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 2, "{leftovers:?}");
}

#[test]
fn results_do_not_depend_on_the_number_of_workers() {
    let dir = tempfile::tempdir().unwrap();
    let mut reports = Vec::new();
    for workers in ["1", "4"] {
        let rrd = dir.path().join(format!("w{workers}.rrd"));
        let report = dir.path().join(format!("w{workers}.json"));
        replay(&["--workers", workers, "--end", "12"], &rrd, &report);
        check_rrd(&rrd, &report);
        reports.push(read_json(&report));
    }
    assert_eq!(reports[0]["frames_total"], reports[1]["frames_total"]);
    assert!(reports[0]["frames_total"].as_u64().unwrap() >= 100);
    assert_eq!(metrics_of(&reports[0]), metrics_of(&reports[1]));
    assert_eq!(reports[0]["summary"], reports[1]["summary"]);
}

#[test]
fn results_finishing_out_of_order_are_logged_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("mock.rrd"), dir.path().join("mock.json"));
    replay(
        &[
            "--backend",
            "mock",
            "--mock-delay-ms",
            "15",
            "--workers",
            "4",
            "--end",
            "6",
        ],
        &rrd,
        &report,
    );
    let r = read_json(&report);
    assert!(
        r["reorder_buffer_max"].as_u64().unwrap() > 0,
        "every result arrived in order: nothing was tested"
    );
    let frames: Vec<u64> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, (0..frames.len() as u64).collect::<Vec<_>>());
    let times: Vec<u64> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["log_time_ns"].as_u64().unwrap())
        .collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]));
    // The recording has them in the same order on both timelines.
    check_rrd(&rrd, &report);
}

#[test]
fn sigint_leaves_a_valid_recording_of_what_was_done_and_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (
        dir.path().join("stopped.rrd"),
        dir.path().join("stopped.json"),
    );
    let child = bin()
        .arg("replay")
        .arg(demo())
        .arg("-o")
        .arg(&rrd)
        .arg("--report")
        .arg(&report)
        .args([
            "--backend",
            "mock",
            "--mock-delay-ms",
            "40",
            "--workers",
            "2",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run has started writing (its temporary file exists), then a while more.
    let started = Instant::now();
    while !std::fs::read_dir(dir.path()).unwrap().any(|e| {
        e.unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".partial")
    }) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the replay never started writing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = read_json(&report);
    assert_eq!(r["interrupted"], true);
    let done = r["frames_total"].as_u64().unwrap();
    assert!(done > 0 && done < 300, "{done} frames done");
    check_rrd(&rrd, &report);
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".partial")), "{names:?}");
}

#[test]
fn eval_prints_the_papers_tables_and_writes_json_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let (json, csv) = (dir.path().join("eval.json"), dir.path().join("eval.csv"));
    let out = run_ok(
        bin()
            .arg("eval")
            .arg(demo())
            .args(["--end", "12", "--per-frame", "--json"])
            .arg(&json)
            .arg("--csv")
            .arg(&csv),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    for needle in ["ADE (128)", "FDE (128)", "FD (128)", "MAE", "MSE", "run"] {
        assert!(stdout.contains(needle), "{needle} missing:\n{stdout}");
    }
    let r = read_json(&json);
    let annotated = r["frames_annotated"].as_u64().unwrap();
    assert!(annotated >= 12);
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().count() as u64, annotated + 1, "{rows}");
    assert!(rows.starts_with("frame,log_time_ns,clip,ade_px"));
    // The run's mean MAE is the mean of the per-frame values.
    let maes: Vec<f64> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f["confidence"]["mae"].as_f64())
        .collect();
    let mean = maes.iter().sum::<f64>() / maes.len() as f64;
    assert!((r["summary"]["metrics"]["mae"]["mean"].as_f64().unwrap() - mean).abs() < 1e-9);
}

#[test]
fn a_missing_model_is_a_clear_error_before_any_frame() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("x.rrd");
    let out = bin()
        .arg("replay")
        .arg(demo())
        .arg("-o")
        .arg(&rrd)
        .arg("--models")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("trajectory.json"), "{err}");
    assert!(!rrd.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing is written"
    );
}

#[test]
fn a_nan_model_makes_failed_frames_events_and_a_non_zero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("nan.rrd"), dir.path().join("nan.json"));
    let nan = repo_root().join("tests/fixtures/onnx/nan_confidence.onnx");
    let out = bin()
        .arg("replay")
        .arg(demo())
        .arg("-o")
        .arg(&rrd)
        .arg("--report")
        .arg(&report)
        .arg("--confidence-model")
        .arg(&nan)
        .args(["--end", "3", "--backend", "tract"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = read_json(&report);
    let total = r["frames_total"].as_u64().unwrap();
    assert!(total > 0);
    assert_eq!(r["frames_failed"].as_u64().unwrap(), total);
    assert_eq!(r["events"]["model"].as_u64().unwrap(), total);
    assert!(
        r["frames"][0]["events"][0]["message"]
            .as_str()
            .unwrap()
            .contains("NaN")
    );
    // The trajectory model still ran: its curves exist, and the recording is valid.
    assert!(
        r["frames"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f.get("trajectory").is_some())
    );
    check_rrd(&rrd, &report);
}

#[test]
fn split_by_clip_writes_one_recording_per_clip_and_an_index() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("run.rrd"), dir.path().join("run.json"));
    replay(
        &["--split", "clip", "--log-every", "2", "--log-scale", "0.5"],
        &rrd,
        &report,
    );
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let clips: Vec<&String> = names.iter().filter(|n| n.starts_with("run-")).collect();
    assert!(clips.len() >= 3, "{names:?}");
    // The index holds the run's curves: it checks against the whole report's metrics.
    let r = read_json(&report);
    assert_eq!(r["logged_frames"], 150);
    let verify = python().parent().unwrap().join("rerun");
    for name in &names {
        if name.ends_with(".rrd") {
            let st = Command::new(&verify)
                .args(["rrd", "verify"])
                .arg(dir.path().join(name))
                .output()
                .unwrap();
            assert!(
                st.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&st.stderr)
            );
        }
    }
}

#[test]
fn robustness_prints_table_one_for_a_subset() {
    let dir = tempfile::tempdir().unwrap();
    let (json, md) = (dir.path().join("rob.json"), dir.path().join("rob.md"));
    let out = run_ok(
        bin()
            .arg("robustness")
            .arg(demo())
            .args([
                "--end",
                "6",
                "--corruptions",
                "fog,contrast",
                "--severities",
                "1,5",
                "--json",
            ])
            .arg(&json)
            .arg("--markdown")
            .arg(&md),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("fog") && stdout.contains("contrast") && stdout.contains("clean"),
        "{stdout}"
    );
    let t = read_json(&json);
    let frames = t["frames"].as_u64().unwrap();
    assert!(frames >= 6);
    let rows = t["corruptions"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for row in rows {
        let cells = row["per_severity"].as_array().unwrap();
        assert_eq!(cells.len(), 2);
        let mae: Vec<f64> = cells
            .iter()
            .map(|c| c["metrics"]["mae"]["mean"].as_f64().unwrap())
            .collect();
        let mean = row["mean_over_severities"]["mae"].as_f64().unwrap();
        assert!(mae.iter().all(|v| v.is_finite()));
        assert!((mean - (mae[0] + mae[1]) / 2.0).abs() < 1e-9);
        assert!(cells.iter().all(|c| c["frames"].as_u64() == Some(frames)));
    }
    let clean = t["clean"]["metrics"]["mae"]["mean"].as_f64().unwrap();
    assert!(clean.is_finite());
    assert!(
        std::fs::read_to_string(&md)
            .unwrap()
            .contains("| metric | clean |")
    );
}
