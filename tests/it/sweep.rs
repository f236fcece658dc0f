//! The option sweep (issue #16): every option and positional of every command, read from clap's
//! own definition (`esd-replay options-json`), gets hostile values chosen by its kind (numbers:
//! 0, -1, NaN, inf, huge, empty; paths: missing, a folder, not MCAP, empty, truncated, unwritable;
//! models: a folder missing a file, a card that disagrees with its graph; swapped ranges; a closed
//! loopback port), each on a tiny recording with a timeout. A refusal must exit 1 or 2 (never a
//! panic's 101 or a signal), name the option or file on stderr and leave no file behind; the
//! valid edge values listed in `works` must simply work. Bugs caught: any option that panics,
//! passes nonsense with exit 0, writes a partial output, or says an error without naming what
//! is wrong; and an option not swept with every hostile value of its kind (counted from the
//! cases that ran, not from those planned: a case skipped, such as the read-only folder where
//! the suite runs as root, as CI does, fails the sweep).

use std::collections::BTreeSet;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use serde::Deserialize;

/// A case taking longer than this is a failure (a hang, an unbounded value).
const CASE_TIMEOUT: Duration = Duration::from_secs(20);
/// `--connect` to a closed port is refused after one connection attempt (at most
/// `esd_rerun::VIEWER_TIMEOUT`, 5 s); a guard against the hang it was, with room for a loaded machine.
const CLOSED_PORT_TIMEOUT: Duration = Duration::from_secs(30);
const CLOSED_PORT: &str = "rerun+http://127.0.0.1:1/proxy";
/// What `serve` and `replay --serve-web` say once everything is served.
const SERVING: &str = "serving until Ctrl-C";
/// Cases run in parallel, each its own process.
const THREADS: usize = 4;

#[derive(Deserialize, Debug)]
struct CommandInfo {
    path: Vec<String>,
    args: Vec<ArgInfo>,
}

#[derive(Deserialize, Debug, Clone)]
struct ArgInfo {
    id: String,
    long: Option<String>,
    value_names: Vec<String>,
    takes_value: bool,
    value_hint: String,
    possible_values: Vec<String>,
    is_positional: bool,
}

impl ArgInfo {
    /// How stderr names this option.
    fn flag(&self) -> String {
        match &self.long {
            Some(l) => format!("--{l}"),
            // a positional's value name, as clap writes it: `<NAME>` when required, `[NAME]`
            // when another option can stand in for it
            None => self
                .value_names
                .first()
                .map_or(self.id.to_uppercase(), |v| v.clone()),
        }
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_esd-replay"))
}

/// The inputs every case shares (only read by the cases).
struct Fixtures {
    dir: tempfile::TempDir,
    /// Whether the read-only folder is one only in a mount namespace of its own.
    read_only_mount: bool,
}

impl Fixtures {
    fn path(&self, name: &str) -> String {
        self.dir.path().join(name).display().to_string()
    }

    fn new() -> Fixtures {
        let dir = tempfile::tempdir().unwrap();
        let mut fx = Fixtures {
            dir,
            read_only_mount: false,
        };
        let d = fx.dir.path();
        let ok = |cmd: &mut Command| {
            let out = cmd.output().unwrap();
            assert!(
                out.status.success(),
                "{cmd:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        ok(bin()
            .args([
                "synth",
                "--frames",
                "4",
                "--size",
                "64x48",
                "--annotate-every",
                "0.1",
            ])
            .arg("-o")
            .arg(d.join("rec.mcap")));
        ok(bin()
            .arg("eval")
            .arg(d.join("rec.mcap"))
            .args(["--backend", "mock", "--json"])
            .arg(d.join("report.json")));
        ok(bin()
            .arg("replay")
            .arg(d.join("rec.mcap"))
            .args(["--backend", "mock", "-o"])
            .arg(d.join("rec.rrd")));
        ok(bin()
            .arg("export")
            .arg(d.join("rec.mcap"))
            .arg("--out")
            .arg(d.join("etsm")));
        let bytes = std::fs::read(d.join("rec.mcap")).unwrap();
        std::fs::write(d.join("truncated.mcap"), &bytes[..bytes.len() / 2]).unwrap();
        std::fs::write(d.join("not_mcap.txt"), "this is not an MCAP file\n").unwrap();
        std::fs::write(d.join("empty.mcap"), "").unwrap();
        std::fs::create_dir(d.join("a_folder")).unwrap();
        // the checkout's models less one file
        let models = d.join("models_missing_one");
        std::fs::create_dir(&models).unwrap();
        for f in ["trajectory.json", "trajectory.onnx", "confidence.json"] {
            std::fs::copy(repo().join("models").join(f), models.join(f)).unwrap();
        }
        let ro = d.join("read_only");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::os::unix::fs::PermissionsExt::from_mode(0o555)).unwrap();
        fx.read_only_mount = read_only_mount(&ro);
        fx
    }

