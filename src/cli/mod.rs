//! The command line: clap definitions and dispatch, one module per subcommand.

mod choice;
mod clip;
mod deid_args;
mod eval;
mod exit;
mod export;
mod gt;
mod import;
mod inspect;
mod merge;
mod options_json;
mod output_args;
mod replay;
mod review_args;
mod robustness;
mod run_args;
mod select;
#[cfg(feature = "web")]
mod serve;
mod synth;
mod video;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Replays robot-assisted ESD recordings (MCAP): dissection-trajectory and safety-margin
/// confidence models on every frame, ground truth and error curves, into Rerun recordings.
/// `--version`: the version and the video decoders this build has (docs/design.md#video-decoders).
static VERSION: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    format!(
        "{}; video decoders: {}",
        env!("CARGO_PKG_VERSION"),
        esd_recording::video::decoders_built_in()
    )
});

#[derive(Parser)]
#[command(
    name = "esd-replay",
    version = VERSION.as_str(),
    about,
    max_term_width = 100,
    args_override_self = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: run both models on every frame, compare with the ground truth, log to Rerun.
    Replay(Box<replay::Args>),
    /// Metrics only (per frame, per clip, run; the paper's units), no Rerun output.
    Eval(Box<eval::Args>),
    /// The paper's robustness protocol: 13 corruptions x 5 severities on every annotated frame.
    Robustness(Box<robustness::Args>),
    /// Write a synthetic but realistic ESD recording (the demo and test data).
    Synth(synth::Args),
    /// Describe a recording: channels, schemas, counts, time range, images, annotations, roles.
    Inspect(inspect::Args),
    /// Ground-truth confidence maps (the paper's angular-difference algorithm) as 8-bit PNGs.
    Gt(gt::Args),
    /// Frames and ground-truth maps in the mmseg layout the paper's code trains on.
    Export(export::Args),
    /// The Rerun web viewer with recordings (`.rrd`), for a room of trainees with browsers.
    #[cfg(feature = "web")]
    Serve(serve::Args),
    /// A teaching clip: a window of a recording with its context and annotations, as a valid
    /// recording (optionally de-identified).
    Clip(clip::Args),
    /// The dataset view of many reports: per recording, per clip and overall, exact.
    Merge(merge::Args),
    /// Datasets on disk into a recording.
    #[command(subcommand)]
    Import(import::Format),
    /// Every command and option as JSON, from this definition (for the option sweep test).
    #[command(hide = true)]
    OptionsJson,
}

/// A bad argument found after parsing (exit code 2, like clap's own usage errors).
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Replay(args) => replay::run(*args),
        Command::Eval(args) => eval::run(*args),
        Command::Robustness(args) => robustness::run(*args),
        Command::Synth(args) => synth::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Gt(args) => gt::run(args),
        Command::Export(args) => export::run(args),
        Command::Import(format) => import::run(format),
        Command::Merge(args) => merge::run(args),
        Command::Clip(args) => clip::run(args),
        #[cfg(feature = "web")]
        Command::Serve(args) => serve::run(args),
        Command::OptionsJson => options_json::run(),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit::class_of(&e).code())
        }
    }
}

/// Parses `WxH` (e.g. `1300x1024`); both sides at least 1.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got {s:?}"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("expected WIDTHxHEIGHT, got {s:?}"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 {
        return Err(format!("width and height must be positive, got {s:?}"));
    }
    Ok((w, h))
}

/// Parses a positive, finite number.
pub fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number, got {s:?}")),
    }
}

/// Parses a non-negative, finite number (thresholds: 0 is valid).
pub fn parse_non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("expected a number >= 0, got {s:?}")),
    }
}

/// Prints the problems met while reading: a count per kind, then the first occurrences.
pub fn print_problems(problems: &esd_recording::source::problems::ProblemLog) {
    if problems.is_empty() {
        return;
    }
    eprintln!("problems while reading:");
    for (kind, n) in &problems.counts {
        eprintln!("  {n:>6} {kind:?}");
    }
    for p in &problems.first {
        eprintln!("  - {p}");
    }
}

/// A progress bar on a terminal, nothing when stderr is not one.
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{what} {{bar:40}} {{pos}}/{{len}} frames  {{per_sec}}  ETA {{eta}}"
    )) {
        bar.set_style(style);
    }
    bar
}
