//! `esd-replay serve --catalog DIR` (#28 item 4): a results folder served as a Rerun catalog by
//! Rerun's own data server, queried with rerun-sdk's `CatalogClient` (SQL over the segment
//! table), against `esd-replay merge` over the same folder; and the refusal without `rerun`.

use std::path::Path;

use serde_json::Value;

use crate::common::{
    Server, bin, demo, free_port, python_script, rerun_program, run_ok, serve_until, synth,
};

fn serve_catalog(dir: &Path, grpc_port: u16) -> Server {
    serve_until(
        bin()
            .arg("serve")
            .arg("--catalog")
            .arg(dir)
            .args(["--port", "0", "--grpc-port", &grpc_port.to_string()])
            .env("RERUN", rerun_program()),
        "catalog rerun+http://",
    )
}

/// Catches: properties the catalog cannot see or sort (the segment table showed only Rerun's
/// name and start time), a server on another address than asked, numbers that are not the
/// reports' (the order and the means of the SQL query are `merge`'s).
#[test]
fn the_catalog_orders_the_procedures_by_mae_as_merge_does() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    std::fs::create_dir(&results).unwrap();
    let mut reports = Vec::new();
    let mut recordings = vec![demo()];
    for seed in ["5", "9"] {
        let path = dir.path().join(format!("synth-{seed}.mcap"));
        synth(&path, &["--frames", "40", "--seed", seed]);
        recordings.push(path);
    }
    for rec in &recordings {
        let stem = rec.file_stem().unwrap().to_string_lossy().into_owned();
        let report = results.join(format!("{stem}.json"));
        run_ok(
            bin()
                .arg("replay")
                .arg(rec)
                .arg("-o")
                .arg(results.join(format!("{stem}.rrd")))
                .arg("--json")
                .arg(&report),
        );
        reports.push(report);
    }
    let merged = dir.path().join("merged.json");
    run_ok(bin().arg("merge").args(&reports).arg("--json").arg(&merged));
    let merged: Value = serde_json::from_slice(&std::fs::read(&merged).unwrap()).unwrap();
    let mut want: Vec<(String, f64)> = merged["recordings"]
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
    let catalog = serve_catalog(&results, port);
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
