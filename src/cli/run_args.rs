//! The options shared by the commands that run the models (`replay`, `eval`, `robustness`), the
//! run they configure, and its progress bar and final report.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use esd_core::ground_truth::GtOptions;
use esd_core::pool::default_workers;
use esd_corrupt::{Corruption, Severity};
use esd_model::{BackendKind, Device, EngineOptions, ModelPaths};
use esd_pipeline::{FrameOptions, Prepared, RunConfig, RunTotals};
use esd_recording::source::problems::FramesLost;
use esd_report::report::{FrameReport, Report, RunSetup};

use super::UsageError;

#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// Folder with `trajectory.{json,onnx}` and `confidence.{json,onnx}` (default: `models/`
    /// here, else the checkout's).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// The trajectory model (its card `NAME.json` beside it); overrides --models.
    #[arg(long)]
    pub trajectory_model: Option<PathBuf>,
    /// The confidence model (its card `NAME.json` beside it); overrides --models.
    #[arg(long)]
    pub confidence_model: Option<PathBuf>,
    /// The engine: ONNX Runtime when its library is found (`auto`), or the embedded tract.
    #[arg(long, value_parser = super::choice::choice::<BackendKind>(), default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    /// The ONNX Runtime library (else ORT_DYLIB_PATH, else an installed `onnxruntime` wheel).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Where ONNX Runtime runs (cuda needs the `cuda` build feature; falls back to the CPU).
    #[arg(long, value_parser = super::choice::choice::<Device>(), default_value_t = Device::Cpu)]
    pub device: Device,
    /// Intra-op threads per model session (ONNX Runtime).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub intra_threads: u16,
    /// Worker threads, each with its own model sessions (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub workers: Option<u16>,
    /// With `--backend mock` (tests): a random delay of up to MS per model run.
    #[arg(long, hide = true, default_value_t = 0)]
    pub mock_delay_ms: u64,
}

impl ModelArgs {
    pub fn paths(&self) -> ModelPaths {
        let dir = self.models.clone().unwrap_or_else(default_models_dir);
        let mut paths = ModelPaths::in_dir(&dir);
        if let Some(t) = &self.trajectory_model {
            paths.trajectory = ModelPaths::card_of(t);
        }
        if let Some(c) = &self.confidence_model {
            paths.confidence = ModelPaths::card_of(c);
        }
        paths
    }

    pub fn engine(&self) -> EngineOptions {
        EngineOptions::default()
            .with_backend(self.backend)
            .with_ort_lib(self.ort_lib.clone())
            .with_device(self.device)
            .with_intra_threads(usize::from(self.intra_threads))
            .with_mock_delay_ms(self.mock_delay_ms)
    }

    pub fn workers(&self) -> usize {
        self.workers.map_or_else(default_workers, usize::from)
    }
}

/// `models/` in the working folder, else the one of this checkout.
pub fn default_models_dir() -> PathBuf {
    let here = PathBuf::from("models");
    if here.join("trajectory.json").is_file() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

#[derive(clap::Args, Debug, Clone)]
pub struct CheckArgs {
    /// An event for frames whose trajectory ADE is above PX image pixels.
    #[arg(long, value_name = "PX", value_parser = super::parse_non_negative)]
    pub fail_ade: Option<f64>,
    /// An event for frames whose confidence MAE (0..255) is above V.
    #[arg(long, value_name = "V", value_parser = super::parse_non_negative)]
    pub fail_mae: Option<f64>,
    /// An event when the predicted confidence at the knife tip is below this (0..1).
    #[arg(long, default_value_t = 0.3)]
    pub tip_min_confidence: f64,
    /// The ground truth's distance threshold (the paper's kappa).
    #[arg(long, default_value_t = 2.0, value_parser = super::parse_positive)]
    pub kappa: f64,
}

/// `NAME:SEVERITY`, e.g. `fog:3`.
pub fn parse_corruption(s: &str) -> Result<(Corruption, Severity), String> {
    let (name, level) = s
        .split_once(':')
        .ok_or_else(|| format!("expected NAME:SEVERITY (e.g. fog:3), got {s:?}"))?;
    let list = esd_corrupt::parse_list(name).map_err(|e| e.to_string())?;
    let [c] = list.as_slice() else {
        return Err(format!("one corruption at a time, got {name:?}"));
    };
    let level: u8 = level
        .parse()
        .map_err(|_| format!("severity must be 1..5, got {level:?}"))?;
    Ok((*c, Severity::new(level).map_err(|e| e.to_string())?))
}

/// The options of every command that runs the models: which frames, which models, which checks.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub select: super::select::Selection,
    #[command(flatten)]
    pub models: ModelArgs,
    #[command(flatten)]
    pub checks: CheckArgs,
    #[command(flatten)]
    pub output: super::output_args::OutputArgs,
}

