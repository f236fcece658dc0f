//! The report crate's error: reports that cannot be read or merged.

use std::path::PathBuf;

use esd_core::ExitClass;

/// Every failure of this crate: its own, and those of the crates below it (their messages
/// unchanged; boxed, so that a result stays small).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Core(#[from] esd_core::Error),
    #[error(transparent)]
    Pipeline(Box<esd_pipeline::Error>),
    /// A report file that cannot be read as one (merge): a problem of the data given.
    #[error("report {}: {message}", .path.display())]
    Report { path: PathBuf, message: String },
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
            Error::Pipeline(e) => e.exit_class(),
            Error::Report { .. } => ExitClass::Data,
        }
    }
}

esd_core::boxed_from!(Error {
    Pipeline: esd_pipeline::Error,
});

pub type Result<T, E = Error> = std::result::Result<T, E>;
