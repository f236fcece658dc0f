//! The exit codes say what failed (README, docs/design.md#exit-codes): 0 done, 1 problems in the
//! data, 2 bad arguments or cards, 3 the environment (I/O, a busy port, a missing library), 4 an
//! internal failure. The Ray driver retries 3 and 4 and never 2, so a wrong class either retries
//! what can never succeed or gives up on what would. (A missing ONNX Runtime library, 3:
//! `bad_input::a_bad_ort_lib_is_an_environment_error_that_names_the_library`.)

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::process::Output;

use crate::common::{self, bin};

fn code_and_stderr(out: &Output) -> (Option<i32>, String) {
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Bug caught: a run that finished exited non-zero, or a damaged recording (data) exited as
/// anything but 1.
#[test]
fn done_is_0_and_a_damaged_recording_is_1() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .arg("eval")
        .arg(common::demo())
        .args(["--backend", "mock", "--end", "1"])
        .output()
        .unwrap();
    assert_eq!(
        code_and_stderr(&out).0,
        Some(0),
        "{:?}",
        code_and_stderr(&out)
    );
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, b"not an MCAP file\n".repeat(100)).unwrap();
    let (code, err) = code_and_stderr(
        &bin()
            .arg("eval")
            .arg(&damaged)
            .args(["--backend", "mock"])
            .output()
            .unwrap(),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("is not an MCAP file"), "{err}");
}

/// Bug caught: a bad model card (the user's input, never worth a retry) exited 1 like damaged
/// data, and a bad option not as clap's 2.
#[test]
fn a_bad_card_and_a_bad_option_are_2() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    for entry in std::fs::read_dir(common::repo_root().join("models")).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            std::fs::copy(&path, models.join(path.file_name().unwrap())).unwrap();
        }
    }
    let card = models.join("trajectory.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&card).unwrap()).unwrap();
    json["frames"] = serde_json::json!(0);
    std::fs::write(&card, json.to_string()).unwrap();
    let (code, err) = code_and_stderr(
        &bin()
            .arg("eval")
            .arg(common::demo())
            .arg("--models")
            .arg(&models)
            .args(["--backend", "tract", "--end", "1"])
            .output()
            .unwrap(),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("trajectory.json"), "{err}");

    let (code, err) = code_and_stderr(&bin().args(["eval", "--no-such-option"]).output().unwrap());
    assert_eq!(code, Some(2), "{err}");
}

/// Bug caught: an output that cannot be written (a full disk; here a file-size limit of 1 byte,
/// EFBIG) exited 1 or 2 instead of as the environment's failure.
#[test]
fn an_io_failure_is_3() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let mut cmd = bin();
    cmd.arg("eval")
        .arg(common::demo())
        .args(["--backend", "mock", "--end", "1", "--json"])
        .arg(&json);
    // SAFETY: async-signal-safe calls only, between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            // Ignored, a write past the limit fails with EFBIG instead of killing the process.
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let limit = libc::rlimit {
                rlim_cur: 1,
                rlim_max: 1,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let (code, err) = code_and_stderr(&cmd.output().unwrap());
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("report.json"), "{err}");
    assert!(!json.exists(), "no partial report is left");
}

/// Bug caught: a port in use (another server's, not the user's mistake) exited 2.
#[test]
fn a_busy_port_is_3() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("demo.rrd");
    common::run_ok(
        bin()
            .arg("replay")
            .arg(common::demo())
            .args(["--backend", "mock", "--end", "0.5", "-o"])
            .arg(&rrd),
    );
    let busy = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port().to_string();
    let (code, err) = code_and_stderr(
        &bin()
            .arg("serve")
            .arg(&rrd)
            .args(["--grpc-port", &port])
            .output()
            .unwrap(),
    );
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains(&port), "{err}");
}

/// Bug caught: a broken internal invariant (a bug: here the hidden fault switch) exited 2 like a
/// bad argument, so a batch driver never retried it and the user looked for a wrong option.
#[test]
fn an_internal_failure_is_4() {
    let (code, err) = code_and_stderr(
        &bin()
            .arg("eval")
            .arg(common::demo())
            .args(["--backend", "mock", "--end", "1"])
            .env("ESD_REPLAY_FAULT", "internal")
            .output()
            .unwrap(),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("internal error"), "{err}");
}

/// Bugs caught: `--connect` to a viewer that is not there ran for minutes with no output (the
/// SDK's flush waits for ever), or exited 0 or 2, or left a report; a viewer that stops taking
/// the recording (here a port that accepts and hangs up) the same. Both within the sweep's guard
/// of 30 s, exit 3, the URL named.
#[test]
fn an_unreachable_or_vanished_viewer_is_3_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    let closed = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let hangs_up = TcpListener::bind("127.0.0.1:0").unwrap();
    let hangs_up_port = hangs_up.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for conn in hangs_up.incoming() {
            drop(conn);
        }
    });
    for port in [closed, hangs_up_port] {
        let url = format!("rerun+http://127.0.0.1:{port}/proxy");
        let mut child = bin()
            .arg("replay")
            .arg(common::demo())
            .args(["--backend", "mock", "--connect", &url, "--report"])
            .arg(&report)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let started = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if started.elapsed() > std::time::Duration::from_secs(30) {
                let _ = child.kill();
                panic!("--connect {url}: still running after 30 s");
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert_eq!(status.code(), Some(3), "{url}: {err}");
        assert!(err.contains(&url), "{err}");
        assert!(err.contains("--spawn"), "says what to do: {err}");
        assert!(
            !report.exists(),
            "no report of a run that did not reach its viewer"
        );
    }
}
