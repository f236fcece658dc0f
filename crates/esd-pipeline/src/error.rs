//! The pipeline's error: the recording's, the models', and an A/B run that cannot compare.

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
    #[error(transparent)]
    Model(Box<esd_model::Error>),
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
        Error::Core(esd_core::Error::io(path, source))
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::invalid(message))
    }

    /// A broken invariant of the code itself (a bug), never of the input.
    pub fn internal(message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::Internal(message.into()))
    }

    pub fn exit_class(&self) -> ExitClass {
        match self {
            Error::Core(e) => e.exit_class(),
            Error::Recording(e) => e.exit_class(),
            Error::Model(e) => e.exit_class(),
            Error::CompareContext { .. } => ExitClass::Usage,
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
    Model: esd_model::Error,
});

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl From<esd_recording::messages::PixelError> for Error {
    fn from(e: esd_recording::messages::PixelError) -> Self {
        Error::Recording(Box::new(e.into()))
    }
}
