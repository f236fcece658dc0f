//! `esd-replay merge`: the dataset figures equal the aggregates of all the recordings' frames
//! together (checked here against an independent computation from the reports' per-frame
//! values), NaN metrics, clips of the same name in two recordings, events, failures (unreadable
//! reports, failed frames, `--failures`), the same recording twice, and the CSV/markdown views.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use common::{bin, read_json, run_ok, synth};
use serde_json::Value;

/// Three `eval --json` reports: `a` (12 frames at 2 fps), `b` (20 frames, another scene) and `a2` (the
/// scene of `a` in another file, so the same clip ids).
struct Reports {
    dir: tempfile::TempDir,
    a: PathBuf,
    b: PathBuf,
    a2: PathBuf,
}

fn reports() -> &'static Reports {
    static R: OnceLock<Reports> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let eval = |name: &str, extra: &[&str]| {
            let rec = dir.path().join(format!("{name}.mcap"));
            synth(&rec, extra);
            let json = dir.path().join(format!("{name}.json"));
            run_ok(
                bin()
                    .arg("eval")
                    .arg(&rec)
                    .args(["--backend", "tract", "--workers", "1", "--json"])
                    .arg(&json),
            );
            json
        };
        let a = eval("a", &["--fps", "2"]);
        let b = eval("b", &["--fps", "2", "--frames", "20", "--seed", "8"]);
        let a2 = eval("a2", &["--fps", "2"]);
        Reports { dir, a, b, a2 }
    })
}

/// `merge REPORTS --json OUT` (and any `extra`); the dataset and the process's output.
fn merge(reports: &[&Path], extra: &[&str]) -> (Value, Output) {
    let out = tempfile::tempdir().unwrap();
    let json = out.path().join("dataset.json");
    let output = bin()
        .arg("merge")
        .args(reports)
        .arg("--json")
        .arg(&json)
        .args(extra)
        .output()
        .unwrap();
    let dataset = if json.exists() {
        read_json(&json)
    } else {
        Value::Null
    };
    (dataset, output)
}

/// Writes `report` with `edit` applied, beside the originals.
fn edited(from: &Path, name: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut v = read_json(from);
    edit(&mut v);
    let path = reports().dir.path().join(name);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    path
}

const METRICS: [(&str, &str, &str); 9] = [
    ("ade", "trajectory", "image_px.ade"),
    ("fde", "trajectory", "image_px.fde"),
    ("frechet", "trajectory", "image_px.frechet"),
    ("ade_128", "trajectory", "model_128.ade"),
    ("fde_128", "trajectory", "model_128.fde"),
    ("frechet_128", "trajectory", "model_128.frechet"),
    ("mae", "confidence", "mae"),
    ("mse", "confidence", "mse"),
    ("iou", "confidence", "iou"),
];

/// A frame's value of a metric: `None` without it, NaN when written as `null`.
fn value(frame: &Value, group: &str, path: &str) -> Option<f64> {
    let mut v = frame.get(group)?;
    for k in path.split('.') {
        v = &v[k];
    }
    Some(v.as_f64().unwrap_or(f64::NAN))
}

/// numpy's default (linear) percentile, written here independently of the library.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
    sorted[lo] + (rank - lo as f64) * (sorted[hi] - sorted[lo])
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

/// Checks `got` (a dataset's `metrics`) against the frames' values.
fn assert_exact(got: &Value, frames: &[&Value], what: &str) {
    for (name, group, path) in METRICS {
        let values: Vec<f64> = frames
            .iter()
            .filter_map(|f| value(f, group, path))
            .collect();
        if values.is_empty() {
            assert!(got.get(name).is_none(), "{what}: {name}");
            continue;
        }
        let mut finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        finite.sort_by(f64::total_cmp);
        let s = &got[name];
        assert_eq!(s["count"], finite.len(), "{what} {name} count");
        assert_eq!(
            s["skipped"],
            values.len() - finite.len(),
            "{what} {name} skipped"
        );
        let mean = finite.iter().sum::<f64>() / finite.len() as f64;
        for (k, want) in [
            ("mean", mean),
            ("median", quantile(&finite, 0.5)),
            ("p90", quantile(&finite, 0.9)),
            ("max", *finite.last().unwrap()),
        ] {
            let have = s[k].as_f64().unwrap();
            assert!(close(have, want), "{what} {name} {k}: {have} != {want}");
        }
    }
}

