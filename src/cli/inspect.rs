//! `esd-replay inspect`: arguments and dispatch to `recording::inspect`.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_recording::inspect::{inspect, render_text};
use esd_recording::stream::Recording;

#[derive(clap::Args)]
pub struct Args {
    /// The recording.
    recording: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let recording = Recording::open(&[&args.recording])?;
    let report = inspect(&recording)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", render_text(&report));
    }
    Ok(ExitCode::SUCCESS)
}