    /// A read-only folder: for this user, or (root writes anywhere) in the case's own mount
    /// namespace, where it is bound read-only.
    fn read_only(&self) -> String {
        self.dir.path().join("read_only").display().to_string()
    }
}

/// Whether `ro` (mode 0555) must be mounted read-only for the cases writing there: where this
/// user (root) writes into it anyway. Then `unshare -m` + `mount --bind -o ro` (util-linux) must
/// work: the case is never skipped.
fn read_only_mount(ro: &Path) -> bool {
    let probe = ro.join("probe");
    if std::fs::write(&probe, "").is_err() {
        return false;
    }
    std::fs::remove_file(&probe).unwrap();
    let out = Command::new("unshare")
        .args(["-m", "--", "sh", "-c", READ_ONLY_MOUNT])
        .arg(ro)
        .args(["sh", "-c", "! touch \"$0/probe\" 2>/dev/null"])
        .arg(ro)
        .output()
        .expect("unshare (util-linux) runs");
    assert!(
        out.status.success() && !probe.exists(),
        "{} is writable for this user (root?), and a read-only bind mount of it in a mount \
         namespace (unshare -m, mount --bind -o ro) does not work here: {}{}",
        ro.display(),
        String::from_utf8_lossy(&out.stderr),
        if probe.exists() {
            " (the probe was written)"
        } else {
            ""
        }
    );
    true
}

/// Run by `sh -c` in a new mount namespace (`unshare -m`, mounts private): binds `$0` onto
/// itself read-only, then runs the case (`$@`) in its place.
const READ_ONLY_MOUNT: &str = r#"mount --bind -o ro "$0" "$0" && exec "$@""#;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn onnx_fixture(name: &str) -> String {
    repo()
        .join("tests/fixtures/onnx")
        .join(name)
        .display()
        .to_string()
}

/// Each command's smallest valid invocation: (arg id, value); outputs are relative to the case's
/// own folder.
fn base(command: &str, fx: &Fixtures) -> Args {
    let rec = fx.path("rec.mcap");
    let v: Vec<(&str, String)> = match command {
        "replay" => vec![
            ("recordings", rec),
            ("output", "out.rrd".into()),
            ("backend", "mock".into()),
        ],
        "eval" => vec![("recordings", rec), ("backend", "mock".into())],
        "robustness" => vec![
            ("recordings", rec),
            ("backend", "mock".into()),
            ("corruptions", "fog".into()),
            ("severities", "1".into()),
        ],
        "synth" => vec![
            ("output", "out.mcap".into()),
            ("frames", "4".into()),
            ("size", "64x48".into()),
        ],
        "inspect" => vec![("recording", rec)],
        "gt" => vec![("recordings", rec), ("export", "gt".into())],
        "export" => vec![("recordings", rec), ("out", "mmseg".into())],
        "merge" => vec![("reports", fx.path("report.json"))],
        "import etsm" => vec![("dir", fx.path("etsm")), ("output", "out.mcap".into())],
        "clip" => vec![
            ("recording", rec),
            ("start", "0".into()),
            ("end", "0.3".into()),
            ("output", "out.mcap".into()),
        ],
        // (the ports: `run_case` gives every serving case its own)
        "serve" => vec![("recordings", fx.path("rec.rrd"))],
        other => panic!("a new command {other:?}: give it a base invocation in tests/it/sweep.rs"),
    };
    v.into_iter()
        .map(|(k, v)| (k.to_owned(), Some(v)))
        .collect()
}

/// Output paths (the rest of the path options are inputs); a new path option must be listed in
/// one of the two.
const OUTPUT_FILES: &[&str] = &["output", "json", "csv", "markdown", "rrd", "report"];
const OUTPUT_DIRS: &[&str] = &["export", "out", "dump_inputs"];
const INPUT_FILES: &[&str] = &[
    "recordings",
    "recording",
    "reports",
    "failures",
    "trajectory_model",
    "confidence_model",
    "compare_trajectory_model",
    "compare_confidence_model",
    "ort_lib",
    "mask",
];
const INPUT_DIRS: &[&str] = &["models", "dir", "compare_models", "catalog"];
/// The model options (a model is named by its card `NAME.json` beside `NAME.onnx`).
const MODEL_FILES: &[&str] = &[
    "trajectory_model",
    "confidence_model",
    "compare_trajectory_model",
    "compare_confidence_model",
];

