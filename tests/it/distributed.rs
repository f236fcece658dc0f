//! The Ray driver (`distributed/`, `esd-replay-ray`) end to end on a real local Ray cluster on
//! 127.0.0.1 with this build's binary: its pytest suite (`distributed/tests/`), in the
//! environment `distributed/setup.sh` creates (ray, pytest, numpy; pinned).

use crate::common;

use std::path::PathBuf;
use std::process::Command;

/// The driver's environment's Python, created on first use; `ESD_REPLAY_RAY_PYTHON` overrides it.
fn ray_python() -> PathBuf {
    if let Ok(p) = std::env::var("ESD_REPLAY_RAY_PYTHON") {
        return PathBuf::from(p);
    }
    let root = common::repo_root();
    let status = Command::new("bash")
        .arg(root.join("distributed/setup.sh"))
        .status()
        .expect("bash runs");
    assert!(status.success(), "distributed/setup.sh failed");
    root.join("distributed/.venv/bin/python")
}

/// Catches every failure the suite checks for (see each test's docstring): the Ray run against
/// four sequential `eval --json` runs and numpy's aggregates, a SIGKILLed task, a damaged and a
/// missing recording, resume.
#[test]
fn ray_driver_suite() {
    let out = Command::new(ray_python())
        .args([
            "-m",
            "pytest",
            "-v",
            "-p",
            "no:cacheprovider",
            "distributed/tests",
        ])
        .current_dir(common::repo_root())
        .env("ESD_REPLAY_BIN", env!("CARGO_BIN_EXE_esd-replay"))
        .output()
        .expect("pytest runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "the Ray driver's tests failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}
