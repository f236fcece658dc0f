//! The library's one error type.

use std::path::PathBuf;

/// Every failure the library reports, with the data a user needs to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// (The cause is part of the message, not a separate source: one line, said once.)
    #[error("{}: {cause}", .path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: {why}", .path.display())]
    NotMcap { path: PathBuf, why: NotMcap },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A run that can yield no frame: no channel plays the image role, or the selection holds
    /// no image. Never an empty recording that says nothing.
    #[error(
        "{reason}; channels seen: {}; roles missed: {}",
        list_or_none(.channels_seen),
        list_or_none(.roles_missed)
    )]
    NoFrames {
        reason: String,
        channels_seen: Vec<String>,
        roles_missed: Vec<String>,
    },
    #[error("encoding {what}: {message}")]
    Encode { what: String, message: String },
    #[error("encoding a message on {topic}: {source}")]
    EncodeMessage {
        topic: String,
        #[source]
        source: crate::recording::codec::EncodeError,
    },
    #[error("image: {0}")]
    Image(#[from] image::ImageError),
    #[error("image: {0}")]
    Pixel(#[from] crate::recording::messages::PixelError),
    #[error(transparent)]
    Corrupt(#[from] crate::corrupt::CorruptError),
    #[error("model {}: {problem}", .path.display())]
    Model {
        path: PathBuf,
        problem: crate::model::ModelError,
    },
    /// `--backend onnxruntime` without a usable library (the problem names the path tried).
    /// No usable ONNX Runtime where one was asked for (`option`: `--ort-lib` or `--backend
    /// onnxruntime`); the problem names the library tried.
    #[error("{option}: {problem}")]
    OnnxRuntime {
        option: &'static str,
        problem: crate::model::ModelError,
    },
    #[error("report {}: {message}", .path.display())]
    Report { path: PathBuf, message: String },
    #[error("Rerun: {0}")]
    Rerun(String),
    #[error(
        "{}: model B's trajectory model takes frames every {b_interval_s} s, model A's every {a_interval_s} s; an A/B comparison needs the same frame interval",
        .card.display()
    )]
    CompareContext {
        card: PathBuf,
        a_interval_s: f64,
        b_interval_s: f64,
    },
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause: source,
        }
    }

    pub fn model(path: impl Into<PathBuf>, problem: crate::model::ModelError) -> Self {
        Error::Model {
            path: path.into(),
            problem,
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }
}

/// Why a path given as a recording is none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NotMcap {
    #[error("is a directory, not an MCAP file")]
    Directory,
    #[error("is empty, not an MCAP file")]
    Empty,
    #[error("is not an MCAP file (it does not start with the MCAP magic bytes)")]
    NoMagic,
}

fn list_or_none(items: &[String]) -> String {
    if items.is_empty() {
        "none".into()
    } else {
        items.join(", ")
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
