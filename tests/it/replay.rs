//! The replay end to end: `.rrd` files read back by the official rerun-sdk (`rerun rrd verify`,
//! every entity of docs/design.md#rerun-layout, rows per timeline, metric columns = the report, decoded image
//! sizes, transforms, blueprint views), results that do not depend on the number of workers,
//! in-order logging of out-of-order results, a clean stop on SIGINT, the output options
//! (`--split`, `--log-scale`, `--corrupt`, `--log-inputs`, `--realtime`), `eval` and
//! `robustness` (its table, per-frame records and `--rrd`) on the same pipeline.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{
    bin, metrics_of, python, read_json, repo_root, rrd_contents, rrd_contents_on, rrd_rows, run_ok,
};
use serde_json::Value;

fn demo() -> PathBuf {
    repo_root().join("recordings/demo.mcap")
}

/// `check_rrd.py` on a recording and its report: its findings (the test fails on any failure).
pub(crate) fn check_rrd(rrd: &Path, report: &Path) -> Value {
    check_rrd_with(rrd, report, &[])
}

/// `check_rrd.py` on one recording against a report, with extra options (`--index`).
fn check_rrd_with(rrd: &Path, report: &Path, extra: &[&str]) -> Value {
    // the curves to check come from the one metric table (a file outside the run's folder)
    let table = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(table.path(), esd_core::metrics::table_json()).unwrap();
    let out = Command::new(python())
        .arg(repo_root().join("tests/python/check_rrd.py"))
        .args([rrd, report])
        .arg("--metric-table")
        .arg(table.path())
        .args(extra)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "check_rrd.py {extra:?} failed on {}:\n{}\n{}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).expect("check_rrd prints JSON")
}

