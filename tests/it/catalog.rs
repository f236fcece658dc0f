//! `esd-replay serve --catalog DIR` (#28 item 4): a results folder served as a Rerun catalog by
//! Rerun's own data server, queried with rerun-sdk's `CatalogClient` (SQL over the segment
//! table), against `esd-replay merge` over the same folder; and the refusal without `rerun`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;

use crate::common::{
    Server, bin, demo, free_port, python_script, read_json, rerun_program, run_ok, serve_until,
    synth,
};

/// `serve --catalog DIR` (and `extra`), read until it serves (its links made and written).
fn serve_catalog(dir: &Path, grpc_port: u16, extra: &[&std::ffi::OsStr]) -> Server {
    serve_until(
        bin()
            .arg("serve")
            .arg("--catalog")
            .arg(dir)
            .args(["--port", "0", "--grpc-port", &grpc_port.to_string()])
            .args(extra)
            .env("RERUN", rerun_program()),
        "serving until Ctrl-C",
    )
}

/// A results folder: the demo and two synthetic procedures replayed into `.rrd` files with their
/// JSON reports beside them, and `merge`'s dataset of the reports (JSON, CSV, markdown).
struct Results {
    _dir: tempfile::TempDir,
    folder: PathBuf,
    reports: Vec<PathBuf>,
    merged: Value,
    merged_csv: PathBuf,
    merged_md: PathBuf,
}

fn results() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("results");
        std::fs::create_dir(&folder).unwrap();
        let mut reports = Vec::new();
        let mut recordings = vec![demo()];
        for seed in ["5", "9"] {
            let path = dir.path().join(format!("synth-{seed}.mcap"));
            synth(&path, &["--frames", "40", "--seed", seed]);
            recordings.push(path);
        }
        for rec in &recordings {
            let stem = rec.file_stem().unwrap().to_string_lossy().into_owned();
            let report = folder.join(format!("{stem}.json"));
            run_ok(
                bin()
                    .arg("replay")
                    .arg(rec)
                    .arg("-o")
                    .arg(folder.join(format!("{stem}.rrd")))
                    .arg("--json")
                    .arg(&report),
            );
            reports.push(report);
        }
        let merged = dir.path().join("merged.json");
        let merged_csv = dir.path().join("merged.csv");
        let merged_md = dir.path().join("merged.md");
        run_ok(
            bin()
                .arg("merge")
                .args(&reports)
                .args(["--worst", "6", "--json"])
                .arg(&merged)
                .arg("--csv")
                .arg(&merged_csv)
                .arg("--markdown")
                .arg(&merged_md),
        );
        let merged = read_json(&merged);
        Results {
            _dir: dir,
            folder,
            reports,
            merged,
            merged_csv,
            merged_md,
        }
    })
}

/// Catches: properties the catalog cannot see or sort (the segment table showed only Rerun's
/// name and start time), a server on another address than asked, numbers that are not the
/// reports' (the order and the means of the SQL query are `merge`'s).
#[test]
fn the_catalog_orders_the_procedures_by_mae_as_merge_does() {
    let r = results();
    let results = &r.folder;
    let mut want: Vec<(String, f64)> = r.merged["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["recording"].as_str().unwrap().to_owned(),
                r["metrics"]["mae"]["mean"].as_f64().unwrap(),
            )
        })
        .collect();
    want.sort_by(|a, b| b.1.total_cmp(&a.1));
    assert_eq!(want.len(), 3);
    assert!(want[0].1 > want[2].1, "the MAEs differ: {want:?}");

    let port = free_port();
    let catalog = serve_catalog(results, port, &[]);
    let url = format!("rerun+http://127.0.0.1:{port}");
    assert!(catalog.stderr.contains(&url), "{}", catalog.stderr);
    assert!(
        catalog
            .url
            .contains("url=rerun%2Bhttp%3A%2F%2F127%2E0%2E0%2E1"),
        "the page is not pointed at the catalog: {}",
        catalog.url
    );
    let got: Value = serde_json::from_str(&python_script(
        "catalog_query.py",
        &[url.as_ref(), "results".as_ref()],
    ))
    .unwrap();
    let got: Vec<(String, f64)> = got
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["recording"].as_str().unwrap().to_owned(),
                r["mae_mean"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    let server_pids = || -> Vec<String> {
        let out = std::process::Command::new("pgrep")
            .args(["-f", &format!("server --host 127.0.0.1 --port {port} ")])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .map(str::to_owned)
            .collect()
    };
    for ((gr, gm), (wr, wm)) in got.iter().zip(&want) {
        assert_eq!(gr, wr, "order: {got:?} vs merge's {want:?}");
        assert!(
            (gm - wm).abs() <= 1e-9 * wm.abs().max(1.0),
            "{gr}: {gm} vs {wm}"
        );
    }
    // Stopped with Ctrl-C, it leaves no data server behind (pip's `rerun` runs the server as a
    // child of its Python wrapper).
    assert!(!server_pids().is_empty(), "no data server found to check");
    drop(catalog);
    std::thread::sleep(std::time::Duration::from_millis(500));
    assert_eq!(
        server_pids(),
        Vec::<String>::new(),
        "data servers left running"
    );
}

