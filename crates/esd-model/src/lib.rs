//! Models: cards, preprocessing, and the engines that run their graphs behind one trait (ONNX
//! Runtime loaded at run time, the embedded tract backend, and a deterministic mock for tests).

pub mod card;
pub mod error;
pub mod mock;
pub mod onnxruntime;
pub mod preprocess;
mod tract;

use std::path::{Path, PathBuf};

use card::{ConfidenceCard, ModelCard, TensorSpec, TrajectoryCard};
pub use error::{CardValueError, Error, GraphMismatch, ModelError, Result};

/// The engine that runs a model's graph. One instance per worker (engines keep scratch state).
pub trait Backend: Send {
    fn name(&self) -> &'static str;
    /// Runs the graph on one input of the card's input shape; returns the output values.
    fn run(&mut self, input: &[f32]) -> std::result::Result<Vec<f32>, InferenceError>;
}

/// Which engine runs the models (`auto`: ONNX Runtime when its library is found, else tract).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    serde::Serialize,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantArray,
    strum::EnumMessage,
    strum::EnumProperty,
)]
#[strum(serialize_all = "lowercase")]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    Auto,
    /// ONNX Runtime through `ort`, the shared library loaded at run time.
    Onnxruntime,
    /// tract, pure Rust, compiled in (single-threaded per model).
    Tract,
    /// A deterministic stand-in computed from the input (pipeline tests; no graph is run).
    #[strum(props(hidden = "true"))]
    Mock,
}

/// Where ONNX Runtime runs the graphs.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantArray,
    strum::EnumMessage,
    strum::EnumProperty,
)]
#[strum(serialize_all = "lowercase")]
#[serde(rename_all = "lowercase")]
pub enum Device {
    #[default]
    Cpu,
    /// The CUDA execution provider (the `cuda` cargo feature and a GPU build of the library);
    /// falls back to the CPU with a warning.
    Cuda,
}

/// How to run the models, before the backend is resolved.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    pub backend: BackendKind,
    /// Intra-op threads per session (ONNX Runtime; tract is single-threaded).
    pub intra_threads: usize,
    pub ort_lib: Option<PathBuf>,
    pub device: Device,
    /// The mock's per-run delay, up to this many milliseconds (random).
    pub mock_delay_ms: u64,
}

impl Default for EngineOptions {
    fn default() -> Self {
        EngineOptions {
            backend: BackendKind::Auto,
            intra_threads: 1,
            ort_lib: None,
            device: Device::Cpu,
            mock_delay_ms: 0,
        }
    }
}

impl EngineOptions {
    pub fn with_mock_delay_ms(mut self, ms: u64) -> Self {
        self.mock_delay_ms = ms;
        self
    }

    pub fn with_backend(mut self, backend: BackendKind) -> Self {
        self.backend = backend;
        self
    }

    pub fn with_intra_threads(mut self, threads: usize) -> Self {
        self.intra_threads = threads.max(1);
        self
    }

    pub fn with_ort_lib(mut self, path: Option<PathBuf>) -> Self {
        self.ort_lib = path;
        self
    }

    pub fn with_device(mut self, device: Device) -> Self {
        self.device = device;
        self
    }

    /// Picks the backend: `onnxruntime` must find a usable library (else an error), `auto`
    /// falls back to tract and says why in [`Engine::note`]; a library named explicitly
    /// (`--ort-lib`) that cannot be loaded is an invalid argument for both.
    pub fn resolve(&self) -> Result<Engine> {
        let ort = |explicit: Option<&Path>| onnxruntime::init(explicit);
        let (kind, library, note) = match self.backend {
            BackendKind::Tract => (BackendKind::Tract, None, None),
            BackendKind::Mock => (BackendKind::Mock, None, None),
            BackendKind::Onnxruntime | BackendKind::Auto => match ort(self.ort_lib.as_deref()) {
                Ok(lib) => (BackendKind::Onnxruntime, Some(lib), None),
                Err(problem)
                    if self.ort_lib.is_some() || self.backend == BackendKind::Onnxruntime =>
                {
                    let option = if self.ort_lib.is_some() {
                        "--ort-lib"
                    } else {
                        "--backend onnxruntime"
                    };
                    return Err(Error::OnnxRuntime { option, problem });
                }
                Err(why) => (
                    BackendKind::Tract,
                    None,
                    Some(format!("using the embedded tract backend ({why})")),
                ),
            },
        };
        Ok(Engine {
            kind,
            library,
            note,
            intra_threads: self.intra_threads.max(1),
            device: self.device,
            mock_delay_ms: self.mock_delay_ms,
            ort: onnxruntime::OrtSettings::default(),
        })
    }
}

