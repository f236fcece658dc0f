//! `esd-replay clip`: arguments, the context from the trajectory card, and dispatch to
//! `recording::clip`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use strum::VariantArray as _;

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
    /// Leave out metadata and attachment records, every channel that plays no role and channel
    /// metadata; shift every time so the clip starts at the Unix epoch; re-encode the payloads with
    /// fixed strings (frame ids); write what was done to CLIP.deid.json beside the clip.
    #[arg(long)]
    deidentify: bool,
    /// With --deidentify: the endoscope's field of view, a PNG of the frames' size whose white
    /// pixels are kept (default: found from the clip's frames, the region bright in most of
    /// them fitted to a circle or rounded rectangle). Every pixel outside it is blacked out.
    #[arg(long, value_name = "FILE.png", requires = "deidentify")]
    mask: Option<PathBuf>,
    /// With --deidentify: frames to replace by black ones, their joint states and tip poses left
    /// out: START-END ranges of seconds from the clip's start (the clip's own times, as its
    /// replay and the out-of-body warnings give them), e.g. 0-1.5,12.2-14.
    #[arg(long, value_name = "S-E[,S-E...]", value_delimiter = ',', value_parser = parse_range_s, requires = "deidentify")]
    blank: Vec<(f64, f64)>,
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
        .with_deidentify(args.deidentify)
        .with_mask(args.mask.clone())
        .with_blank_s(args.blank.clone());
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
        let kept: Vec<&str> = Role::VARIANTS.iter().map(|r| r.name()).collect();
        eprintln!(
            "de-identified: times shifted to start at {} ns (the Unix epoch); payloads \
             re-encoded with frame_id {:?}; no metadata ({}) or attachment ({}) records; \
             channels kept: those playing a role ({}); left out: {}; {} undecodable messages left \
             out; what was done: {}",
            record.epoch_ns,
            record.frame_id,
            record.left_out.metadata_records,
            record.left_out.attachments,
            kept.join(", "),
            if clip.dropped_channels.is_empty() {
                "none".to_owned()
            } else {
                clip.dropped_channels.join(", ")
            },
            record.left_out.undecodable_messages,
            path.display()
        );
        let mask = &record.mask;
        eprintln!(
            "field of view: {} ({}x{}, {} pixels kept{}); every pixel outside it blacked out",
            match mask.source {
                esd_recording::deid::frames::MaskSource::Found => format!(
                    "found from {} frames",
                    mask.frames_sampled.unwrap_or_default()
                ),
                esd_recording::deid::frames::MaskSource::Given => "--mask".to_owned(),
            },
            mask.width_px,
            mask.height_px,
            mask.kept_px,
            mask.geometry
                .map(|g| format!(", {}", describe(&g)))
                .unwrap_or_default()
        );
        if !record.blanked.frames_s.is_empty() || !args.blank.is_empty() {
            eprintln!(
                "blanked: {} frames, {} joint state and tip pose messages left out",
                record.blanked.frames_s.len(),
                record.blanked.kinematics_messages_left_out
            );
        }
        for (from, to, n) in flagged_runs(&record.out_of_body.frames) {
            eprintln!(
                "warning: {n} frames from {from:.3} s to {to:.3} s (seconds from the clip's start) \
                 look out of the body ({}); not blanked: --blank {from:.3}-{to:.3} blanks them",
                esd_recording::deid::frames::OUT_OF_BODY_RULE
            );
        }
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

/// `START-END`, seconds (a `--blank` range).
pub(super) fn parse_range_s(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once('-')
        .ok_or_else(|| format!("{s:?}: a range is START-END, in seconds"))?;
    let seconds = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("{s:?}: {v:?} is not a number of seconds >= 0"))
    };
    let (a, b) = (seconds(a)?, seconds(b)?);
    if a > b {
        return Err(format!("{s:?}: START after END"));
    }
    Ok((a, b))
}

/// The flagged frames in runs of consecutive frames: (first, last time, frames).
fn flagged_runs(frames: &[esd_recording::deid::frames::FlaggedFrame]) -> Vec<(f64, f64, usize)> {
    let mut runs: Vec<(f64, f64, usize, u64)> = Vec::new();
    for f in frames {
        match runs.last_mut() {
            Some(run) if run.3 + 1 == f.frame => {
                run.1 = f.t_s;
                run.2 += 1;
                run.3 = f.frame;
            }
            _ => runs.push((f.t_s, f.t_s, 1, f.frame)),
        }
    }
    runs.into_iter().map(|(a, b, n, _)| (a, b, n)).collect()
}

fn describe(fov: &esd_recording::deid::fov::FieldOfView) -> String {
    use esd_recording::deid::fov::FieldOfView as F;
    match *fov {
        F::Circle {
            cx_px,
            cy_px,
            radius_px,
        } => format!("a circle at ({cx_px:.1}, {cy_px:.1}) px of radius {radius_px:.1} px"),
        F::RoundedRect {
            left_px,
            top_px,
            right_px,
            bottom_px,
            corner_radius_px,
        } => format!(
            "a rounded rectangle ({left_px:.0}, {top_px:.0})-({right_px:.0}, {bottom_px:.0}) px, \
             corners of radius {corner_radius_px:.1} px"
        ),
    }
}