/// Catches: a missing `rerun` program that hangs, panics or names nothing to install.
#[test]
fn without_rerun_the_catalog_says_what_to_install() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.rrd"), b"").unwrap();
    let out = bin()
        .arg("serve")
        .arg("--catalog")
        .arg(dir.path())
        .env("RERUN", dir.path().join("no-such-rerun"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(3),
        "the environment's exit code: {err}"
    );
    assert!(
        err.contains("pip install rerun-sdk==0.36.3"),
        "does not say what to install: {err}"
    );
}

/// Each report's worst frame by `metric` (its first), as (recording id, frame, value).
fn report_worst(report: &Value, metric: &str) -> Option<(String, u64, f64)> {
    let w = report["worst_frames"][metric].get(0)?;
    Some((
        report["recording_id"].as_str()?.to_owned(),
        w["frame"].as_u64()?,
        w["value"].as_f64()?,
    ))
}

/// Catches: `merge` losing which recording (by Rerun id) and frame a worst frame is (a link
/// cannot be made from a file name), ids that are not the `.rrd` files' own, the CSV or the
/// markdown leaving them out.
#[test]
fn merge_names_the_recording_id_and_frame_of_every_worst_frame() {
    let r = results();
    // the ids as Rerun reads them from the files (rerun-sdk)
    let mut ids = std::collections::BTreeMap::new();
    for report in &r.reports {
        let rrd = report.with_extension("rrd");
        let layout: Value =
            serde_json::from_str(&python_script("rrd_layout.py", &[rrd.as_os_str()])).unwrap();
        let json = read_json(report);
        assert_eq!(
            json["recording_id"], layout["recording_id"],
            "the report does not name its .rrd's id"
        );
        ids.insert(
            json["recordings"][0].as_str().unwrap().to_owned(),
            layout["recording_id"].as_str().unwrap().to_owned(),
        );
    }
    let worst = r.merged["worst"].as_array().unwrap();
    assert_eq!(worst.len(), 6);
    let md = std::fs::read_to_string(&r.merged_md).unwrap();
    let mut csv = csv::Reader::from_path(&r.merged_csv).unwrap();
    let header = csv.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let csv_worst: Vec<csv::StringRecord> = csv
        .records()
        .map(Result::unwrap)
        .filter(|row| &row[0] == "worst")
        .collect();
    assert_eq!(csv_worst.len(), worst.len(), "the CSV's worst rows");
    for (i, (w, row)) in worst.iter().zip(&csv_worst).enumerate() {
        let recording = w["recording"].as_str().unwrap();
        let id = w["recording_id"].as_str().unwrap_or_default();
        assert_eq!(id, ids[recording], "worst frame {i}: {w}");
        let frame = w["frame"].as_u64().unwrap();
        assert_eq!(&row[col("rank")], (i + 1).to_string());
        assert_eq!(&row[col("recording")], recording);
        assert_eq!(&row[col("recording_id")], id);
        assert_eq!(&row[col("frame")], frame.to_string());
        assert_eq!(
            row[col("value")].parse::<f64>().unwrap(),
            w["value"].as_f64().unwrap()
        );
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {} ", i + 1)) && l.contains(id))
            .unwrap_or_else(|| panic!("no markdown row {} with {id}:\n{md}", i + 1));
        assert!(line.contains(&format!("| {frame} ")), "{line}");
    }
}