/// Builds the run configuration (and checks that the report can be written).
pub fn config(args: &RunArgs) -> anyhow::Result<RunConfig> {
    let (select, models, checks) = (&args.select, &args.models, &args.checks);
    if !(0.0..=1.0).contains(&checks.tip_min_confidence) {
        return Err(UsageError(format!(
            "--tip-min-confidence must be in 0..1, got {}",
            checks.tip_min_confidence
        ))
        .into());
    }
    args.output.checked()?;
    let mut cfg = RunConfig::new(select.recordings.clone(), models.paths());
    cfg.assemble = select.assemble_options();
    cfg.engine = models.engine();
    cfg.workers = models.workers();
    cfg.frame = FrameOptions {
        gt: GtOptions::default().with_kappa(checks.kappa),
        fail_ade_px: checks.fail_ade,
        fail_mae: checks.fail_mae,
        tip_min_confidence: checks.tip_min_confidence,
        ..FrameOptions::default()
    };
    Ok(cfg)
}

/// Loads everything (a clear error before any frame) and says the notes once on stderr.
pub fn prepare(cfg: RunConfig) -> anyhow::Result<Prepared> {
    let prepared = Prepared::new(cfg)?;
    for note in &prepared.notes {
        eprintln!("note: {note}");
    }
    Ok(prepared)
}

/// The Ctrl-C flag: the first Ctrl-C stops reading and finishes what was started, a second one
/// exits at once.
pub fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let _ = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nstopping: finishing the frames in flight (Ctrl-C again to quit at once)");
    });
    stop
}

/// Runs the prepared run with a progress bar (frames, fps, ETA; hidden when stderr is not a
/// terminal); `on_frame` sees every result in order. Returns the totals and the per-frame reports.
pub fn run_with_progress(
    prepared: &Prepared,
    what: &str,
    stop: &AtomicBool,
    mut on_frame: impl FnMut(&esd_pipeline::FrameResult) -> anyhow::Result<()>,
) -> anyhow::Result<(RunTotals, Vec<FrameReport>)> {
    let bar = super::progress_bar(0, what);
    let mut frames = Vec::new();
    let totals = prepared.run::<anyhow::Error>(
        stop,
        |expected| bar.set_length(expected.unwrap_or(0)),
        |r| {
            frames.push(FrameReport::of(r));
            if bar.length().is_some_and(|l| l <= r.record.frame) {
                bar.set_length(r.record.frame + 1);
            }
            bar.inc(1);
            on_frame(r)
        },
    );
    bar.finish_and_clear();
    Ok((totals?, frames))
}

pub fn setup(prepared: &Prepared) -> anyhow::Result<RunSetup> {
    let sha256 = |p: &Path| {
        esd_core::digest::file_sha256_hex(p).with_context(|| format!("hashing {}", p.display()))
    };
    let (trajectory_file, confidence_file) = &prepared.model_files;
    Ok(RunSetup {
        recordings: prepared
            .config
            .recordings
            .iter()
            .map(|p| p.display().to_string())
            .collect(),
        recording_sha256: prepared
            .config
            .recordings
            .iter()
            .map(|p| sha256(p))
            .collect::<anyhow::Result<_>>()?,
        trajectory_model_sha256: sha256(trajectory_file)?,
        confidence_model_sha256: sha256(confidence_file)?,
        backend: prepared.engine.name().to_string(),
        onnxruntime: prepared
            .engine
            .library
            .as_ref()
            .map(|l| format!("{} from {}", l.version, l.path.display())),
        trajectory_model: prepared.trajectory_name.clone(),
        confidence_model: prepared.confidence_name.clone(),
        workers: prepared.config.workers,
        intra_threads: prepared.engine.intra_threads,
    })
}

