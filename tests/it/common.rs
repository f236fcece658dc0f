//! Helpers shared by the integration tests: the binary, temporary folders, the Python tooling.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use esd_recording::codec::Unsupported;
use esd_recording::messages::{ImagePayload, Message};
use esd_recording::source::{McapFile, ReadOptions, SchemaRegistry, Source};

/// `data`'s SHA-256 as lowercase hex (sha2, beside the tool's own digests).
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A running `serve` (the viewer, or `--catalog`); stopped with Ctrl-C when dropped, as a user
/// stops it (a kill would leave the data server `--catalog` started behind).
pub struct Server {
    pub child: std::process::Child,
    /// The URL it printed (stdout's one line).
    pub url: String,
    /// What it said on stderr up to the line holding the marker.
    pub stderr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGINT) };
        for _ in 0..200 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `cmd` (a `serve`) and reads the URL it prints once it serves, and its stderr up to the
/// line with `marker` (where it listens).
pub fn serve_until(cmd: &mut Command, marker: &str) -> Server {
    use std::io::{BufRead, BufReader, Read};
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut url = String::new();
    stdout.read_line(&mut url).unwrap();
    let mut stderr = String::new();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    while !stderr.contains(marker) {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 {
            break;
        }
        stderr.push_str(&line);
    }
    assert!(
        url.starts_with("http://"),
        "no URL from serve: {url:?}\n{stderr}"
    );
    // keep reading what it says (a closed pipe would fail its next line)
    std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = err.read_to_string(&mut rest);
        let _ = stdout.read_to_string(&mut rest);
    });
    Server {
        child,
        url: url.trim().to_owned(),
        stderr,
    }
}

/// Whether Debian's Chromium is there for a browser test (`/usr/bin/chromium`); without it the
/// test says it skips `what`, and fails where `ESD_REPLAY_REQUIRE_BROWSER=1` (.ci/run).
pub fn chromium_available(what: &str) -> bool {
    if Path::new("/usr/bin/chromium").exists() {
        return true;
    }
    assert!(
        !std::env::var("ESD_REPLAY_REQUIRE_BROWSER").is_ok_and(|v| v == "1"),
        "ESD_REPLAY_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing (apt-get install chromium)"
    );
    eprintln!("{what} skipped: no /usr/bin/chromium (apt-get install chromium to run it)");
    false
}

/// Where a browser test keeps its screenshots: `ESD_REPLAY_BROWSER_SHOTS=DIR`'s `DIR/SUB` when
/// set (to look at them after the run), else `tmp/shots`.
pub fn browser_shots(tmp: &Path, sub: &str) -> PathBuf {
    std::env::var_os("ESD_REPLAY_BROWSER_SHOTS")
        .map_or_else(|| tmp.join("shots"), |d| PathBuf::from(d).join(sub))
}

/// The `rerun` program of the test environment's rerun-sdk (what `serve --catalog` runs).
pub fn rerun_program() -> PathBuf {
    python().with_file_name("rerun")
}

/// A port nobody listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The binary, with the test environment set up first: `--backend auto` then finds the pinned
/// ONNX Runtime wheel in `.venv` on a fresh machine too, as it will in CI.
pub fn bin() -> Command {
    python();
    Command::new(env!("CARGO_BIN_EXE_esd-replay"))
}

pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("the binary runs");
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Writes a small synthetic recording.
pub fn synth(path: &Path, extra: &[&str]) {
    run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(path)
            .args(["--frames", "12", "--size", "160x128", "--seed", "3"])
            .args(extra),
    );
}

/// Every decodable message of a file with its topic and log time, via the library.
pub fn decode_all(path: &Path) -> Vec<(String, u64, Message)> {
    let file = McapFile::open(path).expect("opens");
    let mut registry = SchemaRegistry::default();
    let mut out = Vec::new();
    let mut source = Source::new(&file, ReadOptions::default());
    for msg in source.by_ref() {
        match registry.decoder(&msg.channel) {
            Ok(d) => out.push((
                msg.channel.topic.clone(),
                msg.log_time_ns,
                d.decode(&msg.data).expect("decodes"),
            )),
            Err(Unsupported::UnknownSchema) => {}
            Err(Unsupported::Invalid(why)) => panic!("{}: {why}", msg.channel.topic),
        }
    }
    assert!(source.problems().is_empty(), "{:?}", source.problems());
    out
}