/// Catches: links that do not open the recording at its worst frame (a wrong segment, a cursor
/// elsewhere, an entry id of another server start), worst frames that are not the reports'
/// (the links are read from the `.rrd` files' properties), a catalog page that cannot query its
/// server from the browser.
#[test]
fn a_worst_frame_link_opens_the_recording_at_the_frame() {
    let r = results();
    let dir = tempfile::tempdir().unwrap();
    let links = dir.path().join("links.json");
    let port = free_port();
    let catalog = serve_catalog(
        &r.folder,
        port,
        &[
            "--worst".as_ref(),
            "3".as_ref(),
            "--json".as_ref(),
            links.as_os_str(),
        ],
    );
    let links = read_json(&links);
    let frames = links["frames"].as_array().unwrap();
    // per paper metric, the three recordings' worst frames, worst first: the reports' own
    let reports: Vec<Value> = r.reports.iter().map(|p| read_json(p)).collect();
    for metric in ["ade_128", "mae", "iou"] {
        let got: Vec<(String, u64, f64)> = frames
            .iter()
            .filter(|f| f["metric"] == metric)
            .map(|f| {
                (
                    f["recording_id"].as_str().unwrap().to_owned(),
                    f["frame"].as_u64().unwrap(),
                    f["value"].as_f64().unwrap(),
                )
            })
            .collect();
        let mut want: Vec<(String, u64, f64)> = reports
            .iter()
            .filter_map(|rep| report_worst(rep, metric))
            .collect();
        // the worse first: the larger, but for IoU
        want.sort_by(|a, b| {
            if metric == "iou" {
                a.2.total_cmp(&b.2)
            } else {
                b.2.total_cmp(&a.2)
            }
        });
        assert_eq!(got, want, "{metric}");
    }
    for f in frames {
        let link = f["link"].as_str().unwrap();
        assert!(
            link.starts_with(catalog.url.split("/?").next().unwrap()),
            "a link to another page than the catalog's: {link}"
        );
        let inner = percent_encoding::percent_decode_str(link.split("url=").nth(1).unwrap())
            .decode_utf8()
            .unwrap();
        assert!(
            inner.ends_with(&format!(
                "?segment_id={}#when=frame@{}",
                f["recording_id"].as_str().unwrap(),
                f["frame"]
            )),
            "{inner}"
        );
    }
    if !crate::common::chromium_available("the browser half") {
        return;
    }
    // The worst frame by MAE, away from the recording's first frame (where a cursor starts).
    let link = frames
        .iter()
        .find(|f| f["metric"] == "mae" && f["frame"].as_u64().unwrap() > 0)
        .expect("a worst frame after the first");
    let frame = link["frame"].as_u64().unwrap().to_string();
    let port_arg = port.to_string();
    let pages: Value = serde_json::from_str(&python_script(
        "catalog_page.py",
        &[
            catalog.url.as_ref(),
            link["link"].as_str().unwrap().as_ref(),
            dir.path().as_os_str(),
            "--grpc-port".as_ref(),
            port_arg.as_ref(),
            "--frame".as_ref(),
            frame.as_ref(),
        ],
    ))
    .unwrap();
    eprintln!("{pages}");
    let page = &pages["link"];
    assert_eq!(
        page["recording"], link["recording_id"],
        "the link opened another recording: {page}"
    );
    assert_eq!(
        page["frame_shown"].as_u64(),
        link["frame"].as_u64(),
        "the link's time cursor is not at the worst frame: {page}"
    );
    let catalog_page = &pages["catalog"];
    let requests = catalog_page["server_requests"].as_object().unwrap();
    // the page opens the dataset's Segments table (the link the catalog prints)
    assert_eq!(
        requests.get("/rerun.cloud.v1alpha1.RerunCloudService/ScanSegmentTable"),
        Some(&serde_json::json!([200])),
        "the catalog page did not read its dataset's segment table: {catalog_page}"
    );
    assert!(
        requests
            .values()
            .flat_map(|s| s.as_array().unwrap())
            .all(|s| s == 200),
        "the catalog page's requests to its server were refused: {catalog_page}"
    );
    for p in [page, catalog_page] {
        let unexpected = p["unexpected_console_errors"].as_array().unwrap();
        assert!(
            unexpected.is_empty(),
            "console errors beyond the known offline ones: {unexpected:?}"
        );
    }
}
