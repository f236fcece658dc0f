//! Why a model or its engine could not be loaded: the ONNX Runtime library, the card, the graph.

use std::path::PathBuf;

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

/// A card value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CardValueError {
    #[error("frames and points must be at least 1")]
    NoFramesOrPoints,
    #[error("frame_interval_s must be positive, not {0}")]
    FrameInterval(f64),
    #[error("scale must be positive, not {0}")]
    Scale(f32),
    #[error("input size {width}x{height} has no pixels")]
    NoPixels { width: u32, height: u32 },
    #[error("normalization needs a finite scale and positive std")]
    Normalization,
}

/// How a graph's tensor differs from its card.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphMismatch {
    #[error("is named {graph:?} in the graph")]
    Name { graph: String },
    #[error("is not float32 in the graph")]
    NotFloat32,
    #[error("is [{graph}] in the graph, the card needs {card:?}")]
    Shape { graph: String, card: Vec<usize> },
}
