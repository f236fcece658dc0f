//! The ONNX Runtime backend (`ort`, loaded at run time): finding the shared library, refusing
//! versions this `ort` cannot drive, and one session per model instance.

use std::ffi::CStr;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{TensorElementType, TensorRef, ValueType};

use super::card::{ModelCard, TensorSpec};
use super::error::ModelError;
use super::{Backend, Device, InferenceError};

/// The oldest ONNX Runtime this build works with (1.22 aborts inside the library with ort rc.15).
pub const MIN_VERSION: (u32, u32) = (1, 23);

/// Where the library was found and its version.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Library {
    pub path: PathBuf,
    pub version: String,
    /// How it was found: `--ort-lib`, `ORT_DYLIB_PATH`, or `python package`.
    pub found_by: &'static str,
}

/// Candidates in order: `--ort-lib`, `ORT_DYLIB_PATH`, an installed `onnxruntime` Python package.
pub fn find_library(explicit: Option<&Path>) -> Result<(PathBuf, &'static str), ModelError> {
    if let Some(p) = explicit {
        return Ok((p.to_path_buf(), "--ort-lib"));
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return Ok((PathBuf::from(p), "ORT_DYLIB_PATH"));
    }
    for dir in python_package_dirs() {
        if let Some(lib) = library_in(&dir.join("capi")) {
            return Ok((lib, "python package"));
        }
    }
    Err(ModelError::LibraryNotFound)
}

/// The newest `libonnxruntime.so.*` (or `.dylib`) in `dir`.
fn library_in(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.starts_with("libonnxruntime.so")
                || (name.starts_with("libonnxruntime") && name.ends_with(".dylib"))
        })
        .filter(|p| !p.to_string_lossy().contains("providers"))
        .collect();
    found.sort();
    found.pop()
}

/// `onnxruntime` package folders: the active virtual environment, `.venv` here, then what the
/// `python3` on the PATH reports (site and user site packages).
fn python_package_dirs() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    for venv in [
        std::env::var_os("VIRTUAL_ENV").map(PathBuf::from),
        Some(PathBuf::from(".venv")),
    ]
    .into_iter()
    .flatten()
    {
        if let Ok(entries) = std::fs::read_dir(venv.join("lib")) {
            roots.extend(
                entries
                    .filter_map(|e| e.ok())
                    .map(|e| e.path().join("site-packages")),
            );
        }
    }
    let script =
        "import site,sys; print('\\n'.join(site.getsitepackages()+[site.getusersitepackages()]))";
    if let Ok(out) = std::process::Command::new("python3")
        .args(["-c", script])
        .output()
        && out.status.success()
    {
        roots.extend(
            String::from_utf8_lossy(&out.stdout)
                .lines()
                .map(PathBuf::from),
        );
    }
    roots
        .into_iter()
        .map(|r| r.join("onnxruntime"))
        .filter(|d| d.is_dir())
        .collect()
}

