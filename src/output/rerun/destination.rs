//! Where a recording goes (an `.rrd` written atomically, a spawned viewer, a running one) and the
//! open stream to it: opened with its blueprint, flushed, closed and renamed into place.

use std::path::PathBuf;
use std::time::Duration;

use rerun::blueprint::Blueprint;
use rerun::log::ChunkBatcherConfig;
use rerun::{RecordingStream, RecordingStreamBuilder};

use super::rerun_err;
use crate::error::Result;
use crate::output::atomic::AtomicFile;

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

/// One open recording stream (and the file it becomes).
pub(super) struct Stream {
    pub rec: RecordingStream,
    file: Option<AtomicFile>,
}

impl Stream {
    pub fn open(
        application_id: &'static str,
        name: &str,
        blueprint: Blueprint,
        destination: &Destination,
    ) -> Result<Stream> {
        let builder = RecordingStreamBuilder::new(application_id)
            .recording_name(name.to_owned())
            .with_blueprint(blueprint);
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
            Destination::Connect(url) => (
                builder.connect_grpc_opts(url.as_str()).map_err(rerun_err)?,
                None,
            ),
        };
        Ok(Stream { rec, file })
    }

    /// Flushes, closes and (for a file) renames into place; the file written, if any.
    pub fn finish(self) -> Result<Option<PathBuf>> {
        self.rec.flush_blocking().map_err(rerun_err)?;
        drop(self.rec);
        match self.file {
            Some(f) => f.persist().map(Some),
            None => Ok(None),
        }
    }
}