/// The video samples of a file (any video channel), in order: log time and bytes.
pub fn video_samples(path: &Path) -> Vec<(u64, Vec<u8>)> {
    decode_all(path)
        .into_iter()
        .filter_map(|(_, t, m)| match m {
            Message::Image(img) => match img.payload {
                ImagePayload::Video { data, .. } => Some((t, data)),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

/// A JSON file written by the binary (a report, a dataset, a table).
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The Python interpreter of the interop tests' environment (official MCAP/Rerun tooling),
/// created by `tests/python/setup.sh` on first use; `ESD_REPLAY_PYTHON` overrides it.
pub fn python() -> PathBuf {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            if let Ok(p) = std::env::var("ESD_REPLAY_PYTHON") {
                return PathBuf::from(p);
            }
            let root = repo_root();
            let status = Command::new("bash")
                .arg(root.join("tests/python/setup.sh"))
                .status()
                .expect("bash runs");
            assert!(status.success(), "tests/python/setup.sh failed");
            root.join(".venv/bin/python")
        })
        .clone()
}

/// Runs a script of `tests/python/` with the interop environment; returns its stdout.
/// What a recording holds on `timeline`, read by the official rerun-sdk (`rrd_contents.py`): rows
/// per entity and archetype, image sizes, transform scales, TextLog levels, blueprint views;
/// `pixels`: the entities whose decoded images' mean and spread to report.
pub fn rrd_contents_on(rrd: &Path, timeline: &str, pixels: &[&str]) -> serde_json::Value {
    let mut args: Vec<&std::ffi::OsStr> =
        vec![rrd.as_os_str(), "--timeline".as_ref(), timeline.as_ref()];
    for p in pixels {
        args.extend(["--pixels".as_ref(), std::ffi::OsStr::new(p)]);
    }
    serde_json::from_str(&python_script("rrd_contents.py", &args))
        .expect("rrd_contents prints JSON")
}

/// [`rrd_contents_on`] the frame timeline.
pub fn rrd_contents(rrd: &Path, pixels: &[&str]) -> serde_json::Value {
    rrd_contents_on(rrd, "frame", pixels)
}

/// The timeline values of an entity's rows of one archetype in `rrd_contents` (empty when it has
/// none).
pub fn rrd_rows(contents: &serde_json::Value, entity: &str, archetype: &str) -> Vec<u64> {
    contents["rows"][entity][archetype]
        .as_array()
        .map_or_else(Vec::new, |a| {
            a.iter().map(|v| v.as_u64().unwrap()).collect()
        })
}

pub fn python_script(script: &str, args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(python())
        .arg(repo_root().join("tests/python").join(script))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// One message for `write_mcap`: topic, the kind and encoding its channel is declared with,
/// log time, and the payload (valid or not).
pub struct RawOut {
    pub topic: &'static str,
    pub kind: esd_recording::codec::MessageKind,
    pub encoding: esd_recording::profile::WireEncoding,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

impl RawOut {
    /// A well-formed message, encoded as the recording encoding writes it.
    pub fn valid(
        topic: &'static str,
        encoding: esd_recording::profile::WireEncoding,
        log_time_ns: u64,
        message: &Message,
    ) -> RawOut {
        RawOut {
            topic,
            kind: esd_recording::codec::MessageKind::of(message),
            encoding,
            log_time_ns,
            data: esd_recording::codec::encode(message, encoding).expect("encodes"),
        }
    }
}

/// Writes messages as given (in this order) with the official Rust `mcap` writer; `None` as
/// compression writes unchunked records.
pub fn write_mcap(
    path: &Path,
    compression: Option<Option<mcap::Compression>>,
    messages: &[RawOut],
) {
    use std::collections::BTreeMap;
    let mut w = mcap::WriteOptions::new()
        .use_chunks(compression.is_some())
        .compression(compression.flatten())
        .chunk_size(Some(64 * 1024))
        .create(std::io::BufWriter::new(
            std::fs::File::create(path).unwrap(),
        ))
        .unwrap();
    let mut channels = BTreeMap::new();
    for (i, m) in messages.iter().enumerate() {
        let key = (m.topic, format!("{:?}{:?}", m.kind, m.encoding));
        let id = *channels.entry(key).or_insert_with(|| {
            let spec = esd_recording::codec::channel_spec(m.kind, m.encoding).unwrap();
            let schema = w
                .add_schema(
                    spec.schema_name,
                    spec.schema_encoding.as_ref(),
                    &spec.schema_data,
                )
                .unwrap();
            w.add_channel(
                schema,
                m.topic,
                spec.message_encoding.as_ref(),
                &BTreeMap::new(),
            )
            .unwrap()
        });
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: i as u32,
                log_time: m.log_time_ns,
                publish_time: m.log_time_ns,
            },
            &m.data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// The demo recording's path.
pub fn demo() -> PathBuf {
    repo_root().join("recordings/demo.mcap")
}

/// The metrics of every frame of a report (frame, log time, trajectory, confidence and tip
/// metrics), comparable between runs.
pub fn metrics_of(report: &serde_json::Value) -> Vec<serde_json::Value> {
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
