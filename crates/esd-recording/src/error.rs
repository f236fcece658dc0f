//! The recording crate's error: files that are not recordings, MCAP failures, recordings with no
//! frame, messages that cannot be encoded.

use std::path::PathBuf;

use esd_core::ExitClass;

/// Every failure of the recording crate, with the data a user needs to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Core(#[from] esd_core::Error),
    #[error("{}: {why}", .path.display())]
    NotMcap { path: PathBuf, why: NotMcap },
    /// A recording that cannot be opened (missing, unreadable): the input's problem, not the
    /// environment's (the cause is part of the message).
    #[error("{}: {cause}", .path.display())]
    Input {
        path: PathBuf,
        cause: std::io::Error,
    },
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
    #[error("encoding a message on {topic}: {source}")]
    EncodeMessage {
        topic: String,
        #[source]
        source: crate::codec::EncodeError,
    },
    #[error("image: {0}")]
    Pixel(#[from] crate::messages::PixelError),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Core(esd_core::Error::io(path, source))
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::invalid(message))
    }

    pub fn encode(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::Encode {
            what: what.into(),
            message: message.into(),
        })
    }

    pub fn exit_class(&self) -> ExitClass {
        match self {
            Error::Core(e) => e.exit_class(),
            Error::NotMcap { .. }
            | Error::Input { .. }
            | Error::Mcap(_)
            | Error::NoFrames { .. }
            | Error::EncodeMessage { .. }
            | Error::Pixel(_) => ExitClass::Data,
        }
    }
}

impl From<image::ImageError> for Error {
    fn from(e: image::ImageError) -> Self {
        Error::Core(e.into())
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
