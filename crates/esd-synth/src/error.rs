//! The synthetic writer's error.

use std::path::PathBuf;

use esd_core::ExitClass;

/// Every failure of this crate: its own, and those of the crates below it (their messages
/// unchanged; boxed, so that a result stays small).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Core(#[from] esd_core::Error),
    #[error(transparent)]
    Recording(Box<esd_recording::Error>),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Core(esd_core::Error::io(path, source))
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::invalid(message))
    }

    pub fn exit_class(&self) -> ExitClass {
        match self {
            Error::Core(e) => e.exit_class(),
            Error::Recording(e) => e.exit_class(),
        }
    }
}

impl From<image::ImageError> for Error {
    fn from(e: image::ImageError) -> Self {
        Error::Core(e.into())
    }
}

esd_core::boxed_from!(Error {
    Recording: esd_recording::Error,
});

pub type Result<T, E = Error> = std::result::Result<T, E>;