/// The frames of the report, with their index.
fn report_frames(report: &Value) -> &Vec<Value> {
    report["frames"].as_array().unwrap()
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
    // The CPU accounting (the bugs: a stage never timed, the process figure taken on one thread):
    // every stage that ran used some CPU, and the process, which counts every thread, used at
    // least what the stages' threads used.
    let stages = r["stage_ms_per_frame"].as_object().unwrap();
    for stage in [
        "read",
        "decode",
        "preprocess",
        "trajectory",
        "confidence",
        "sink",
    ] {
        assert!(stages[stage].as_f64().unwrap() > 0.0, "{stage}: {stages:?}");
    }
    let stages_ms: f64 = stages.values().map(|v| v.as_f64().unwrap()).sum();
    let process_ms = r["process_cpu_ms_per_frame"].as_f64().unwrap();
    assert!(process_ms >= stages_ms * 0.99, "{process_ms} < {stages_ms}");
    let findings = check_rrd(&rrd, &report);
    eprintln!("{findings}");
    // every episode curve's 0/1 values were read back and matched the report's episodes (an
    // inverted curve or one on the wrong frames fails check_rrd)
    let curves = findings["episodes"]
        .as_object()
        .expect("episode curves checked");
    assert!(!curves.is_empty(), "{findings}");
    // The one "log or clear" rule (the bug: a ground truth left showing on the frames after its
    // annotated frame, or cleared again on every frame): each ground-truth entity is logged on
    // the annotated frames and cleared once, on the first frame without (the first frame of the
    // run, and each frame after an annotated one).
    let contents = rrd_contents(&rrd, &[]);
    let annotated: Vec<u64> = report_frames(&r)
        .iter()
        .filter(|f| f.get("confidence").is_some())
        .map(|f| f["frame"].as_u64().unwrap())
        .collect();
    let cleared: Vec<u64> = (0..300)
        .filter(|f| !annotated.contains(f) && (*f == 0 || annotated.contains(&(f - 1))))
        .collect();
    for (entity, archetype) in [
        ("endoscope/confidence/ground_truth", "EncodedImage"),
        ("endoscope/safety_margin", "LineStrips2D"),
        ("endoscope/trajectory/ground_truth", "LineStrips2D"),
    ] {
        assert_eq!(
            rrd_rows(&contents, entity, archetype),
            annotated,
            "{entity}"
        );
        assert_eq!(rrd_rows(&contents, entity, "Clear"), cleared, "{entity}");
    }
    // Levels by type (the bug: levels from strings): no frame failed, so every event is a
    // warning; the log holds one row per episode (the bug: one per frame).
    let frames_with_events: u64 = r["event_frames"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    let episodes = r["events"].as_array().unwrap().len() as u64;
    assert!(episodes > 0, "the demo has events to log");
    assert!(episodes < frames_with_events, "episodes join frames");
    assert_eq!(
        contents["levels"]["events"]["WARN"].as_u64(),
        Some(episodes)
    );
    assert!(contents["levels"]["events"].get("ERROR").is_none());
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
fn overlays_are_small_pngs_that_decode_to_the_colormap_of_the_map() {
    // Issue #12 item 3. The bugs: the overlays stored as raw RGBA (200 KB a map), or a palette
    // or transparency that draws other colours than the JET colormap of the map (opaque where
    // the map is 0). check_overlays.py writes the recording (official protobuf writer) with a
    // recorded ground-truth map at the model's resolution, decodes both overlays of every frame
    // with PIL and compares them with the colormap of the recorded map and of onnxruntime's
    // prediction on the logged model input.
    let dir = tempfile::tempdir().unwrap();
    let (mcap, rrd) = (dir.path().join("maps.mcap"), dir.path().join("maps.rrd"));
    let script = repo_root().join("tests/python/check_overlays.py");
    run_ok(
        Command::new(python())
            .arg(&script)
            .arg("fixture")
            .arg(&mcap),
    );
    run_ok(
        bin()
            .arg("replay")
            .arg(&mcap)
            .arg("-o")
            .arg(&rrd)
            .arg("--log-inputs"),
    );
    let out = Command::new(python())
        .arg(&script)
        .arg("check")
        .arg(&rrd)
        .arg(&mcap)
        .arg(repo_root().join("models"))
        .args(["--max-bytes", "12000"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "check_overlays.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let findings: Value = serde_json::from_slice(&out.stdout).unwrap();
    for entity in [
        "endoscope/confidence/predicted",
        "endoscope/confidence/ground_truth",
    ] {
        assert_eq!(findings[entity]["rows"], 4, "{entity}: {findings}");
    }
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
    assert_eq!(r["event_frames"]["model"].as_u64().unwrap(), total);
    assert!(
        r["frames"][0]["events"][0]["message"]
            .as_str()
            .unwrap()
            .contains("NaN")
    );
    // A model failure fails the frame: its event is an error in the log (the bug: a level
    // mapped from strings).
    let contents = rrd_contents(&rrd, &[]);
    let model_episodes = r["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "model")
        .count() as u64;
    assert!(model_episodes >= 1);
    assert_eq!(
        contents["levels"]["events"]["ERROR"].as_u64(),
        Some(model_episodes)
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
    // The bugs: any file set passed (a split writing everything into one file, or a segment
    // into the wrong file); the index or a segment not holding what it should.
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("run.rrd"), dir.path().join("run.json"));
    replay(&["--split", "clip", "--log-every", "2"], &rrd, &report);
    let r = read_json(&report);
    assert_eq!(r["logged_frames"], 150);
    // Which frames each segment holds: a clip's segment starts at its first annotated frame and
    // keeps the frames until the next clip's; frames before any clip go to `start`.
    let mut segments: Vec<(String, Vec<Value>)> = Vec::new();
    for f in report_frames(&r) {
        let key = f["clip"].as_str().map(str::to_owned);
        match (key, segments.last_mut()) {
            (Some(k), Some((last, _))) if *last == k => {}
            (None, Some(_)) => {}
            (Some(k), _) => segments.push((k, Vec::new())),
            (None, None) => segments.push(("start".into(), Vec::new())),
        }
        segments.last_mut().unwrap().1.push(f.clone());
    }
    assert!(segments.len() >= 3, "{segments:?}");
    let slug = |k: &str| k.replace('/', "-");
    let mut want: Vec<String> = segments
        .iter()
        .map(|(k, _)| format!("run-{}.rrd", slug(k)))
        .chain(["run.rrd".to_string(), "run.json".to_string()])
        .collect();
    want.sort();
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, want);
    // The index: the whole run's curves and events, no views.
    check_rrd_with(&rrd, &report, &["--index"]);
    // Each segment: its frames only (images of its logged frames, its curves), checked against
    // the report cut to those frames. The run's summary is known at its end: the index and the
    // last segment have it.
    for (k, (key, frames)) in segments.iter().enumerate() {
        let segment = dir.path().join(format!("run-{}.rrd", slug(key)));
        let part = dir.path().join(format!("{}.part.json", slug(key)));
        let logged = frames
            .iter()
            .filter(|f| f["frame"].as_u64().unwrap() % 2 == 0)
            .count();
        let mut cut = r.clone();
        cut["frames"] = Value::Array(frames.clone());
        cut["logged_frames"] = logged.into();
        std::fs::write(&part, serde_json::to_vec(&cut).unwrap()).unwrap();
        let last = k + 1 == segments.len();
        check_rrd_with(
            &segment,
            &part,
            // the episode curves are the index's
            if last {
                &["--allow-missing", "episodes/"]
            } else {
                &["--allow-missing", "summary", "--allow-missing", "episodes/"]
            },
        );
    }
}

#[test]
fn log_scale_shrinks_the_logged_frames_and_scales_them_back() {
    // The bug: `--log-scale` ignored (the recorded frames logged at full size), or the frames
    // shrunk without the transform that draws them over the full-size overlays.
    let dir = tempfile::tempdir().unwrap();
    let mut sizes = Vec::new();
    for scale in ["1", "0.5"] {
        let (rrd, report) = (
            dir.path().join(format!("s{scale}.rrd")),
            dir.path().join(format!("s{scale}.json")),
        );
        replay(&["--end", "1", "--log-scale", scale], &rrd, &report);
        check_rrd(&rrd, &report);
        sizes.push(rrd_contents(&rrd, &[]));
    }
    let (full, half) = (&sizes[0], &sizes[1]);
    let frames = full["image_sizes"]["endoscope/image"].as_object().unwrap();
    assert!(frames.len() >= 10);
    // At scale 1 the recorded bytes pass through: no transform on the frame.
    assert!(full["scales"].get("endoscope/image").is_none());
    for (frame, size) in frames {
        let (w, h) = (size[0].as_f64().unwrap(), size[1].as_f64().unwrap());
        let small = &half["image_sizes"]["endoscope/image"][frame];
        assert_eq!(
            small,
            &serde_json::json!([(w * 0.5).round() as u64, (h * 0.5).round() as u64]),
            "frame {frame}"
        );
        let (sw, sh) = (small[0].as_f64().unwrap(), small[1].as_f64().unwrap());
        let scale = &half["scales"]["endoscope/image"][frame];
        let want = [w / sw, h / sh, 1.0];
        for (k, v) in want.iter().enumerate() {
            assert!(
                (scale[k].as_f64().unwrap() - v).abs() < 1e-6,
                "frame {frame}: {scale}"
            );
        }
    }
}

#[test]
fn corrupt_applies_the_corruption_to_what_the_models_see_and_what_is_logged() {
    // The bug: `--corrupt` parsed but not applied (clean metrics, clean frames logged).
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    for (name, extra) in [("clean", vec![]), ("fog", vec!["--corrupt", "fog:5"])] {
        let (rrd, report) = (
            dir.path().join(format!("{name}.rrd")),
            dir.path().join(format!("{name}.json")),
        );
        let mut args = vec!["--end", "2"];
        args.extend(extra);
        replay(&args, &rrd, &report);
        check_rrd(&rrd, &report);
        runs.push((read_json(&report), rrd_contents(&rrd, &["endoscope/image"])));
    }
    let ((clean, clean_rrd), (fog, fog_rrd)) = (&runs[0], &runs[1]);
    let maes = |r: &Value| -> Vec<(u64, f64)> {
        report_frames(r)
            .iter()
            .filter_map(|f| Some((f["frame"].as_u64()?, f["confidence"]["mae"].as_f64()?)))
            .collect()
    };
    let (a, b) = (maes(clean), maes(fog));
    assert!(a.len() >= 2, "{a:?}");
    assert_eq!(
        a.iter().map(|x| x.0).collect::<Vec<_>>(),
        b.iter().map(|x| x.0).collect::<Vec<_>>()
    );
    for ((frame, m0), (_, m1)) in a.iter().zip(&b) {
        assert!(
            (m0 - m1).abs() > 1e-6,
            "frame {frame}: MAE {m0} clean, {m1} in fog"
        );
    }
    // The logged frames are the corrupted ones: fog lifts and flattens the image.
    let px = |c: &Value| c["pixels"]["endoscope/image"].as_object().unwrap().clone();
    let (p0, p1) = (px(clean_rrd), px(fog_rrd));
    assert_eq!(p0.keys().collect::<Vec<_>>(), p1.keys().collect::<Vec<_>>());
    for (frame, s0) in &p0 {
        let s1 = &p1[frame];
        let d_mean = (s0[0].as_f64().unwrap() - s1[0].as_f64().unwrap()).abs();
        let d_std = (s0[1].as_f64().unwrap() - s1[1].as_f64().unwrap()).abs();
        assert!(
            d_mean + d_std > FOG_PIXEL_SHIFT,
            "frame {frame}: clean {s0}, fog {s1}"
        );
    }
}

/// A change of (mean + spread) of a frame's pixel values (0..255) that only a corruption makes:
/// fog at severity 5 shifts the demo's frames by 10.5 at the least, re-encoding a clean frame
/// (`--log-scale 0.999`) by 0.1 at the most.
const FOG_PIXEL_SHIFT: f64 = 2.0;

#[test]
fn log_inputs_names_the_input_views_from_the_trajectory_card() {
    // The bug: the blueprint's input views hard-coded `t-2..t` whatever the model's frame count.
    // A 4-frame trajectory model (the mock backend runs any card) at 48x40.
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    let src = repo_root().join("models");
    for f in ["confidence.json", "confidence.onnx", "trajectory.onnx"] {
        std::fs::copy(src.join(f), models.join(f)).unwrap();
    }
    let mut card = read_json(&src.join("trajectory.json"));
    card["frames"] = 4.into();
    card["width"] = 48.into();
    card["height"] = 40.into();
    std::fs::write(
        models.join("trajectory.json"),
        serde_json::to_vec(&card).unwrap(),
    )
    .unwrap();
    let confidence = read_json(&src.join("confidence.json"));
    let (rrd, report) = (dir.path().join("in.rrd"), dir.path().join("in.json"));
    replay(
        &[
            "--end",
            "1",
            "--backend",
            "mock",
            "--log-inputs",
            "--models",
            models.to_str().unwrap(),
        ],
        &rrd,
        &report,
    );
    check_rrd(&rrd, &report);
    let c = rrd_contents(&rrd, &[]);
    let frames: Vec<u64> = report_frames(&read_json(&report))
        .iter()
        .map(|f| f["frame"].as_u64().unwrap())
        .collect();
    let inputs = [
        ("inputs/trajectory/t-3", [48, 40]),
        ("inputs/trajectory/t-2", [48, 40]),
        ("inputs/trajectory/t-1", [48, 40]),
        ("inputs/trajectory/t", [48, 40]),
        (
            "inputs/confidence",
            [
                confidence["width"].as_u64().unwrap(),
                confidence["height"].as_u64().unwrap(),
            ],
        ),
    ];
    for (entity, size) in inputs {
        assert_eq!(rrd_rows(&c, entity, "Image"), frames, "{entity}");
        for (frame, got) in c["image_sizes"][entity].as_object().unwrap() {
            assert_eq!(got, &serde_json::json!(size), "{entity} at frame {frame}");
        }
    }
    let logged: Vec<&str> = c["rows"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .filter(|e| e.starts_with("inputs/"))
        .collect();
    assert_eq!(logged.len(), inputs.len(), "{logged:?}");
    // The blueprint shows exactly those entities beside the endoscope view.
    let origins: Vec<&str> = c["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v[1].as_str())
        .filter(|o| o.starts_with("inputs/"))
        .collect();
    let mut want: Vec<&str> = inputs.iter().map(|(e, _)| *e).collect();
    let mut got = origins.clone();
    want.sort();
    got.sort();
    assert_eq!(got, want);
}

#[test]
fn realtime_paces_the_run_to_the_recorded_time() {
    // The bug: `--realtime` not pacing (the run as fast as it can). A lower bound only: the run
    // takes at least the recorded time over the speed, however fast the machine.
    let dir = tempfile::tempdir().unwrap();
    let (rrd, report) = (dir.path().join("rt.rrd"), dir.path().join("rt.json"));
    let speed = 2.0;
    let started = Instant::now();
    replay(
        &[
            "--end",
            "6",
            "--backend",
            "mock",
            "--realtime",
            &speed.to_string(),
        ],
        &rrd,
        &report,
    );
    let wall_s = started.elapsed().as_secs_f64();
    let r = read_json(&report);
    let times: Vec<u64> = report_frames(&r)
        .iter()
        .map(|f| f["log_time_ns"].as_u64().unwrap())
        .collect();
    let recorded_s = (times.last().unwrap() - times.first().unwrap()) as f64 / 1e9;
    assert!(recorded_s > 5.0, "{recorded_s} s recorded");
    assert!(
        wall_s >= recorded_s / speed,
        "{wall_s:.2} s for {recorded_s:.2} s of recording at speed {speed}"
    );
    check_rrd(&rrd, &report);
}

/// A robustness run on the demo's first annotated frames: its JSON table (and stdout).
fn robustness(dir: &Path, extra: &[&str]) -> (Value, String) {
    let json = dir.join("rob.json");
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
            .args(extra),
    );
    (
        read_json(&json),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

/// A cell's per-frame MAE, frame -> value.
fn per_frame_mae(cell: &Value) -> Vec<(u64, f64)> {
    cell["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["frame"].as_u64().unwrap(),
                f["confidence"]["mae"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn robustness_prints_table_one_for_a_subset() {
    // The bug: the table passed with no corruption applied (every condition the clean frames)
    // or every severity the same. Per frame, from the JSON's records: each corrupted condition
    // differs from the clean frames, and severity 5 from severity 1, on the same frames.
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("rob.md");
    let (t, stdout) = robustness(dir.path(), &["--markdown", md.to_str().unwrap()]);
    assert!(
        stdout.contains("fog") && stdout.contains("contrast") && stdout.contains("clean"),
        "{stdout}"
    );
    let frames = t["frames"].as_u64().unwrap();
    assert!(frames >= 6);
    let clean = per_frame_mae(&t["clean"]);
    assert_eq!(clean.len() as u64, frames);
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
        let (s1, s5) = (per_frame_mae(&cells[0]), per_frame_mae(&cells[1]));
        // The cell's mean is the mean of its frames.
        let s1_mean = s1.iter().map(|x| x.1).sum::<f64>() / s1.len() as f64;
        assert!((s1_mean - mae[0]).abs() < 1e-9);
        for (((f0, c), (f1, a)), (f5, b)) in clean.iter().zip(&s1).zip(&s5) {
            assert!(f0 == f1 && f1 == f5, "not the same frames: {f0} {f1} {f5}");
            let name = &row["corruption"];
            assert!((a - c).abs() > 1e-6, "{name} 1 = clean on frame {f0}: {a}");
            assert!((b - c).abs() > 1e-6, "{name} 5 = clean on frame {f0}: {b}");
            assert!(
                (b - a).abs() > 1e-6,
                "{name} 5 = {name} 1 on frame {f0}: {a}"
            );
        }
    }
    assert!(
        t["clean"]["metrics"]["mae"]["mean"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    assert!(std::fs::read_to_string(&md).unwrap().lines().any(|l| {
        l.split('|')
            .map(str::trim)
            .take(3)
            .eq(["", "metric", "clean"])
    }));
}

#[test]
fn robustness_rrd_holds_every_condition_on_every_annotated_frame() {
    // The bug: `--rrd` written but a condition missing, or frames missing under a condition.
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("rob.rrd");
    let (t, _) = robustness(dir.path(), &["--rrd", rrd.to_str().unwrap()]);
    let c = rrd_contents(&rrd, &["robustness/clean/image", "robustness/fog/s5/image"]);
    let frames: Vec<u64> = per_frame_mae(&t["clean"]).iter().map(|x| x.0).collect();
    let mut conditions = vec!["robustness/clean".to_string()];
    for name in ["fog", "contrast"] {
        conditions.extend(["1", "5"].map(|s| format!("robustness/{name}/s{s}")));
    }
    for cond in &conditions {
        for (entity, archetype) in [
            ("image", "EncodedImage"),
            ("confidence", "EncodedImage"),
            ("trajectory/predicted", "LineStrips2D"),
            ("trajectory/ground_truth", "LineStrips2D"),
            ("mae", "Scalars"),
        ] {
            let path = format!("{cond}/{entity}");
            assert_eq!(rrd_rows(&c, &path, archetype), frames, "{path}");
        }
        // The frames at half size, drawn at full size.
        for (frame, scale) in c["scales"][format!("{cond}/image")].as_object().unwrap() {
            assert!(
                (scale[0].as_f64().unwrap() - 2.0).abs() < 0.01,
                "{cond} frame {frame}: {scale}"
            );
        }
    }
    // The corrupted frames are logged, not the clean ones.
    let px = &c["pixels"];
    for f in &frames {
        let (a, b) = (
            &px["robustness/clean/image"][f.to_string()],
            &px["robustness/fog/s5/image"][f.to_string()],
        );
        let shift = (a[0].as_f64().unwrap() - b[0].as_f64().unwrap()).abs()
            + (a[1].as_f64().unwrap() - b[1].as_f64().unwrap()).abs();
        assert!(shift > FOG_PIXEL_SHIFT, "frame {f}: clean {a}, fog {b}");
    }
    // One view per condition; the MAE of each corruption by severity.
    let origins: Vec<&str> = c["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v[1].as_str())
        .collect();
    for cond in &conditions {
        assert!(origins.contains(&cond.as_str()), "{cond}: {origins:?}");
    }
    let on_severity = rrd_contents_on(&rrd, "severity", &[]);
    for name in ["fog", "contrast"] {
        let path = format!("robustness/mae/{name}");
        assert_eq!(rrd_rows(&on_severity, &path, "Scalars"), [1, 5], "{path}");
    }
}
