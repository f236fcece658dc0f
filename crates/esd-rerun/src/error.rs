//! The Rerun output's error: the SDK, its sinks and servers.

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
    Pipeline(Box<esd_pipeline::Error>),
    /// A frame the JPEG encoder refused (a bug: it takes any RGB frame).
    #[error(transparent)]
    Image(Box<esd_image::Error>),
    /// The Rerun SDK failed: a sink, a viewer, a server that cannot start (a busy port).
    #[error("Rerun: {0}")]
    Rerun(String),
    /// A port this machine cannot listen on (in use, or not allowed): the message names the
    /// option and the address.
    #[error("{0}")]
    Listen(String),
    /// A running viewer (`--connect`) that cannot be reached, or stopped taking the recording.
    #[error("{0}")]
    Viewer(String),
    /// A program this needs (Rerun's `rerun` for the catalog server) is missing, of another
    /// version, or stopped: the message says what to install.
    #[error("{0}")]
    Program(String),
    /// An `.rrd` file that cannot be read as one (damaged, cut short, empty).
    #[error("Rerun: {0}")]
    BadRrd(String),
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
            Error::Pipeline(e) => e.exit_class(),
            Error::Image(_) => ExitClass::Internal,
            Error::Rerun(_) | Error::Listen(_) | Error::Viewer(_) | Error::Program(_) => {
                ExitClass::Environment
            }
            Error::BadRrd(_) => ExitClass::Data,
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
    Pipeline: esd_pipeline::Error,
    Image: esd_image::Error,
});

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl From<esd_recording::messages::PixelError> for Error {
    fn from(e: esd_recording::messages::PixelError) -> Self {
        Error::Recording(Box::new(e.into()))
    }
}
