//! The core crate's error, and the exit classes every crate's error maps to
//! (docs/design.md#exit-codes).

use std::path::PathBuf;

/// What kind of failure an error is, which decides the process's exit code and whether a batch
/// driver may retry the run elsewhere (docs/design.md#exit-codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitClass {
    /// Problems in the data (exit 1): damaged or undecodable input, failed frames.
    Data,
    /// Bad arguments, options or model cards (exit 2): never worth retrying.
    Usage,
    /// The environment (exit 3): an I/O failure, a busy port, a missing library.
    Environment,
    /// A broken internal invariant (exit 4): a bug.
    Internal,
}

impl ExitClass {
    /// The process exit code of the class.
    pub fn code(self) -> u8 {
        match self {
            ExitClass::Data => 1,
            ExitClass::Usage => 2,
            ExitClass::Environment => 3,
            ExitClass::Internal => 4,
        }
    }
}

/// Every failure of the core crate, with the data a user needs to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// (The cause is part of the message, not a separate source: one line, said once.)
    #[error("{}: {cause}", .path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("encoding {what}: {message}")]
    Encode { what: String, message: String },
    #[error("image: {0}")]
    Image(#[from] image::ImageError),
    /// A broken invariant of the code itself (a bug), never of the input.
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause: source,
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }

    pub fn exit_class(&self) -> ExitClass {
        match self {
            Error::Io { .. } => ExitClass::Environment,
            Error::InvalidArgument(_) => ExitClass::Usage,
            Error::Image(_) => ExitClass::Data,
            Error::Encode { .. } | Error::Internal(_) => ExitClass::Internal,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// `impl From<LOWER> for ERROR` for each `VARIANT: LOWER`, boxing the lower crate's error into
/// `ERROR::VARIANT` (boxed, so that a result stays small): how each crate's error wraps those of
/// the crates below it.
#[macro_export]
macro_rules! boxed_from {
    ($error:ident { $($variant:ident: $lower:ty),* $(,)? }) => {
        $(
            impl From<$lower> for $error {
                fn from(e: $lower) -> Self {
                    $error::$variant(Box::new(e))
                }
            }
        )*
    };
}