/// Reads the library's version without initialising it (so an unsupported one is refused
/// before `ort` touches it).
pub fn library_version(path: &Path) -> Result<String, ModelError> {
    // SAFETY: loading ONNX Runtime runs its (side-effect free) static initialisers; the symbol
    // is the documented C entry point with this signature.
    unsafe {
        let lib = libloading::Library::new(path).map_err(|e| ModelError::LibraryLoad {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let get_base: libloading::Symbol<unsafe extern "C" fn() -> *const ort::sys::OrtApiBase> =
            lib.get(b"OrtGetApiBase")
                .map_err(|_| ModelError::NotOnnxRuntime {
                    path: path.to_path_buf(),
                })?;
        let base = get_base();
        if base.is_null() {
            return Err(ModelError::NullApiBase {
                path: path.to_path_buf(),
            });
        }
        let version = CStr::from_ptr(((*base).GetVersionString)())
            .to_string_lossy()
            .into_owned();
        // The library stays loaded for ort, which opens it again.
        std::mem::forget(lib);
        Ok(version)
    }
}

/// `"1.23.2"` → `(1, 23)`.
pub fn parse_version(version: &str) -> Option<(u32, u32)> {
    let mut parts = version.split('.');
    Some((parts.next()?.parse().ok()?, parts.next()?.parse().ok()?))
}

static ENVIRONMENT: OnceLock<Result<(Library, ort::environment::Environment), ModelError>> =
    OnceLock::new();

/// Loads and initialises ONNX Runtime once per process (later calls get the same library).
pub fn init(explicit: Option<&Path>) -> Result<Library, ModelError> {
    let result = ENVIRONMENT.get_or_init(|| {
        let (path, found_by) = find_library(explicit)?;
        let version = library_version(&path)?;
        match parse_version(&version) {
            Some(v) if v >= MIN_VERSION => {}
            _ => {
                return Err(ModelError::LibraryTooOld {
                    path,
                    version,
                    min: MIN_VERSION,
                });
            }
        }
        let start_err = |message: String| ModelError::LibraryStart {
            version: version.clone(),
            message,
        };
        let env = ort::init_from(&path)
            .map_err(|e| start_err(e.to_string()))?
            .with_name("esd-replay")
            .build()
            .map_err(|e| start_err(e.to_string()))?;
        Ok((
            Library {
                path,
                version,
                found_by,
            },
            env,
        ))
    });
    result
        .as_ref()
        .map(|(lib, _)| lib.clone())
        .map_err(Clone::clone)
}

fn environment() -> Result<&'static ort::environment::Environment, ModelError> {
    match ENVIRONMENT.get() {
        Some(Ok((_, env))) => Ok(env),
        Some(Err(e)) => Err(e.clone()),
        None => Err(ModelError::NotInitialised),
    }
}

/// An ONNX Runtime failure at `stage` of loading a graph.
fn graph_err<E: std::fmt::Display>(stage: &'static str) -> impl Fn(E) -> ModelError {
    move |e| ModelError::Graph {
        backend: "ONNX Runtime",
        stage,
        message: e.to_string(),
    }
}

fn run_err(e: ort::Error) -> InferenceError {
    InferenceError::Backend {
        backend: "onnxruntime",
        message: e.to_string(),
    }
}

/// Graph optimisation of an ONNX Runtime session (`GraphOptimizationLevel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Optimization {
    Disable,
    Basic,
    Extended,
    /// Extended plus the CPU's blocked (NCHWc) layouts.
    Layout,
    All,
}

/// The settings of ONNX Runtime sessions that matter on a CPU; `benches/models.rs` measures each
/// (the figures and why these are the defaults: benches/README.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OrtSettings {
    pub optimization: Optimization,
    /// Intra-op threads spin while they wait for work (matters with more than one thread).
    pub spinning: bool,
    /// ONNX Runtime's CPU memory arena.
    pub cpu_arena: bool,
    /// Buffers planned once from the first run's shapes.
    pub memory_pattern: bool,
}

impl Default for OrtSettings {
    fn default() -> Self {
        OrtSettings {
            optimization: Optimization::All,
            spinning: true,
            cpu_arena: true,
            memory_pattern: true,
        }
    }
}

impl OrtSettings {
    pub fn with_optimization(mut self, optimization: Optimization) -> Self {
        self.optimization = optimization;
        self
    }

    pub fn with_spinning(mut self, spinning: bool) -> Self {
        self.spinning = spinning;
        self
    }

    pub fn with_cpu_arena(mut self, cpu_arena: bool) -> Self {
        self.cpu_arena = cpu_arena;
        self
    }

    pub fn with_memory_pattern(mut self, memory_pattern: bool) -> Self {
        self.memory_pattern = memory_pattern;
        self
    }
}

impl From<Optimization> for GraphOptimizationLevel {
    fn from(o: Optimization) -> Self {
        match o {
            Optimization::Disable => GraphOptimizationLevel::Disable,
            Optimization::Basic => GraphOptimizationLevel::Level1,
            Optimization::Extended => GraphOptimizationLevel::Level2,
            Optimization::Layout => GraphOptimizationLevel::Level3,
            Optimization::All => GraphOptimizationLevel::All,
        }
    }
}

/// Turns ONNX Runtime's CPU memory arena off on `builder` (`ort`'s CPU execution provider, which
/// calls `DisableCpuMemArena`).
fn disable_cpu_arena(
    builder: &mut ort::session::builder::SessionBuilder,
) -> Result<(), ModelError> {
    use ort::ep::ExecutionProvider;
    ort::ep::CPU::default()
        .with_arena_allocator(false)
        .register(builder)
        .map_err(graph_err("configure a session for"))
}

pub struct OrtBackend {
    session: Session,
    input_name: String,
    shape: [usize; 4],
}

fn spec(name: &str, dtype: &ValueType) -> TensorSpec {
    let (shape, is_f32) = match dtype {
        ValueType::Tensor { ty, shape, .. } => (
            shape.iter().map(|&d| usize::try_from(d).ok()).collect(),
            *ty == TensorElementType::Float32,
        ),
        _ => (Vec::new(), false),
    };
    TensorSpec {
        name: name.to_owned(),
        shape,
        is_f32,
    }
}

