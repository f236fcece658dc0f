//! The model crate's error, and why a model or its engine could not be loaded: the ONNX Runtime
//! library, the card, the graph.

use std::path::PathBuf;

use esd_core::ExitClass;

/// A load-time failure (before any frame runs); [`crate::Error::Model`] adds the file it concerns.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error(
        "no ONNX Runtime library: pass --ort-lib, set ORT_DYLIB_PATH, or `pip install onnxruntime`"
    )]
    LibraryNotFound,
    #[error("cannot load the ONNX Runtime library {}: {message}", .path.display())]
    LibraryLoad { path: PathBuf, message: String },
    #[error("{} is not ONNX Runtime (no OrtGetApiBase)", .path.display())]
    NotOnnxRuntime { path: PathBuf },
    #[error("{}: OrtGetApiBase returned null", .path.display())]
    NullApiBase { path: PathBuf },
    #[error(
        "ONNX Runtime {version} at {} is too old: {}.{} or newer is needed \
         (`pip install -U onnxruntime`, or --backend tract)",
        .path.display(), .min.0, .min.1
    )]
    LibraryTooOld {
        path: PathBuf,
        version: String,
        min: (u32, u32),
    },
    #[error("cannot start ONNX Runtime {version}: {message}")]
    LibraryStart { version: String, message: String },
    #[error("ONNX Runtime is not initialised")]
    NotInitialised,
    #[error("model file not found (it belongs beside its card)")]
    FileNotFound,
    #[error("invalid model card: {0}")]
    CardSyntax(String),
    #[error("invalid model card: {0}")]
    CardValue(CardValueError),
    #[error("this is a {found} model card; a {wanted} model is needed here")]
    WrongTask {
        found: &'static str,
        wanted: &'static str,
    },
    /// The engine could not read, type, optimise or start the graph.
    #[error("{backend} cannot {stage} the ONNX graph: {message}")]
    Graph {
        backend: &'static str,
        stage: &'static str,
        message: String,
    },
    #[error("the graph has {inputs} inputs and {outputs} outputs; one of each is needed")]
    GraphArity { inputs: usize, outputs: usize },
    #[error("card does not match the graph: {what} {name:?} {problem}")]
    CardMismatch {
        /// `input` or `output`.
        what: &'static str,
        /// The tensor's name in the card.
        name: String,
        problem: GraphMismatch,
    },
    #[error("CUDA is not available: {0}")]
    CudaUnavailable(String),
}

/// A card value out of its range, naming the field (`normalization.std` for a nested one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CardValueError {
    #[error("{field} must be at least 1, not {value}")]
    AtLeastOne { field: &'static str, value: u64 },
    #[error("{field} must be a positive number, not {value}")]
    NotPositive { field: &'static str, value: f64 },
    #[error("{field} must hold 3 positive numbers, not {values:?}")]
    NotPositiveRgb {
        field: &'static str,
        values: [f32; 3],
    },
    #[error("{field} must hold 3 finite numbers, not {values:?}")]
    NotFiniteRgb {
        field: &'static str,
        values: [f32; 3],
    },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphMismatch {
    #[error("is named {graph:?} in the graph")]
    Name { graph: String },
    #[error("is not float32 in the graph")]
    NotFloat32,
    #[error("is [{graph}] in the graph, the card needs {card:?}")]
    Shape { graph: String, card: Vec<usize> },
}

impl ModelError {
    /// A library that is missing or unusable is the environment's; anything about the card or
    /// the graph the user gave is a usage error.
    pub fn exit_class(&self) -> ExitClass {
        use ModelError::*;
        match self {
            LibraryNotFound
            | LibraryLoad { .. }
            | NotOnnxRuntime { .. }
            | NullApiBase { .. }
            | LibraryTooOld { .. }
            | LibraryStart { .. }
            | NotInitialised
            | CudaUnavailable(_) => ExitClass::Environment,
            FileNotFound
            | CardSyntax(_)
            | CardValue(_)
            | WrongTask { .. }
            | Graph { .. }
            | GraphArity { .. }
            | CardMismatch { .. } => ExitClass::Usage,
        }
    }
}

/// Every failure of the model crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Core(#[from] esd_core::Error),
    #[error("model {}: {problem}", .path.display())]
    Model { path: PathBuf, problem: ModelError },
    /// No usable ONNX Runtime where one was asked for (`option`: `--ort-lib` or `--backend
    /// onnxruntime`); the problem names the library tried.
    #[error("{option}: {problem}")]
    OnnxRuntime {
        option: &'static str,
        problem: ModelError,
    },
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Core(esd_core::Error::io(path, source))
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Core(esd_core::Error::invalid(message))
    }

    pub fn model(path: impl Into<PathBuf>, problem: ModelError) -> Self {
        Error::Model {
            path: path.into(),
            problem,
        }
    }

    pub fn exit_class(&self) -> ExitClass {
        match self {
            Error::Core(e) => e.exit_class(),
            Error::Model { problem, .. } | Error::OnnxRuntime { problem, .. } => {
                problem.exit_class()
            }
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
