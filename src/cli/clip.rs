//! `esd-replay clip`: arguments, the context from the trajectory card, and dispatch to
//! `recording::clip`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use esd_model::ModelPaths;
use esd_model::card::ModelCard;
use esd_pipeline::Processor;
use esd_recording::assemble::TimeBound;
use esd_recording::clip::{ClipOptions, write_clip};
use esd_recording::profile::Role;

#[derive(clap::Args)]
pub struct Args {
    /// The recording to cut the clip from.
    recording: PathBuf,
    /// The clip's first frame: seconds from the recording start, or absolute nanoseconds.
    #[arg(long, value_parser = TimeBound::parse)]
    start: TimeBound,
    /// The clip's last frame: seconds from the recording start, or absolute nanoseconds.
    #[arg(long, value_parser = TimeBound::parse)]
    end: TimeBound,
    /// The clip to write (MCAP).
    #[arg(short, long, value_name = "CLIP.mcap")]
    output: PathBuf,
    /// Seconds of recording kept before --start for the trajectory model's context (default:
    /// what the trajectory card of --models looks back).
    #[arg(long, value_name = "S", value_parser = super::parse_non_negative)]
    context: Option<f64>,
    /// Folder whose `trajectory.json` card gives the default --context (default: `models/`).
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    #[command(flatten)]
    deid: super::deid_args::DeidArgs,
    /// Topic overrides, ROLE=TOPIC (which channels play the roles; see `replay --help`).
    #[arg(long, value_delimiter = ',', value_parser = super::select::parse_topic)]
    topics: Vec<(Role, String)>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // refused before any work if it cannot be written (dropped uncommitted: nothing is left)
    esd_core::atomic::AtomicFile::create(&args.output)?;
    let context_s = match args.context {
        Some(s) => s,
        None => {
            let dir = args
                .models
                .clone()
                .unwrap_or_else(super::run_args::default_models_dir);
            let card_path = ModelPaths::in_dir(&dir).trajectory;
            match ModelCard::load(&card_path)? {
                ModelCard::Trajectory(card) => Processor::context_offsets_s(&card)
                    .into_iter()
                    .fold(0.0, f64::max),
                ModelCard::Confidence(_) => {
                    return Err(super::UsageError(format!(
                        "--models {}: {} is a confidence card, not a trajectory card",
                        dir.display(),
                        card_path.display()
                    ))
                    .into());
                }
            }
        }
    };
    let options = ClipOptions::new(args.start, args.end)
        .with_context_s(context_s)
        .with_topics(args.topics.iter().cloned().collect::<BTreeMap<_, _>>())
        .with_deidentify(args.deid.deidentify)
        .with_mask(args.deid.mask.clone())
        .with_blank_s(args.deid.blank.clone());
    let clip = write_clip(&args.recording, &args.output, &options)?;
    super::print_problems(&clip.problems);
    // Times as seconds from the clip's start (to the nanosecond: what `--start`/`--end` of a replay
    // of the clip take); the recorded ones only for a clip that keeps them.
    let (start_s, end_s) = (
        clip.clip_relative_s(clip.start_ns),
        clip.clip_relative_s(clip.end_ns),
    );
    eprintln!(
        "wrote {}: {} messages from {start_s:.3} s before --start to --end; {} annotations",
        clip.path.display(),
        clip.messages,
        clip.annotations,
    );
    for (topic, from_ns) in &clip.video_starts {
        eprintln!(
            "video {topic}: from its keyframe {:.3} s before --start (the samples after it \
             decode without the ones before the clip)",
            clip.start_ns.saturating_sub(*from_ns) as f64 / 1e9
        );
    }
    if !clip.carried.is_empty() {
        eprintln!(
            "carried to the clip's start: the latest message of {}",
            clip.carried.join(", ")
        );
    }
    if let Some((path, record)) = &clip.deid {
        super::deid_args::print_record(record, &clip.dropped_channels, Some(path));
    } else {
        eprintln!(
            "copied {} metadata and {} attachment records",
            clip.metadata, clip.attachments
        );
    }
    let recorded = if clip.deid.is_some() {
        String::new()
    } else {
        format!(
            "; recorded log times {} to {} ns",
            clip.start_ns, clip.end_ns
        )
    };
    eprintln!(
        "replay its frames with --start {start_s:.9} --end {end_s:.9} (seconds from the clip's \
         start{recorded}): the clip's first {start_s:.3} s is context"
    );
    Ok(ExitCode::SUCCESS)
}