/// A resolved engine: what every worker loads its models on.
#[derive(Debug, Clone)]
pub struct Engine {
    /// `Onnxruntime`, `Tract` or `Mock` (never `Auto`).
    pub kind: BackendKind,
    pub library: Option<onnxruntime::Library>,
    /// Said once on stderr by the caller (e.g. the fallback to tract).
    pub note: Option<String>,
    pub intra_threads: usize,
    pub device: Device,
    pub mock_delay_ms: u64,
    /// ONNX Runtime's session settings (the replay's defaults unless a benchmark varies them).
    pub ort: onnxruntime::OrtSettings,
}

impl Engine {
    /// The embedded engine (always available).
    pub fn tract() -> Engine {
        Engine {
            kind: BackendKind::Tract,
            library: None,
            note: None,
            intra_threads: 1,
            device: Device::Cpu,
            mock_delay_ms: 0,
            ort: onnxruntime::OrtSettings::default(),
        }
    }

    /// The mock, with random delays of up to `delay_ms` per run.
    pub fn mock(delay_ms: u64) -> Engine {
        Engine {
            kind: BackendKind::Mock,
            mock_delay_ms: delay_ms,
            ..Engine::tract()
        }
    }

    pub fn name(&self) -> &'static str {
        match self.kind {
            BackendKind::Onnxruntime => "onnxruntime",
            BackendKind::Mock => "mock",
            _ => "tract",
        }
    }
}

/// The card paths of the two models.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelPaths {
    pub trajectory: PathBuf,
    pub confidence: PathBuf,
}

impl ModelPaths {
    /// `DIR/trajectory.json` and `DIR/confidence.json`.
    pub fn in_dir(dir: &Path) -> ModelPaths {
        ModelPaths {
            trajectory: dir.join("trajectory.json"),
            confidence: dir.join("confidence.json"),
        }
    }

    /// A card path from a model path (`F.onnx` → `F.json`; a `.json` stays).
    pub fn card_of(path: &Path) -> PathBuf {
        path.with_extension("json")
    }
}

/// Both models of a worker, with their cards by task.
pub struct ModelPair {
    pub trajectory: Model,
    pub confidence: Model,
    pub trajectory_card: TrajectoryCard,
    pub confidence_card: ConfidenceCard,
    /// Warnings from loading (e.g. CUDA unavailable), once per pair.
    pub warnings: Vec<String>,
}

fn task_name(card: &ModelCard) -> &'static str {
    match card {
        ModelCard::Trajectory(_) => "trajectory",
        ModelCard::Confidence(_) => "confidence",
    }
}

impl ModelPair {
    /// Loads both models on `engine`; their cards must be of the right task.
    pub fn load(paths: &ModelPaths, engine: &Engine) -> Result<ModelPair> {
        let mut warnings = Vec::new();
        let mut load = |path: &Path| -> Result<Model> {
            let (model, warning) = Model::load_on(path, engine)?;
            warnings.extend(warning);
            Ok(model)
        };
        let wrong_task = |path: &Path, card: &ModelCard, wanted: &'static str| {
            Error::model(
                path,
                ModelError::WrongTask {
                    found: task_name(card),
                    wanted,
                },
            )
        };
        let trajectory = load(&paths.trajectory)?;
        let ModelCard::Trajectory(trajectory_card) = trajectory.card.clone() else {
            return Err(wrong_task(
                &paths.trajectory,
                &trajectory.card,
                "trajectory",
            ));
        };
        let confidence = load(&paths.confidence)?;
        let ModelCard::Confidence(confidence_card) = confidence.card.clone() else {
            return Err(wrong_task(
                &paths.confidence,
                &confidence.card,
                "confidence",
            ));
        };
        Ok(ModelPair {
            trajectory,
            confidence,
            trajectory_card,
            confidence_card,
            warnings,
        })
    }
}

