//! `esd-replay import`: datasets on disk into recordings.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_core::atomic::AtomicFile;
use esd_dataset::{ImportOptions, import_etsm};
use esd_recording::profile::WireEncoding;

#[derive(clap::Subcommand)]
pub enum Format {
    /// The published ETSM layout: images + confidence PNGs (mmseg folders), optional trajectories.json.
    Etsm(EtsmArgs),
}

#[derive(clap::Args)]
pub struct EtsmArgs {
    /// The dataset folder.
    dir: PathBuf,
    /// Output MCAP file.
    #[arg(short, long)]
    output: PathBuf,
    /// Frame rate for timestamps where trajectories.json gives none.
    #[arg(long, default_value = "1", value_parser = super::parse_positive)]
    fps: f64,
    /// Message encoding of the recording.
    #[arg(long, value_parser = super::choice::choice::<WireEncoding>(), default_value_t = WireEncoding::Protobuf)]
    encoding: WireEncoding,
}

pub fn run(format: Format) -> anyhow::Result<ExitCode> {
    let Format::Etsm(args) = format;
    if args.fps > 1e9 {
        return Err(super::UsageError(format!(
            "--fps {}: at most 1e9 (timestamps are nanoseconds)",
            args.fps
        ))
        .into());
    }
    let out = AtomicFile::create(&args.output)?;
    let options = ImportOptions {
        encoding: args.encoding,
        fps: args.fps,
    };
    let (writer, summary) = import_etsm(&args.dir, out.writer()?, &options)?;
    let path = out.commit(writer)?;
    eprintln!(
        "wrote {}: {} frames, {} confidence maps, {} annotations",
        path.display(),
        summary.frames,
        summary.confidence_maps,
        summary.annotations
    );
    for s in &summary.skipped {
        eprintln!("  skipped {s}");
    }
    Ok(ExitCode::SUCCESS)
}