/// Valid edge values: these must work (exit 0), per option id.
fn works(id: &str, value: &str) -> bool {
    matches!(
        (id, value),
        (
            "seed"
                | "fail_ade"
                | "fail_mae"
                | "tip_min_confidence"
                | "opacity"
                | "annotate_every"
                | "mock_delay_ms"
                | "worst"
                | "val_fraction"
                | "episode_gap"
                | "regression_ade"
                | "regression_mae"
                | "start"
                | "end"
                | "context"
                | "port",
            "0"
        ) | (
            "fail_ade"
                | "fail_mae"
                | "kappa"
                | "annotate_every"
                | "end"
                | "split"
                | "realtime"
                | "episode_gap"
                | "regression_ade"
                | "regression_mae"
                | "context"
                | "keyframe_every",
            "99999999999999999999"
        )
    )
}

/// (arg id, value) pairs: an invocation's arguments.
type Args = Vec<(String, Option<String>)>;
/// Adds a case: which hostile (or valid) value it is, the values it sets, what it expects, what
/// stderr must name.
type AddCase<'a> = dyn FnMut(&'static str, Vec<(&str, Option<String>)>, Expect, Vec<String>) + 'a;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    Refused,
    Works,
}

#[derive(Debug)]
struct Case {
    command: String,
    arg: ArgInfo,
    /// Which of its kind's values ([`values_of_kind`]) the case is.
    value: &'static str,
    /// The args with the swept one replaced (or added).
    args: Args,
    expect: Expect,
    /// stderr must contain one of these.
    names: Vec<String>,
    /// The read-only folder, where it must be mounted read-only for the case (root).
    read_only_mount: Option<String>,
}

/// The kinds of option, by what they take.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Flag,
    Choice,
    InputFile,
    InputDir,
    OutputFile,
    OutputDir,
    Value,
}

/// The value (a number, a name) of `Kind::Value` options: each a case of its own.
const VALUES: [&str; 9] = [
    "",
    "abc",
    "0",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e309",
    "99999999999999999999",
];

/// What every option of a kind must be swept with (names of the cases; `Kind::Value`: the
/// values themselves). The sweep fails for an option that did not run each of them.
fn values_of_kind(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::Flag => &["a value"],
        Kind::Choice => &["empty", "not a choice"],
        Kind::InputFile => &[
            "empty",
            "missing",
            "a folder",
            "not MCAP",
            "an empty file",
            "truncated",
        ],
        Kind::InputDir => &["empty", "missing", "a file", "an empty folder"],
        Kind::OutputFile => &[
            "empty",
            "in no folder",
            "under a file",
            "a folder",
            "in a read-only folder",
        ],
        Kind::OutputDir => &["empty", "a file", "under a file", "in a read-only folder"],
        Kind::Value => &VALUES,
    }
}

fn kind_of(command: &str, arg: &ArgInfo) -> Kind {
    let id = arg.id.as_str();
    if !arg.takes_value {
        Kind::Flag
    } else if !arg.possible_values.is_empty() {
        Kind::Choice
    } else if arg.value_hint != "AnyPath" {
        Kind::Value
    } else if INPUT_FILES.contains(&id) {
        Kind::InputFile
    } else if INPUT_DIRS.contains(&id) {
        Kind::InputDir
    } else if OUTPUT_FILES.contains(&id) {
        Kind::OutputFile
    } else if OUTPUT_DIRS.contains(&id) {
        Kind::OutputDir
    } else {
        panic!("path option {command} --{id}: list it as an input or output in tests/it/sweep.rs")
    }
}