/// A loaded model: its card, checked against its graph, and an engine.
pub struct Model {
    pub card: ModelCard,
    pub path: PathBuf,
    backend: Box<dyn Backend>,
}

/// Why one run of a model gave no usable output (an event for that frame, not a failure of the run).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InferenceError {
    #[error("{backend}: {message}")]
    Backend {
        backend: &'static str,
        message: String,
    },
    #[error("{count} of {total} output values are NaN or infinite")]
    NonFinite { count: usize, total: usize },
    #[error("output has {got} values, the card needs {want}")]
    WrongLength { got: usize, want: usize },
}

impl Model {
    /// Loads the model of a card (`NAME.json`, with `NAME.onnx` beside it) on `kind`; any mismatch
    /// between card and graph is an error here, before any frame runs.
    pub fn load(card_path: &Path, engine: &Engine) -> Result<Model> {
        Model::load_on(card_path, engine).map(|(m, _)| m)
    }

    /// [`Model::load`], with the engine's warning (CUDA unavailable) if any.
    pub fn load_on(card_path: &Path, engine: &Engine) -> Result<(Model, Option<String>)> {
        let card = ModelCard::load(card_path)?;
        let onnx = ModelCard::onnx_path(card_path);
        if !onnx.is_file() {
            return Err(Error::model(onnx, ModelError::FileNotFound));
        }
        let model_err = |problem| Error::model(&onnx, problem);
        let mut warning = None;
        let (backend, input, output): (Box<dyn Backend>, TensorSpec, TensorSpec) = match engine.kind
        {
            BackendKind::Onnxruntime => {
                let (b, i, o, w) = onnxruntime::OrtBackend::load(
                    &onnx,
                    &card,
                    engine.intra_threads,
                    engine.device,
                    engine.ort,
                )
                .map_err(model_err)?;
                warning = w;
                (Box::new(b), i, o)
            }
            BackendKind::Mock => {
                let spec = |name: &str, shape: Vec<usize>| TensorSpec {
                    name: name.to_owned(),
                    shape: shape.into_iter().map(Some).collect(),
                    is_f32: true,
                };
                let (i, o) = (
                    spec(card.input_name(), card.input_shape().to_vec()),
                    spec(card.output_name(), card.output_shape()),
                );
                (
                    Box::new(
                        mock::MockBackend::new(card.clone()).with_delay_ms(engine.mock_delay_ms),
                    ),
                    i,
                    o,
                )
            }
            _ => {
                let (b, i, o) = tract::TractBackend::load(&onnx, &card).map_err(model_err)?;
                (Box::new(b), i, o)
            }
        };
        card.check_graph(&input, &output)
            .map_err(|problem| Error::model(card_path, problem))?;
        Ok((
            Model {
                card,
                path: onnx,
                backend,
            },
            warning,
        ))
    }

    /// A model on a given engine (the mock, in tests).
    pub fn with_backend(card: ModelCard, backend: Box<dyn Backend>) -> Model {
        Model {
            card,
            path: PathBuf::new(),
            backend,
        }
    }

    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// Runs the model; the output must have the card's size and be finite.
    pub fn run(&mut self, input: &[f32]) -> std::result::Result<Vec<f32>, InferenceError> {
        let out = self.backend.run(input)?;
        let want: usize = self.card.output_shape().iter().product();
        if out.len() != want {
            return Err(InferenceError::WrongLength {
                got: out.len(),
                want,
            });
        }
        let count = out.iter().filter(|v| !v.is_finite()).count();
        if count > 0 {
            return Err(InferenceError::NonFinite {
                count,
                total: out.len(),
            });
        }
        Ok(out)
    }
}