/// The frames of a report that carry a metric.
fn scored(report: &Value) -> Vec<Value> {
    report["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f.get("trajectory").is_some() || f.get("confidence").is_some())
        .cloned()
        .collect()
}

/// Catches: dataset figures computed as means of the per-recording means (the recordings have
/// different frame counts, so the two differ), medians of medians, per-recording figures
/// mixed up.
#[test]
fn dataset_figures_are_exact_over_every_frame() {
    let r = reports();
    let (dataset, out) = merge(&[&r.a, &r.b], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (a, b) = (scored(&read_json(&r.a)), scored(&read_json(&r.b)));
    assert!(
        !a.is_empty() && a.len() != b.len(),
        "needs two recordings of different annotated frame counts"
    );
    let all: Vec<&Value> = a.iter().chain(&b).collect();
    assert_eq!(dataset["frames"], all.len());
    assert_exact(&dataset["metrics"], &all, "dataset");
    assert_exact(
        &dataset["recordings"][0]["metrics"],
        &a.iter().collect::<Vec<_>>(),
        "a",
    );
    assert_exact(
        &dataset["recordings"][1]["metrics"],
        &b.iter().collect::<Vec<_>>(),
        "b",
    );
    // The mean of the two means is not the dataset's mean: the test can tell them apart.
    let mean = |m: &Value| m["ade_128"]["mean"].as_f64().unwrap();
    let of_means = (mean(&dataset["recordings"][0]["metrics"])
        + mean(&dataset["recordings"][1]["metrics"]))
        / 2.0;
    assert!(!close(of_means, mean(&dataset["metrics"])));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("Mean per recording and over the dataset"),
        "{stdout}"
    );
}

/// Catches: the worst frames ranked within one recording, or naming the wrong recording.
#[test]
fn worst_frames_are_ranked_across_the_dataset() {
    let r = reports();
    let (dataset, out) = merge(&[&r.a, &r.b], &["--worst", "5", "--worst-by", "mae"]);
    assert!(out.status.success());
    let mut all: Vec<(f64, String, u64)> = Vec::new();
    for (path, frames) in [
        (&r.a, scored(&read_json(&r.a))),
        (&r.b, scored(&read_json(&r.b))),
    ] {
        let name = read_json(path)["recordings"][0]
            .as_str()
            .unwrap()
            .to_string();
        for f in frames {
            if let Some(v) = value(&f, "confidence", "mae").filter(|v| v.is_finite()) {
                all.push((v, name.clone(), f["frame"].as_u64().unwrap()));
            }
        }
    }
    all.sort_by(|x, y| y.0.total_cmp(&x.0));
    let want: Vec<(f64, String, u64)> = all.into_iter().take(5).collect();
    let got: Vec<(f64, String, u64)> = dataset["worst"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w["value"].as_f64().unwrap(),
                w["recording"].as_str().unwrap().to_string(),
                w["frame"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got, want);
    assert_eq!(dataset["worst_by"], "mae");
}

/// Catches: clips of the same id in two recordings merged into one row.
#[test]
fn clips_are_per_recording() {
    let r = reports();
    let (dataset, out) = merge(&[&r.a, &r.a2], &[]);
    assert!(out.status.success());
    let clips = dataset["clips"].as_array().unwrap();
    let one = read_json(&r.a)["summary"]["clips"]
        .as_array()
        .unwrap()
        .len();
    assert!(one > 0);
    assert_eq!(clips.len(), 2 * one, "{clips:#?}");
    for (c, want) in clips[..one]
        .iter()
        .zip(read_json(&r.a)["summary"]["clips"].as_array().unwrap())
    {
        assert_eq!(c["clip"], want["clip"]);
        assert_eq!(c["frames"], want["frames"]);
        assert_eq!(
            c["metrics"], want["metrics"],
            "one recording's clip = its report's"
        );
    }
    assert_ne!(clips[0]["recording"], clips[one]["recording"]);
}

/// Catches: a NaN metric (written as `null`) making the report unreadable, or counted as 0.
#[test]
fn null_metrics_are_skipped_and_counted() {
    let r = reports();
    let mut nulled = 0;
    let path = edited(&r.a, "a-nan.json", |v| {
        for f in v["frames"].as_array_mut().unwrap() {
            if f.get("trajectory").is_some() && nulled < 2 {
                f["trajectory"]["model_128"]["ade"] = Value::Null;
                nulled += 1;
            }
        }
    });
    let (dataset, out) = merge(&[&path, &r.b], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (a, b) = (scored(&read_json(&path)), scored(&read_json(&r.b)));
    let all: Vec<&Value> = a.iter().chain(&b).collect();
    assert_eq!(dataset["metrics"]["ade_128"]["skipped"], 2);
    assert_exact(&dataset["metrics"], &all, "dataset");
}

/// Catches: event counts not added up over the recordings, a recording's episodes not passed
/// through with it, and a report whose episodes cannot be read merged without them (silent
/// loss) instead of listed as a failure.
#[test]
fn events_are_added_per_kind_and_episodes_pass_through() {
    let r = reports();
    let episode = serde_json::json!({
        "kind": "tip_low_confidence", "start_frame": 3, "end_frame": 5, "start_ns": 3,
        "end_ns": 5, "duration_s": 2e-9, "frames": 3, "worst": 0.1, "worst_frame": 4,
        "message": "tip confidence below 0.3 for 3 frames",
    });
    let a = edited(&r.a, "a-events.json", |v| {
        v["event_frames"] = serde_json::json!({"tip_low_confidence": 2, "model": 1});
    });
    let b = edited(&r.b, "b-events.json", |v| {
        v["event_frames"] = serde_json::json!({"tip_low_confidence": 3});
        v["events"] = serde_json::json!([episode.clone()]);
    });
    let (dataset, out) = merge(&[&a, &b], &[]);
    assert!(out.status.success());
    assert_eq!(
        dataset["events"],
        serde_json::json!({"model": 1, "tip_low_confidence": 5})
    );
    assert_eq!(
        dataset["recordings"][1]["events"],
        serde_json::json!([episode])
    );
    let bad = edited(&r.b, "b-bad-events.json", |v| {
        v["events"] = serde_json::json!([{"kind": "x"}]);
    });
    let (dataset, out) = merge(&[&a, &bad], &[]);
    assert_eq!(out.status.code(), Some(1));
    let failure = dataset["failures"][0]["error"].as_str().unwrap();
    assert!(failure.contains("events[0].kind"), "{failure}");
    assert_eq!(dataset["reports"], 1);
}

/// Catches: an unreadable report stopping the merge (or vanishing without a word), failed
/// frames and the driver's failures not listed, exit 0 with failures.
#[test]
fn failures_are_listed_and_the_others_merged() {
    let r = reports();
    let garbage = r.dir.path().join("garbage.json");
    std::fs::write(&garbage, "{ not json").unwrap();
    let failed = edited(&r.b, "b-failed.json", |v| v["frames_failed"] = 2.into());
    let driver = r.dir.path().join("failures.json");
    std::fs::write(
        &driver,
        r#"[{"source": "manifest.txt:3", "recordings": ["/x/missing.mcap"], "error": "not found"}]"#,
    )
    .unwrap();
    let (dataset, out) = merge(
        &[&r.a, &garbage, &failed],
        &["--failures", driver.to_str().unwrap()],
    );
    assert_eq!(out.status.code(), Some(1));
    let failures = dataset["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 3, "{failures:#?}");
    assert_eq!(failures[0]["source"], "manifest.txt:3");
    assert_eq!(failures[0]["error"], "not found");
    assert_eq!(failures[1]["source"], garbage.display().to_string());
    let error = failures[1]["error"].as_str().unwrap();
    assert!(error.contains("not a report"), "{failures:#?}");
    // Catches: the report's path said again in its error (the source names it).
    assert!(!error.contains("garbage.json"), "{error}");
    assert_eq!(failures[2]["source"], failed.display().to_string());
    assert!(failures[2]["error"].as_str().unwrap().starts_with("2 of "));
    assert_eq!(dataset["reports"], 2);
    assert_eq!(dataset["frames_failed"], 2);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("failed: manifest.txt:3: not found"),
        "{stdout}"
    );
}

/// Catches: a report of which no frame could be read (esd-replay itself now refuses such a run,
/// but a report from another version, or edited, can still say so) passing as a recording that
/// merely had no annotations.
#[test]
fn a_recording_without_frames_is_a_failure() {
    let r = reports();
    let junk = r.dir.path().join("junk.mcap");
    let mut report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&r.a).unwrap()).unwrap();
    report["recordings"] = serde_json::json!([junk.display().to_string()]);
    report["frames"] = serde_json::json!([]);
    report["frames_total"] = 0.into();
    report["frames_annotated"] = 0.into();
    report["problems"] = serde_json::json!({"BadRecord": 3});
    let json = r.dir.path().join("junk.json");
    std::fs::write(&json, serde_json::to_vec(&report).unwrap()).unwrap();
    let (dataset, out) = merge(&[&r.a, &json], &[]);
    assert_eq!(out.status.code(), Some(1));
    let failures = dataset["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1, "{failures:#?}");
    assert_eq!(failures[0]["source"], json.display().to_string());
    let error = failures[0]["error"].as_str().unwrap();
    assert_eq!(error, "no frame could be read (damage: BadRecord 3)");
    assert_eq!(dataset["damaged"][0], junk.display().to_string());
}

/// Catches: the same recording's frames counted twice.
#[test]
fn the_same_recording_twice_is_refused() {
    let r = reports();
    let (_, out) = merge(&[&r.a, &r.b, &r.a], &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("would count twice"), "{stderr}");
}

/// Catches: the CSV or markdown views disagreeing with the JSON (rows lost, columns swapped).
#[test]
fn csv_and_markdown_carry_the_figures() {
    let r = reports();
    let dir = tempfile::tempdir().unwrap();
    let (csv_path, md_path) = (dir.path().join("d.csv"), dir.path().join("d.md"));
    let (dataset, out) = merge(
        &[&r.a, &r.b],
        &[
            "--csv",
            csv_path.to_str().unwrap(),
            "--markdown",
            md_path.to_str().unwrap(),
        ],
    );
    assert!(out.status.success());
    let mut csv = csv::Reader::from_path(&csv_path).unwrap();
    let (worst, rows): (Vec<csv::StringRecord>, Vec<csv::StringRecord>) = csv
        .records()
        .map(Result::unwrap)
        .partition(|r| &r[0] == "worst");
    let n = |v: &Value| v.as_object().unwrap().len();
    let clips: usize = dataset["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| n(&c["metrics"]))
        .sum();
    let recs: usize = dataset["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| n(&r["metrics"]))
        .sum();
    assert_eq!(rows.len(), n(&dataset["metrics"]) + recs + clips);
    // then the worst frames, in rank order (their recording ids: tests/it/catalog.rs)
    let frames: Vec<(String, u64)> = worst
        .iter()
        .map(|r| (r[1].to_owned(), r[13].parse().unwrap()))
        .collect();
    let want: Vec<(String, u64)> = dataset["worst"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w["recording"].as_str().unwrap().to_owned(),
                w["frame"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(frames, want, "the CSV's worst frames");
    let ade = rows
        .iter()
        .find(|r| &r[0] == "dataset" && &r[4] == "ade_128")
        .unwrap();
    let s = &dataset["metrics"]["ade_128"];
    assert_eq!(ade[5].parse::<u64>().unwrap(), s["count"].as_u64().unwrap());
    for (i, k) in [(7, "mean"), (8, "median"), (9, "p90"), (10, "max")] {
        assert_eq!(
            ade[i].parse::<f64>().unwrap(),
            s[k].as_f64().unwrap(),
            "{k}"
        );
    }
    let md = std::fs::read_to_string(&md_path).unwrap();
    markdown_carries_the_figures(&md, &dataset);
}

/// The metrics of the markdown tables, by column header: their keys in the JSON.
const MARKDOWN_METRICS: [(&str, &str); 10] = [
    ("ADE (128)", "ade_128"),
    ("FDE (128)", "fde_128"),
    ("FD (128)", "frechet_128"),
    ("MAE", "mae"),
    ("MSE", "mse"),
    ("IoU", "iou"),
    ("ADE (px)", "ade"),
    ("FDE (px)", "fde"),
    ("FD (px)", "frechet"),
    ("Tip conf.", "tip_confidence"),
];

fn metric_key(header: &str) -> &'static str {
    MARKDOWN_METRICS
        .iter()
        .find(|(h, _)| *h == header)
        .unwrap_or_else(|| panic!("a markdown column of no known metric: {header:?}"))
        .1
}

/// The tables of a markdown document, each under the heading before it: its rows of cells
/// (split on `|` and trimmed, the `|---|` separator left out, so any padding or separator
/// width reads the same), the header first.
fn markdown_tables(md: &str) -> Vec<(String, Vec<Vec<String>>)> {
    let mut tables: Vec<(String, Vec<Vec<String>>)> = Vec::new();
    let (mut heading, mut in_table) = (String::new(), false);
    for line in md.lines().map(str::trim) {
        if let Some(h) = line.strip_prefix('#') {
            heading = h.trim_start_matches('#').trim().to_owned();
        }
        if !line.starts_with('|') {
            in_table = false;
            continue;
        }
        let cells: Vec<String> = line
            .trim_matches('|')
            .split('|')
            .map(|c| c.trim().to_owned())
            .collect();
        let separator = cells
            .iter()
            .all(|c| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':')));
        if !in_table {
            tables.push((heading.clone(), Vec::new()));
            in_table = true;
        }
        if !separator {
            tables.last_mut().unwrap().1.push(cells);
        }
    }
    tables
}

/// The table under the heading starting with `heading`.
fn table<'a>(tables: &'a [(String, Vec<Vec<String>>)], heading: &str) -> &'a [Vec<String>] {
    let found: Vec<_> = tables
        .iter()
        .filter(|(h, _)| h.starts_with(heading))
        .collect();
    assert_eq!(found.len(), 1, "one table under {heading:?}: {tables:?}");
    &found[0].1
}

/// Whether a markdown cell shows `value` (a number, or null as `-`), to the digits it prints
/// (at least 4 significant ones, or 2 decimals).
fn shows(cell: &str, value: &Value) -> bool {
    let Some(v) = value.as_f64() else {
        return value.is_null() && cell == "-";
    };
    let Ok(c) = cell.parse::<f64>() else {
        return false;
    };
    let decimals = cell.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    let half_digit = 0.5 * 10f64.powi(-decimals);
    half_digit <= (0.005f64).max(v.abs() * 5e-4) && (c - v).abs() <= half_digit * (1.0 + 1e-9)
}

/// A recording's name in the clip table: its first file's stem.
fn stem(recording: &str) -> String {
    let first = recording.split(';').next().unwrap();
    Path::new(first)
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned()
}

/// The markdown's dataset table (every metric's count, skipped and distribution) and its tables
/// of means per recording (and the dataset's row) and per clip: each row the JSON's, named as
/// the JSON names it, each cell in its column the JSON's value.
fn markdown_carries_the_figures(md: &str, dataset: &Value) {
    let tables = markdown_tables(md);
    let metrics = dataset["metrics"].as_object().unwrap();

    let rows = table(&tables, "Dataset");
    assert_eq!(
        rows[0],
        ["metric", "count", "skipped", "mean", "median", "p90", "max"],
        "{md}"
    );
    let mut got: Vec<&str> = rows[1..].iter().map(|r| metric_key(&r[0])).collect();
    let mut want: Vec<&str> = metrics.keys().map(String::as_str).collect();
    want.sort();
    got.sort();
    assert_eq!(got, want, "a row per metric of the JSON:\n{md}");
    for row in &rows[1..] {
        let s = &metrics[metric_key(&row[0])];
        for (cell, k) in row[1..].iter().zip(&rows[0][1..]) {
            let ok = match k.as_str() {
                "count" | "skipped" => cell.parse::<u64>().ok() == s[k].as_u64(),
                _ => shows(cell, &s[k]),
            };
            assert!(
                ok,
                "dataset {} {k}: {cell:?}, the JSON {}\n{md}",
                row[0], s[k]
            );
        }
    }

    // A table of means: every row of `want` (name, frames, metrics) and no other, each cell
    // the JSON's in its column.
    let means = |heading: &str, first: &str, want: Vec<(String, &Value, &Value)>| {
        let rows = table(&tables, heading);
        assert_eq!(rows[0][..2], [first, "frames"], "{heading}\n{md}");
        assert_eq!(rows.len() - 1, want.len(), "{heading}: one row each\n{md}");
        for (name, frames, metrics) in want {
            let found: Vec<_> = rows[1..].iter().filter(|r| r[0] == name).collect();
            assert_eq!(found.len(), 1, "{heading}: one row {name:?}\n{md}");
            let row = found[0];
            assert_eq!(row.len(), rows[0].len(), "{heading} {name}\n{md}");
            assert_eq!(row[1].parse::<u64>().ok(), frames.as_u64(), "{name} frames");
            for (cell, header) in row[2..].iter().zip(&rows[0][2..]) {
                let key = metric_key(header);
                let mean = &metrics[key]["mean"];
                assert!(
                    shows(cell, mean),
                    "{heading} {name} {header}: {cell:?}, the JSON's mean {mean}\n{md}"
                );
            }
        }
    };
    let recordings = dataset["recordings"].as_array().unwrap();
    let mut want: Vec<(String, &Value, &Value)> = recordings
        .iter()
        .map(|r| {
            (
                r["recording"].as_str().unwrap().to_owned(),
                &r["frames"],
                &r["metrics"],
            )
        })
        .collect();
    want.push((
        "**dataset**".to_owned(),
        &dataset["frames"],
        &dataset["metrics"],
    ));
    means("Mean per recording", "recording", want);
    let clips = dataset["clips"].as_array().unwrap();
    assert!(!clips.is_empty());
    let want = clips
        .iter()
        .map(|c| {
            let name = format!(
                "{} / {}",
                stem(c["recording"].as_str().unwrap()),
                c["clip"].as_str().unwrap_or("(none)")
            );
            (name, &c["frames"], &c["metrics"])
        })
        .collect();
    means("Mean per clip", "clip", want);
}

/// `robustness --json` tables (fog at severities 1 and 5) of the recordings `a` and `b` of
/// [`reports`].
fn robustness_tables() -> &'static (PathBuf, PathBuf) {
    static R: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    R.get_or_init(|| {
        let dir = reports().dir.path();
        let table = |name: &str| {
            let json = dir.join(format!("{name}-robustness.json"));
            run_ok(
                bin()
                    .arg("robustness")
                    .arg(dir.join(format!("{name}.mcap")))
                    .args(["--corruptions", "fog", "--severities", "1,5"])
                    .args(["--backend", "tract", "--workers", "1", "--json"])
                    .arg(&json),
            );
            json
        };
        (table("a"), table("b"))
    })
}

/// The cells of a robustness table: clean first, then each corruption's severities.
fn cells(table: &Value) -> Vec<&Value> {
    std::iter::once(&table["clean"])
        .chain(
            table["corruptions"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|r| r["per_severity"].as_array().unwrap()),
        )
        .collect()
}

/// Catches: robustness tables not merged (listed as failures), a merged cell summarised as the
/// mean of the tables' means (the recordings have different annotated frame counts) or from one
/// table's frames only, the conditions' frames mixed up, the severity and corruption means not
/// recomputed from the merged cells.
#[test]
fn robustness_cells_are_exact_over_every_recordings_frames() {
    let (ra, rb) = robustness_tables();
    let dir = tempfile::tempdir().unwrap();
    let csv_path = dir.path().join("t.csv");
    let (merged, out) = merge(&[ra, rb], &["--csv", csv_path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (ta, tb) = (read_json(ra), read_json(rb));
    assert_ne!(ta["frames"], tb["frames"], "needs different frame counts");
    assert_eq!(
        merged["frames"].as_u64().unwrap(),
        ta["frames"].as_u64().unwrap() + tb["frames"].as_u64().unwrap()
    );
    assert_eq!(merged["failures"], serde_json::json!([]));
    assert_eq!(merged["reports"].as_array().unwrap().len(), 2);
    let (ca, cb, cm) = (cells(&ta), cells(&tb), cells(&merged));
    assert_eq!(cm.len(), 3, "clean, fog 1, fog 5");
    for ((a, b), m) in ca.iter().zip(&cb).zip(&cm) {
        assert_eq!(
            (a["severity"].clone(), a.get("corruption")),
            (m["severity"].clone(), m.get("corruption"))
        );
        let frames: Vec<&Value> = a["per_frame"]
            .as_array()
            .unwrap()
            .iter()
            .chain(b["per_frame"].as_array().unwrap())
            .collect();
        let what = format!("cell {} {}", m["corruption"], m["severity"]);
        assert_eq!(m["frames"], frames.len(), "{what}");
        assert_eq!(
            m["per_frame"].as_array().unwrap().len(),
            frames.len(),
            "{what}"
        );
        assert_exact(&m["metrics"], &frames, &what);
    }
    // The corruption's mean over severities, and the table's mean, from the merged cells.
    let mean = |cell: &Value| cell["metrics"]["mae"]["mean"].as_f64().unwrap();
    let fog = &merged["corruptions"][0];
    let over_severities = (mean(cm[1]) + mean(cm[2])) / 2.0;
    let have = fog["mean_over_severities"]["mae"].as_f64().unwrap();
    assert!(close(have, over_severities), "{have} != {over_severities}");
    assert!(close(
        merged["mean"]["mae"].as_f64().unwrap(),
        over_severities
    ));
    // The mean of the two tables' means is not the merged mean: the test can tell them apart.
    assert!(!close((mean(ca[0]) + mean(cb[0])) / 2.0, mean(cm[0])));
    // The CSV is the robustness table's: one row per condition, with the merged means.
    let mut csv = csv::Reader::from_path(&csv_path).unwrap();
    let mae_column = csv.headers().unwrap().iter().position(|h| h == "mae");
    let mae_column = mae_column.expect("a mae column");
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3);
    assert_eq!((&rows[2][0], &rows[2][2]), ("fog", "5"));
    assert_eq!(
        rows[2][3].parse::<usize>().unwrap(),
        cm[2]["per_frame"].as_array().unwrap().len()
    );
    assert_eq!(rows[2][mae_column].parse::<f64>().unwrap(), mean(cm[2]));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("mae by severity"), "{stdout}");
}

/// Catches: a robustness table merged into an eval dataset (or the other way round) instead of a
/// clear refusal; tables of different conditions (here another seed) merged cell by cell.
#[test]
fn robustness_tables_are_not_mixed_with_reports_or_other_conditions() {
    let r = reports();
    let (ra, rb) = robustness_tables();
    let (merged, out) = merge(&[&r.a, ra], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(merged, Value::Null, "nothing written");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot merge robustness tables") && stderr.contains("eval/replay reports"),
        "{stderr}"
    );
    let other_seed = edited(rb, "b-robustness-seed.json", |v| v["seed"] = 7.into());
    let (_, out) = merge(&[ra, &other_seed], &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("different conditions"), "{stderr}");
    // Catches: the same recording's table given twice, its frames counted twice.
    let again = edited(ra, "a-robustness-again.json", |_| {});
    let (merged, out) = merge(&[ra, &again], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(merged, Value::Null, "nothing written");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("robustness tables of the same recordings"),
        "{stderr}"
    );
}
