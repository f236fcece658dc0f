//! Where a recording goes (an `.rrd` written atomically, a spawned viewer, a running one) and the
//! open stream to it: opened with its blueprint, flushed, closed and renamed into place.

use std::net::{TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;

use crate::sdk::log::ChunkBatcherConfig;
use crate::sdk::{RecordingStream, RecordingStreamBuilder};

use super::blueprint::Layout;
use super::rerun_err;
use crate::error::{Error, Result};
use esd_core::atomic::AtomicFile;

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Destination {
    /// An `.rrd` file (written to a temporary file, renamed when complete).
    File(PathBuf),
    /// A viewer started for this run (`rerun` on the PATH, e.g. from `pip install rerun-sdk`).
    Spawn,
    /// A running viewer or server (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
}

/// How a file's rows are batched into chunks. The SDK's default flushes every 200 ms: a chunk of a
/// few rows per entity, each chunk with its own ~2 KB Arrow schema, which was more than a frame's
/// own data once the overlays became PNGs. A file needs no latency: chunks are cut at 2 MiB or
/// when the replay waits for the writer (every 128 frames).
const FILE_BATCHER: ChunkBatcherConfig = ChunkBatcherConfig {
    flush_tick: Duration::from_secs(60),
    ..ChunkBatcherConfig::DEFAULT
};

/// How long a running viewer may take to answer before the replay gives up on it: when it is
/// first reached, and at every flush (every 128 frames, and at the end). The SDK's own flush waits
/// for ever on a viewer that is not there.
pub const VIEWER_TIMEOUT: Duration = Duration::from_secs(5);

/// One open recording stream (and the file it becomes).
pub(super) struct Stream {
    pub rec: RecordingStream,
    file: Option<AtomicFile>,
    /// The viewer's URL when the stream goes to a running viewer (flushes then time out).
    viewer: Option<String>,
    /// The layout, until the first frame says the size its image views are framed to.
    layout: Option<Layout>,
    /// Whether it says when it was written (`Stream::open`).
    dated: bool,
}

impl Stream {
    /// Opens the stream named `name`, with the time it was written when `dated`; its `layout` is
    /// sent now, or, when it frames views to the frame, at
    /// the first [`Stream::frame_size`] (or at the end, unframed, if no frame came).
    pub fn open(
        application_id: &'static str,
        name: &str,
        recording_id: Option<String>,
        dated: bool,
        layout: Layout,
        destination: &Destination,
    ) -> Result<Stream> {
        // (the recording's info is sent below: the SDK sends none for a stream given an id)
        let mut builder = RecordingStreamBuilder::new(application_id).send_properties(false);
        if let Some(id) = recording_id {
            builder = builder.recording_id(id);
        }
        let (rec, file) = match destination {
            Destination::File(path) => {
                let file = AtomicFile::create(path)?;
                let rec = builder
                    .batcher_config(FILE_BATCHER)
                    .save(file.temp_path())
                    .map_err(rerun_err)?;
                (rec, Some(file))
            }
            Destination::Spawn => (builder.spawn().map_err(rerun_err)?, None),
            Destination::Connect(url) => {
                reach_viewer(url)?;
                (
                    builder.connect_grpc_opts(url.as_str()).map_err(rerun_err)?,
                    None,
                )
            }
        };
        // Its name, and when it was written (not the procedure's time: its start time, and the
        // SDK's `log_time` timeline on every row) unless `dated` is false: a de-identified replay
        // holds no date.
        rec.send_recording_name(name).map_err(rerun_err)?;
        if dated {
            rec.send_recording_start_time(crate::sdk::components::Timestamp::now())
                .map_err(rerun_err)?;
        } else {
            rec.set_log_time_enabled(false);
        }
        let viewer = match destination {
            Destination::Connect(url) => Some(url.clone()),
            _ => None,
        };
        let mut stream = Stream {
            rec,
            file,
            viewer,
            layout: Some(layout),
            dated,
        };
        if !stream.layout.as_ref().is_some_and(Layout::has_framed_views) {
            stream.send_layout(None)?;
        }
        Ok(stream)
    }

    /// A frame of `[width, height]` pixels is logged: the layout, if not sent yet, goes with its
    /// image views framed to it.
    pub fn frame_size(&mut self, frame_px: [u32; 2]) -> Result<()> {
        if frame_px[0] == 0 || frame_px[1] == 0 {
            return Ok(());
        }
        self.send_layout(Some(frame_px))
    }

    fn send_layout(&mut self, frame_px: Option<[u32; 2]>) -> Result<()> {
        match self.layout.take() {
            Some(layout) => layout.send(&self.rec, frame_px, self.dated),
            None => Ok(()),
        }
    }

    /// Waits until everything logged so far is written (a file) or received (a viewer: within
    /// [`VIEWER_TIMEOUT`], else the viewer went away and the run ends with that error).
    pub fn flush(&self) -> Result<()> {
        match &self.viewer {
            None => self.rec.flush_blocking().map_err(rerun_err),
            Some(url) => self
                .rec
                .flush_with_timeout(VIEWER_TIMEOUT)
                .map_err(|e| viewer_gone(url, e)),
        }
    }

    /// Flushes, closes and (for a file) renames into place; the file written, if any.
    pub fn finish(mut self) -> Result<Option<PathBuf>> {
        self.send_layout(None)?;
        self.flush()?;
        drop(self.rec);
        match self.file {
            Some(f) => Ok(Some(f.persist()?)),
            None => Ok(None),
        }
    }
}

fn viewer_gone(url: &str, why: impl std::fmt::Display) -> Error {
    Error::Viewer(format!(
        "--connect {url}: the viewer did not take the recording within {} s ({why}); start a \
         viewer there (`rerun`) or use --spawn",
        VIEWER_TIMEOUT.as_secs()
    ))
}

/// Fails within [`VIEWER_TIMEOUT`] unless something listens at `url`'s host and port
/// (`rerun+http://HOST:PORT/proxy`), tried every 100 ms (a server started a moment ago, as
/// `--serve-web`'s, may not listen yet): the SDK would otherwise queue the whole run for a viewer
/// that is not there. (The caller names the URL.)
fn reach_viewer(url: &str) -> Result<()> {
    let rest = url.split_once("://").map_or(url, |(_, rest)| rest);
    let authority = rest.split('/').next().unwrap_or_default();
    let addr = if authority.contains(':') {
        authority.to_owned()
    } else {
        format!("{authority}:9876")
    };
    let unreachable = |why: String| {
        Error::Viewer(format!(
            "no viewer listens at {addr} ({why}); start one there (`rerun`) or use --spawn"
        ))
    };
    let addrs: Vec<_> = addr
        .to_socket_addrs()
        .map_err(|e| unreachable(e.to_string()))?
        .collect();
    let started = std::time::Instant::now();
    loop {
        let mut last = None;
        for a in &addrs {
            match TcpStream::connect_timeout(a, VIEWER_TIMEOUT) {
                Ok(_) => return Ok(()),
                Err(e) => last = Some(e),
            }
        }
        if started.elapsed() >= VIEWER_TIMEOUT {
            return Err(unreachable(
                last.map_or_else(|| "no address".to_owned(), |e| e.to_string()),
            ));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
