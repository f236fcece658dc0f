//! `esd-replay merge`: the dataset view of many per-recording reports (`eval --json`,
//! `replay --report`: per recording, per clip and overall; `robustness --json`: one table),
//! exact from the per-frame values.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_core::metrics::Metric;
use esd_report::Error;
use esd_report::Export as _;
use esd_report::merge::{AnyReport, Failure, MergeOptions, Merged};

use super::UsageError;

#[derive(clap::Args)]
pub struct Args {
    /// Reports of `eval --json` or `replay --report`, one per recording (or procedure); or
    /// tables of `robustness --json` (of the same corruptions, severities and seed), not mixed.
    #[arg(required = true, value_name = "REPORT.json")]
    reports: Vec<PathBuf>,
    /// The dataset (per recording, per clip, overall, failures; robustness: the merged table)
    /// as JSON, CSV (one row per scope and metric; robustness: per corruption and severity) and
    /// markdown.
    #[command(flatten)]
    output: super::output_args::OutputArgs,
    /// Procedures that gave no report, listed among the failures: a JSON list of
    /// `{"source": ..., "recordings": [...], "error": ...}` (what `esd-replay-ray` writes).
    #[arg(long, value_name = "F.json")]
    failures: Option<PathBuf>,
    /// The metric the worst frames are ranked by.
    #[arg(long, default_value_t = Metric::Ade128)]
    worst_by: Metric,
    /// How many worst frames to list.
    #[arg(long, value_name = "K", default_value_t = 10)]
    worst: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let output = args.output.checked()?;
    let mut failures: Vec<Failure> = match &args.failures {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| UsageError(format!("--failures {}: {e}", path.display())))?;
            serde_json::from_str(&text).map_err(|e| {
                UsageError(format!(
                    "--failures {}: expected a JSON list of {{source, recordings, error}}: {e}",
                    path.display()
                ))
            })?
        }
        None => Vec::new(),
    };
    let mut reports = Vec::new();
    for path in &args.reports {
        match AnyReport::read(path) {
            Ok(r) => reports.push(r),
            Err(e) => failures.push(Failure {
                source: path.display().to_string(),
                recordings: Vec::new(),
                // The source names the report already.
                error: match e {
                    Error::Report { message, .. } => message,
                    e => e.to_string(),
                },
            }),
        }
    }
    let options = MergeOptions::default()
        .with_worst_by(args.worst_by)
        .with_worst_k(args.worst);
    let dataset = Merged::build(reports, failures, options)?;
    println!("{}", dataset.terminal());
    output.write(&dataset)?;
    if !dataset.failures().is_empty() {
        eprintln!(
            "error: {} of the dataset's recordings or reports failed (listed above)",
            dataset.failures().len()
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