/// The hostile values of one option (and the valid ones that must work).
fn cases_of(command: &str, arg: &ArgInfo, fx: &Fixtures) -> Vec<Case> {
    let mut base = base(command, fx);
    let id = arg.id.as_str();
    // what the option needs around it
    match id {
        "trajectory_model" | "confidence_model" | "models" if command != "clip" => {
            set(&mut base, "backend", "tract")
        }
        "compare_trajectory_model" | "compare_confidence_model" | "compare_models" => {
            set(&mut base, "backend", "tract")
        }
        "ort_lib" => base.retain(|(k, _)| k != "backend"),
        "connect" | "spawn" | "serve_web" => base.retain(|(k, _)| k != "output"),
        "catalog" => base.retain(|(k, _)| k != "recordings"),
        // a mask and blanked frames are part of a de-identified clip
        "mask" | "blank" => base.push(("deidentify".into(), None)),
        // the web viewer's options set up --serve-web
        "port" | "grpc_port" | "bind" | "memory_limit" if command == "replay" => {
            base.retain(|(k, _)| k != "output");
            base.push(("serve_web".into(), None));
        }
        _ => {}
    }
    let read_only = fx.read_only();
    let mut out = Vec::new();
    let mut add = |value: &'static str,
                   values: Vec<(&str, Option<String>)>,
                   expect: Expect,
                   names: Vec<String>| {
        let mut args = base.clone();
        for (k, v) in values {
            args.retain(|(key, _)| key != k);
            args.push((k.to_owned(), v));
        }
        let writes_read_only = args
            .iter()
            .any(|(_, v)| v.as_deref().is_some_and(|v| v.starts_with(&read_only)));
        out.push(Case {
            command: command.to_owned(),
            arg: arg.clone(),
            value,
            args,
            expect,
            names,
            read_only_mount: (fx.read_only_mount && writes_read_only).then(|| read_only.clone()),
        });
    };
    let name_opt = vec![arg.flag()];
    let refuse_path = |add: &mut AddCase, what: &'static str, value: String| {
        let path = Path::new(&value);
        let mut names = vec![
            path.file_name()
                .map_or_else(|| value.clone(), |n| n.to_string_lossy().into_owned()),
        ];
        // a model is named by its card (NAME.json beside NAME.onnx) or its graph
        if MODEL_FILES.contains(&id) {
            names.push(path.with_extension("json").display().to_string());
        }
        // inspect describes a damaged file (its problems), it does not refuse it
        let expect = if command == "inspect" && value.ends_with("truncated.mcap") {
            Expect::Works
        } else {
            Expect::Refused
        };
        add(what, vec![(id, Some(value))], expect, names);
    };
    let kind = kind_of(command, arg);
    let empty_path = |add: &mut AddCase| {
        add("empty", vec![(id, Some(String::new()))], Expect::Refused, {
            let mut n = name_opt.clone();
            n.push("empty".into());
            n
        })
    };
    match kind {
        Kind::Flag => {
            add(
                "a value",
                vec![(id, Some("nonsense".into()))],
                Expect::Refused,
                name_opt.clone(),
            );
            // --spawn alone would start a viewer: only its refusal is swept
            if id != "spawn" {
                add("set", vec![(id, None)], Expect::Works, vec![]);
            }
        }
        Kind::Choice => {
            for (what, v) in [("empty", ""), ("not a choice", "nope")] {
                add(
                    what,
                    vec![(id, Some(v.into()))],
                    Expect::Refused,
                    name_opt.clone(),
                );
            }
        }
        Kind::InputFile => {
            empty_path(&mut add);
            refuse_path(&mut add, "missing", "missing.mcap".into());
            for (what, v) in [
                ("a folder", "a_folder"),
                ("not MCAP", "not_mcap.txt"),
                ("an empty file", "empty.mcap"),
                ("truncated", "truncated.mcap"),
            ] {
                refuse_path(&mut add, what, fx.path(v));
            }
            if MODEL_FILES.contains(&id) {
                refuse_path(
                    &mut add,
                    "a truncated graph",
                    onnx_fixture("truncated.onnx"),
                );
                // a 56 x 56 card beside a 28 x 28 graph; a confidence card as the trajectory
                refuse_path(
                    &mut add,
                    "a card not its graph's",
                    onnx_fixture("mismatch.onnx"),
                );
            }
        }
        Kind::InputDir => {
            empty_path(&mut add);
            refuse_path(&mut add, "missing", "missing_folder".into());
            refuse_path(&mut add, "a file", fx.path("not_mcap.txt"));
            refuse_path(&mut add, "an empty folder", fx.path("a_folder"));
            // (clip reads only the trajectory card, which that folder has)
            if id == "models" && command != "clip" {
                refuse_path(&mut add, "a file missing", fx.path("models_missing_one"));
            }
        }
        Kind::OutputFile => {
            empty_path(&mut add);
            refuse_path(&mut add, "in no folder", "no_such_folder/out.x".into());
            refuse_path(
                &mut add,
                "under a file",
                format!("{}/out.x", fx.path("not_mcap.txt")),
            );
            refuse_path(&mut add, "a folder", fx.path("a_folder"));
            refuse_path(
                &mut add,
                "in a read-only folder",
                format!("{read_only}/out.x"),
            );
        }
        Kind::OutputDir => {
            empty_path(&mut add);
            refuse_path(&mut add, "a file", fx.path("not_mcap.txt"));
            refuse_path(
                &mut add,
                "under a file",
                format!("{}/sub", fx.path("not_mcap.txt")),
            );
            refuse_path(
                &mut add,
                "in a read-only folder",
                format!("{read_only}/sub"),
            );
        }
        Kind::Value => {
            for v in VALUES {
                let expect = if works(id, v) {
                    Expect::Works
                } else {
                    Expect::Refused
                };
                add(v, vec![(id, Some(v.into()))], expect, name_opt.clone());
            }
            match id {
                // swapped and out-of-span ranges
                "start" => add(
                    "swapped",
                    vec![("start", Some("0.3".into())), ("end", Some("0.1".into()))],
                    Expect::Refused,
                    vec!["--start".into()],
                ),
                // past the recording's end: up to its end
                "end" => add(
                    "past the end",
                    vec![("end", Some("1000".into()))],
                    Expect::Works,
                    vec![],
                ),
                "topics" => {
                    for (what, v) in [
                        ("no such topic", "image=/nope"),
                        ("no such role", "nope=/x"),
                        ("no topic", "image"),
                    ] {
                        add(
                            what,
                            vec![(id, Some(v.into()))],
                            Expect::Refused,
                            name_opt.clone(),
                        );
                    }
                }
                // Nothing listens on a closed port of loopback: refused at once, naming the URL
                // (it ran for minutes, the SDK's flush waiting for ever; CLOSED_PORT_TIMEOUT
                // guards it).
                "connect" => add(
                    "a closed port",
                    vec![(id, Some(CLOSED_PORT.into()))],
                    Expect::Refused,
                    vec![CLOSED_PORT.into()],
                ),
                _ => {}
            }
        }
    }
    out
}