/// The id of a run's Rerun recording: the SHA-256 (first 32 hex digits, as `rec_...`) of the
/// recordings' and models' SHA-256 and of the command line without its output options (`-o`,
/// `--json`/`--report`, `--csv`, `--markdown`), the options that change how fast it runs, not
/// what it writes (`--workers`, `--intra-threads`, `--ort-lib`: the same run on another machine
/// or with another worker count writes the same frames), and the paths of the recordings as given
/// (`recordings`) and of the models (`--models`, `--trajectory-model`, `--confidence-model`) and
/// the `--mask`, whose contents count instead (a relative or an absolute path, a copy elsewhere:
/// the same procedure; a de-identified replay's recordings are the copies it replays, `setup`'s). So the same replay run
/// again writes the same id and a catalog's link to it stays good.
pub fn recording_id(setup: &RunSetup, recordings: &[PathBuf]) -> String {
    const NOT_IDENTITY: [&str; 13] = [
        "-o",
        "--output",
        "--json",
        "--report",
        "--csv",
        "--markdown",
        "--workers",
        "--intra-threads",
        "--ort-lib",
        "--models",
        "--trajectory-model",
        "--confidence-model",
        "--mask",
    ];
    let canonical = |p: &str| std::fs::canonicalize(p).ok();
    let recordings: Vec<_> = recordings
        .iter()
        .filter_map(|r| std::fs::canonicalize(r).ok())
        .collect();
    let mut args = Vec::new();
    let mut skip_value = false;
    for a in std::env::args().skip(1) {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        let flag = a.split('=').next().unwrap_or_default();
        if NOT_IDENTITY.contains(&flag) {
            skip_value = !a.contains('=');
            continue;
        }
        if canonical(&a).is_some_and(|p| recordings.contains(&p)) {
            continue;
        }
        args.push(a);
    }
    let identity = serde_json::json!({
        "recordings": setup.recording_sha256,
        "models": [&setup.trajectory_model_sha256, &setup.confidence_model_sha256],
        "args": args,
    });
    let digest = esd_core::digest::sha256_hex(identity.to_string().as_bytes());
    format!("rec_{}", &digest[..32])
}

/// Writes the report if asked, prints the problems and the final line; the exit code says
/// whether every frame was processed (1 when some failed, 130 when interrupted).
pub fn finish(
    report: &Report,
    output: &super::output_args::OutputArgs,
    totals: &RunTotals,
) -> anyhow::Result<ExitCode> {
    output.checked()?.write(report)?;
    super::print_problems(&totals.problems);
    eprintln!(
        "{} frames ({} with ground truth) in {:.1} s: {:.1} frames/s on {} ({} workers){}",
        report.frames_total,
        report.frames_annotated,
        report.elapsed_s,
        report.frames_per_s,
        report.setup.backend,
        report.setup.workers,
        if report.interrupted {
            ", interrupted"
        } else {
            ""
        }
    );
    Ok(exit_code(
        totals.failed,
        &totals.lost,
        "frames",
        report.interrupted,
    ))
}

/// The exit code of a run: 1 when some of its `what` could not be processed or frames were lost
/// to the recordings' damage (each said on stderr), else 130 when it was interrupted, else 0.
pub fn exit_code(failed: u64, lost: &FramesLost, what: &str, interrupted: bool) -> ExitCode {
    if failed > 0 {
        eprintln!("error: {failed} {what} could not be processed (see the events)");
    }
    if lost.failures() > 0 {
        eprintln!(
            "error: {} frames lost to the recordings' damage ({}; see the problems)",
            lost.failures(),
            lost.causes()
        );
    }
    if failed > 0 || lost.failures() > 0 {
        return ExitCode::from(1);
    }
    if interrupted {
        return ExitCode::from(130);
    }
    ExitCode::SUCCESS
}
