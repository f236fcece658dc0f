//! Runs that can yield no frame fail loudly: a non-zero exit, a message naming the channels seen
//! and the roles missed, and no output file (defect 2 of issue #11).

use crate::common;

use std::path::Path;
use std::process::Output;

use common::{bin, demo, python};

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Bug caught: a recording without an image channel replayed as 0 frames with exit code 0 and an
/// empty `.rrd`. The file is written by the official Python writer and holds only a channel no
/// role takes.
#[test]
fn a_recording_without_an_image_channel_is_refused_and_names_its_channels() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("notes.mcap");
    let script = r#"
import sys, json
from mcap.writer import Writer
with open(sys.argv[1], "wb") as f:
    w = Writer(f)
    w.start()
    s = w.register_schema(name="notes", encoding="jsonschema", data=b"{}")
    c = w.register_channel(topic="/operator/notes", message_encoding="json", schema_id=s)
    for i in range(5):
        w.add_message(c, log_time=i * 10**8, publish_time=i * 10**8, data=json.dumps({"i": i}).encode())
    w.finish()
"#;
    let status = std::process::Command::new(python())
        .args(["-c", script])
        .arg(&mcap)
        .status()
        .unwrap();
    assert!(status.success());
    let rrd = dir.path().join("notes.rrd");
    let out = bin()
        .arg("replay")
        .arg(&mcap)
        .arg("-o")
        .arg(&rrd)
        .output()
        .unwrap();
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{msg}");
    assert!(msg.contains("no channel plays the image role"), "{msg}");
    assert!(msg.contains("/operator/notes (notes, json)"), "{msg}");
    assert!(msg.contains("roles missed: image"), "{msg}");
    assert_no_file(&rrd);
}

/// Bug caught: a topic override naming a channel that does not exist silently gave 0 frames.
#[test]
fn an_image_override_matching_nothing_is_refused_with_the_channels_it_could_have_named() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("demo.rrd");
    let out = bin()
        .arg("replay")
        .arg(demo())
        .args(["--topics", "image=/camera/nope", "--end", "1"])
        .arg("-o")
        .arg(&rrd)
        .output()
        .unwrap();
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("--topics image=/camera/nope matches no channel"),
        "{msg}"
    );
    // the demo's real image channel is listed so the user can correct the override
    assert!(msg.contains("/endoscope/image/compressed"), "{msg}");
    assert_no_file(&rrd);
}

/// Bug caught: a selection past the recording's end gave an empty report and exit code 0.
#[test]
fn a_selection_past_the_end_is_refused_with_the_recordings_span() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let out = bin()
        .arg("eval")
        .arg(demo())
        .args(["--start", "100000", "--backend", "mock"])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(msg.contains("--start/--end select nothing"), "{msg}");
    // the demo is 30 s long: its span is in the message
    assert!(
        msg.contains("span 29.9") || msg.contains("span 30.0"),
        "{msg}"
    );
    assert_no_file(&json);
}

/// Bug caught: a path that is no recording said `No such device (os error 19)` (a directory),
/// repeated its cause (a missing file), or read as a recording without channels (not MCAP).
#[test]
fn paths_that_are_no_recording_say_what_they_are_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let png = common::repo_root().join("tests/fixtures/onnx/pattern.png");
    let missing = dir.path().join("missing.mcap");
    for (path, needle) in [
        (dir.path().to_path_buf(), "is a directory, not an MCAP file"),
        (empty.clone(), "is empty, not an MCAP file"),
        (
            png,
            "is not an MCAP file (it does not start with the MCAP magic bytes)",
        ),
        (missing.clone(), "No such file or directory"),
    ] {
        let out = bin()
            .arg("replay")
            .arg(&path)
            .arg("-o")
            .arg(dir.path().join("out.rrd"))
            .output()
            .unwrap();
        let msg = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{}: {msg}", path.display());
        assert!(msg.contains(needle), "{msg}");
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert_eq!(msg.trim().lines().count(), 1, "one line: {msg}");
        assert_eq!(msg.matches(needle).count(), 1, "the cause said once: {msg}");
        assert!(!dir.path().join("out.rrd").exists());
    }
}

/// Bug caught: `--start` after `--end` panicked inside the reader (an inverted BTreeMap range).
#[test]
fn a_start_after_the_end_is_a_usage_error() {
    let out = bin()
        .arg("eval")
        .arg(demo())
        .args(["--start", "5", "--end", "2", "--backend", "mock"])
        .output()
        .unwrap();
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(msg.contains("--start resolves after --end"), "{msg}");
    assert!(!msg.contains("panicked"), "{msg}");
}

/// Bugs caught: a bad `--ort-lib` was reported as `model /nonexistent.so: ...` (as if it were a
/// model) with exit code 1; a missing library (the machine's, not the run's) exited 2 like a bad
/// argument, so a batch driver never tried the run on a node that has it.
#[test]
fn a_bad_ort_lib_is_an_environment_error_that_names_the_library() {
    let out = bin()
        .arg("eval")
        .arg(demo())
        .args([
            "--backend",
            "onnxruntime",
            "--ort-lib",
            "/nonexistent/libonnxruntime.so",
        ])
        .output()
        .unwrap();
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{msg}");
    assert!(
        msg.contains(
            "--ort-lib: cannot load the ONNX Runtime library /nonexistent/libonnxruntime.so"
        ),
        "{msg}"
    );
    assert!(!msg.contains("model /nonexistent"), "{msg}");
    assert_eq!(msg.trim().lines().count(), 1, "{msg}");
}

fn assert_no_file(path: &Path) {
    let dir = path.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.ends_with(".mcap"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
