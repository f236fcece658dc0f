//! `esd-replay synth`: arguments and dispatch to `recording::synth`.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_core::atomic::AtomicFile;
use esd_core::pool::default_workers;
use esd_recording::profile::WireEncoding;
use esd_synth::{MonitorShape, SynthOptions, synthesize};

#[derive(clap::Args)]
pub struct Args {
    /// Output MCAP file.
    #[arg(short, long)]
    output: PathBuf,
    /// Number of endoscope frames.
    #[arg(long, default_value_t = 300)]
    frames: u32,
    /// Frame rate (frames per second).
    #[arg(long, default_value = "10", value_parser = super::parse_positive)]
    fps: f64,
    /// Seed: the same seed gives the same file, byte for byte.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frame size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1300x1024", value_parser = super::parse_size)]
    size: (u32, u32),
    /// Message encoding of the recording.
    #[arg(long, value_parser = super::choice::choice::<WireEncoding>(), default_value_t = WireEncoding::Protobuf)]
    encoding: WireEncoding,
    /// Seconds between annotated frames (0: none).
    #[arg(long, default_value_t = 1.0)]
    annotate_every: f64,
    /// JPEG quality of the frames (1-100).
    #[arg(long, default_value_t = 75, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: u8,
    /// Threads rendering frames (default: one per core); the file is the same for any number.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    workers: Option<u16>,
    /// How the frames are written: JPEG images, or one H.264 video stream (`CompressedVideo` on
    /// /endoscope/video; not with --encoding ros1).
    #[arg(long, value_enum, default_value_t = FramesFormat::Jpeg)]
    video: FramesFormat,
    #[command(flatten)]
    encode: super::video::EncodeArgs,
    /// Frame the lens's image as an endoscopy monitor shows it: this field of view at the right,
    /// black around it, a patient's name, ID, birth date and the exam's date and time written
    /// in the bar at its left (test data for `clip --deidentify`); --json gives its geometry.
    #[arg(long, value_enum)]
    monitor: Option<MonitorArg>,
    /// Frames from outside the body (a grey room with skin-coloured blobs instead of tissue):
    /// START-END ranges of seconds from the recording's start, e.g. 0-1,7.5-8.
    #[arg(long, value_name = "S-E[,S-E...]", value_delimiter = ',', value_parser = super::deid_args::parse_range_s)]
    out_of_body: Vec<(f64, f64)>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MonitorArg {
    Circle,
    RoundedRect,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FramesFormat {
    Jpeg,
    H264,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let options = SynthOptions::default()
        .with_frames(args.frames)
        .with_fps(args.fps)
        .with_seed(args.seed)
        .with_size(args.size.0, args.size.1)
        .with_encoding(args.encoding)
        .with_annotate_every_s(args.annotate_every)
        .with_jpeg_quality(args.jpeg_quality)
        .with_workers(args.workers.map_or_else(default_workers, usize::from))
        .with_video((args.video == FramesFormat::H264).then(|| args.encode.options()))
        .with_monitor(args.monitor.map(|m| match m {
            MonitorArg::Circle => MonitorShape::Circle,
            MonitorArg::RoundedRect => MonitorShape::RoundedRect,
        }))
        .with_out_of_body_s(args.out_of_body.clone());
    options.validate()?;
    let out = AtomicFile::create(&args.output)?;
    let bar = super::progress_bar(u64::from(args.frames), "synth");
    let (writer, summary) =
        synthesize(&options, out.writer()?, |n| bar.set_position(u64::from(n)))?;
    bar.finish_and_clear();
    let path = out.commit(writer)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "wrote {}: {} frames ({}x{}, {} fps, {:?}), {} annotated, {} clips",
            path.display(),
            summary.frames,
            options.width,
            options.height,
            options.fps,
            options.encoding,
            summary.annotations,
            summary.clips
        );
    }
    Ok(ExitCode::SUCCESS)
}
