//! The library's one error type.

use std::path::PathBuf;

/// Every failure the library reports, with the data a user needs to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("{schema} ({encoding}) on {topic}: {message}")]
    Decode {
        topic: String,
        schema: String,
        encoding: String,
        message: String,
    },
    #[error("encoding {what}: {message}")]
    Encode { what: String, message: String },
    #[error("image: {0}")]
    Image(#[from] image::ImageError),
    #[error(transparent)]
    Corrupt(#[from] crate::corrupt::CorruptError),
    #[error("model {path}: {message}")]
    Model { path: PathBuf, message: String },
    #[error("report {path}: {message}")]
    Report { path: PathBuf, message: String },
    #[error("Rerun: {0}")]
    Rerun(String),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