fn set(args: &mut Args, k: &str, v: &str) {
    args.retain(|(key, _)| key != k);
    args.push((k.to_owned(), Some(v.to_owned())));
}

/// Every file under `dir`, relative.
fn listing(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}

/// Runs one case in its own folder; `Err` says what went wrong.
fn run_case(case: &Case, infos: &[ArgInfo]) -> Result<(), String> {
    let work = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let mut cmd = match &case.read_only_mount {
        // (unshare and sh exec the binary: the child is the binary itself)
        Some(ro) => {
            let mut c = Command::new("unshare");
            c.args(["-m", "--", "sh", "-c", READ_ONLY_MOUNT])
                .arg(ro)
                .arg(env!("CARGO_BIN_EXE_esd-replay"));
            c
        }
        None => bin(),
    };
    cmd.current_dir(work.path());
    // `serve --catalog` runs the `rerun` program of the test environment's rerun-sdk
    cmd.env("RERUN", crate::common::rerun_program());
    cmd.args(case.command.split(' '));
    let mut argv: Vec<OsString> = Vec::new();
    for (k, v) in &case.args {
        let info = infos
            .iter()
            .find(|a| &a.id == k)
            .unwrap_or_else(|| panic!("{}: no argument {k}", case.command));
        match (info.is_positional, &info.long, v) {
            (true, _, Some(v)) => argv.push(v.into()),
            (false, Some(l), Some(v)) => argv.push(format!("--{l}={v}").into()),
            (false, Some(l), None) => argv.push(format!("--{l}").into()),
            _ => panic!("{k}: cannot render"),
        }
    }
    // A web viewer serves until stopped: each case its own ports; it works when it serves.
    let serving = case.command == "serve" || case.args.iter().any(|(k, _)| k == "serve_web");
    if serving {
        if !case.args.iter().any(|(k, _)| k == "port") {
            argv.push("--port=0".into());
        }
        if !case.args.iter().any(|(k, _)| k == "grpc_port") {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .unwrap()
                .local_addr()
                .unwrap()
                .port();
            argv.push(format!("--grpc-port={port}").into());
        }
    }
    cmd.args(&argv);
    let before = listing(work.path());
    let stderr_path = logs.path().join("stderr");
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(logs.path().join("stdout")).unwrap())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let timeout = if case
        .args
        .iter()
        .any(|(_, v)| v.as_deref() == Some(CLOSED_PORT))
    {
        CLOSED_PORT_TIMEOUT
    } else {
        CASE_TIMEOUT
    };
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if serving
            && std::fs::read_to_string(&stderr_path)
                .unwrap_or_default()
                .contains(SERVING)
        {
            let _ = child.kill();
            let _ = child.wait();
            return match case.expect {
                Expect::Works => Ok(()),
                Expect::Refused => Err(format!("served a hostile value: {argv:?}")),
            };
        }
        if started.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("timed out after {timeout:?}: {argv:?}"));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    if case.command == "merge" && case.arg.id == "reports" {
        // merge lists a report it cannot read among the dataset's failures (stdout) and says
        // "failed (listed above)" on stderr
        stderr += &std::fs::read_to_string(logs.path().join("stdout")).unwrap_or_default();
    }
    let said = format!("{argv:?}\n  status {status}\n  stderr: {}", stderr.trim());
    match case.expect {
        Expect::Works => {
            if !status.success() {
                return Err(format!("a valid value was refused: {said}"));
            }
        }
        Expect::Refused => {
            // 1 bad data, 2 bad arguments, 3 the environment (a library or viewer not there)
            if !matches!(status.code(), Some(1..=3)) {
                return Err(format!("expected exit 1, 2 or 3: {said}"));
            }
            if stderr.trim().is_empty() {
                return Err(format!("no message: {said}"));
            }
            if !case.names.iter().any(|n| stderr.contains(n.as_str())) {
                return Err(format!(
                    "the message names none of {:?}: {said}",
                    case.names
                ));
            }
            let after = listing(work.path());
            let new: Vec<_> = after.difference(&before).collect();
            if !new.is_empty() {
                return Err(format!("left {new:?} behind: {said}"));
            }
        }
    }
    Ok(())
}