impl OrtBackend {
    /// A session for `path` with `intra_threads` intra-op threads on `device`, configured by
    /// `settings`. Returns the
    /// graph's input and output, and a warning when CUDA was asked for but is not available.
    pub fn load(
        path: &Path,
        card: &ModelCard,
        intra_threads: usize,
        device: Device,
        settings: OrtSettings,
    ) -> Result<(OrtBackend, TensorSpec, TensorSpec, Option<String>), ModelError> {
        let env = environment()?;
        let configure = "configure a session for";
        let mut builder = Session::builder(env)
            .map_err(graph_err(configure))?
            .with_optimization_level(settings.optimization.into())
            .map_err(graph_err(configure))?
            .with_intra_threads(intra_threads.max(1))
            .map_err(graph_err(configure))?
            .with_inter_threads(1)
            .map_err(graph_err(configure))?
            .with_intra_op_spinning(settings.spinning)
            .map_err(graph_err(configure))?
            .with_memory_pattern(settings.memory_pattern)
            .map_err(graph_err(configure))?;
        if !settings.cpu_arena {
            disable_cpu_arena(&mut builder)?;
        }
        let mut warning = None;
        if device == Device::Cuda
            && let Err(why) = register_cuda(&mut builder)
        {
            warning = Some(format!("{why}; running on the CPU"));
        }
        let session = builder.commit_from_file(path).map_err(graph_err("load"))?;
        if session.inputs().len() != 1 || session.outputs().len() != 1 {
            return Err(ModelError::GraphArity {
                inputs: session.inputs().len(),
                outputs: session.outputs().len(),
            });
        }
        let input = spec(session.inputs()[0].name(), session.inputs()[0].dtype());
        let output = spec(session.outputs()[0].name(), session.outputs()[0].dtype());
        let backend = OrtBackend {
            input_name: input.name.clone(),
            session,
            shape: card.input_shape(),
        };
        Ok((backend, input, output, warning))
    }
}

/// Registers the CUDA execution provider on `builder`, or says why it cannot.
#[cfg(feature = "cuda")]
fn register_cuda(builder: &mut ort::session::builder::SessionBuilder) -> Result<(), ModelError> {
    use ort::ep::ExecutionProvider;
    let unavailable = |why: String| ModelError::CudaUnavailable(why);
    let ep = ort::ep::CUDA::default();
    match ort::ep::CUDA::is_available() {
        Ok(true) => {}
        Ok(false) => {
            return Err(unavailable(
                "this ONNX Runtime has no CUDA execution provider".into(),
            ));
        }
        Err(e) => return Err(unavailable(e.to_string())),
    }
    ep.register(builder).map_err(|e| unavailable(e.to_string()))
}

#[cfg(not(feature = "cuda"))]
fn register_cuda(_builder: &mut ort::session::builder::SessionBuilder) -> Result<(), ModelError> {
    Err(ModelError::CudaUnavailable(
        "esd-replay was built without the `cuda` feature".into(),
    ))
}

impl Backend for OrtBackend {
    fn name(&self) -> &'static str {
        "onnxruntime"
    }

    fn run(&mut self, input: &[f32]) -> Result<Vec<f32>, InferenceError> {
        let tensor = TensorRef::from_array_view((self.shape, input)).map_err(run_err)?;
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => tensor])
            .map_err(run_err)?;
        let (_, values) = outputs[0].try_extract_tensor::<f32>().map_err(run_err)?;
        Ok(values.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_parse_and_compare() {
        assert_eq!(parse_version("1.23.2"), Some((1, 23)));
        assert!(parse_version("1.22.0").unwrap() < MIN_VERSION);
        assert!(parse_version("1.24.1").unwrap() >= MIN_VERSION);
        assert!(parse_version("2.0").unwrap() >= MIN_VERSION);
        assert_eq!(parse_version("garbage"), None);
    }

    #[test]
    fn the_newest_library_in_a_folder_is_chosen() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "libonnxruntime.so.1.22.0",
            "libonnxruntime.so.1.23.2",
            "libonnxruntime_providers_shared.so",
            "other.so",
        ] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        assert_eq!(
            library_in(dir.path()).unwrap(),
            dir.path().join("libonnxruntime.so.1.23.2")
        );
        let err = library_version(&dir.path().join("other.so")).unwrap_err();
        assert!(matches!(err, ModelError::LibraryLoad { .. }), "{err}");
    }
}
