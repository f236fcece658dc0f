//! `esd-replay gt`: ground-truth confidence maps as 8-bit PNGs.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_core::ground_truth::GtOptions;
use esd_dataset::export_gt;
use esd_recording::stream::Recording;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Folder for `<image_timestamp_ns>.png`, one per annotated frame.
    #[arg(long)]
    export: PathBuf,
    /// Map size WIDTHxHEIGHT (the annotation is scaled); default: each frame's size.
    #[arg(long, value_parser = super::parse_size)]
    resolution: Option<(u32, u32)>,
    /// The paper's distance threshold: candidates within KAPPA x the distance to the margin.
    #[arg(long, default_value_t = 2.0, value_parser = super::parse_positive)]
    kappa: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let recording = Recording::open(&args.select.recordings)?;
    let bar = super::progress_bar(0, "gt");
    let summary = export_gt(
        &recording,
        args.select.assemble_options(),
        &args.export,
        args.resolution,
        &GtOptions::default().with_kappa(args.kappa),
        |n, total| {
            bar.set_length(total);
            bar.set_position(n)
        },
    )?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} ground-truth maps ({}x{}) to {}",
        summary.maps,
        summary.width,
        summary.height,
        args.export.display()
    );
    super::print_problems(&summary.problems);
    Ok(ExitCode::SUCCESS)
}