#[test]
fn every_option_of_every_command_refuses_hostile_values_clearly() {
    let out = bin().arg("options-json").output().unwrap();
    assert!(out.status.success());
    let commands: Vec<CommandInfo> = serde_json::from_slice(&out.stdout).unwrap();
    let fx = Fixtures::new();
    let before = listing(fx.dir.path());

    let mut cases = Vec::new();
    let mut listed = 0;
    let mut infos = std::collections::BTreeMap::new();
    for c in &commands {
        let name = c.path.join(" ");
        for arg in &c.args {
            listed += 1;
            cases.extend(cases_of(&name, arg, &fx));
        }
        infos.insert(name, c.args.clone());
    }

    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    // (command, option, value) of every case run
    let ran = Mutex::new(BTreeSet::new());
    std::thread::scope(|s| {
        for _ in 0..THREADS {
            s.spawn(|| {
                while let Some(case) = cases.get(next.fetch_add(1, Ordering::SeqCst)) {
                    if let Err(e) = run_case(case, &infos[&case.command]) {
                        failures.lock().unwrap().push(format!(
                            "{} {}: {e}",
                            case.command,
                            case.arg.flag()
                        ));
                    }
                    ran.lock().unwrap().insert((
                        case.command.clone(),
                        case.arg.id.clone(),
                        case.value,
                    ));
                }
            });
        }
    });
    let ran = ran.into_inner().unwrap();
    // Every option of every command, swept with every value of its kind (from the cases run).
    let mut unswept = Vec::new();
    for c in &commands {
        let name = c.path.join(" ");
        for arg in &c.args {
            let missing: Vec<&str> = values_of_kind(kind_of(&name, arg))
                .iter()
                .copied()
                .filter(|v| !ran.contains(&(name.clone(), arg.id.clone(), *v)))
                .collect();
            if !missing.is_empty() {
                unswept.push(format!("{name} {}: not swept with {missing:?}", arg.flag()));
            }
        }
    }
    let in_mount = cases.iter().filter(|c| c.read_only_mount.is_some()).count();
    println!(
        "swept {} of {listed} options of {} commands with {} cases ({in_mount} with the \
         read-only folder mounted read-only)",
        listed - unswept.len(),
        commands.len(),
        cases.len(),
    );
    assert!(
        unswept.is_empty(),
        "{} of {listed} options not swept with every value of their kind:\n{}",
        unswept.len(),
        unswept.join("\n")
    );
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    assert_eq!(
        listing(fx.dir.path()),
        before,
        "the shared inputs are untouched"
    );
}
