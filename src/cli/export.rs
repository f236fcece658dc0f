//! `esd-replay export`: frames and ground-truth maps in the mmseg layout, plus trajectories.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_dataset::{ExportOptions, SplitBy, export_mmseg};
use esd_recording::stream::Recording;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Output folder (`images/`, `annotations/`, `trajectories.json`).
    #[arg(long)]
    out: PathBuf,
    /// Split whole clips (held-out clips, as the paper holds out videos) or single frames.
    #[arg(long, value_parser = super::choice::choice::<SplitBy>(), default_value_t = SplitBy::Clip)]
    split_by: SplitBy,
    /// Share of clips (or frames) for validation.
    #[arg(long, default_value_t = 0.2, value_parser = parse_fraction)]
    val_fraction: f64,
}

fn parse_fraction(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..1.0).contains(&v) => Ok(v),
        _ => Err(format!("expected a fraction in [0, 1), got {s:?}")),
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let recording = Recording::open(&args.select.recordings)?;
    let options = ExportOptions {
        split_by: args.split_by,
        val_fraction: args.val_fraction,
        ..ExportOptions::default()
    };
    let bar = super::progress_bar(0, "export");
    let summary = export_mmseg(
        &recording,
        args.select.assemble_options(),
        &args.out,
        &options,
        |n, total| {
            bar.set_length(total);
            bar.set_position(n)
        },
    )?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} training and {} validation frames to {} (validation clips: {})",
        summary.training,
        summary.validation,
        args.out.display(),
        if summary.validation_clips.is_empty() {
            "-".to_owned()
        } else {
            summary.validation_clips.join(", ")
        }
    );
    super::print_problems(&summary.problems);
    Ok(ExitCode::SUCCESS)
}
