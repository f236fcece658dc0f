//! `esd-replay replay`: the main job — stream the recordings, run both models in the worker
//! pool, compare with the ground truth, and log everything to Rerun.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use esd_report::report::{Report, markdown_summary, terminal_tables};
use esd_rerun::{Destination, RerunOptions, RerunSink, Split, VideoMode, VideoOutput, Viewer};

use super::UsageError;
use super::review_args::ReviewArgs;
use super::run_args::{
    RunArgs, config, finish, parse_corruption, prepare, recording_id, run_with_progress, setup,
    stop_flag,
};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    review: ReviewArgs,
    #[command(flatten)]
    deid: super::deid_args::DeidArgs,
    /// The Rerun recording to write (default: beside the first recording, `REC.rrd`).
    #[arg(short, long, value_name = "OUT.rrd", conflicts_with_all = ["spawn", "connect", "serve_web"])]
    output: Option<PathBuf>,
    /// Start a viewer and stream to it (`rerun` on the PATH: `pip install rerun-sdk==0.36.3`).
    #[arg(long, conflicts_with_all = ["connect", "serve_web"])]
    spawn: bool,
    /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL", conflicts_with = "serve_web")]
    connect: Option<String>,
    /// Serve the Rerun web viewer and stream the replay into it, for browsers (see `serve`;
    /// --port, --grpc-port, --bind, --memory-limit); it keeps serving until Ctrl-C.
    #[cfg(feature = "web")]
    #[arg(long)]
    serve_web: bool,
    #[cfg(feature = "web")]
    #[command(flatten)]
    serve: super::serve::ServeArgs,
    /// Pace to the recorded time (optionally faster or slower: --realtime=2), for live sessions.
    #[arg(long, value_name = "SPEED", num_args = 0..=1, default_missing_value = "1", value_parser = super::parse_positive)]
    realtime: Option<f64>,
    /// Log the views of every N-th frame only (metrics and events still for every frame).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    log_every: u32,
    /// Re-encode the logged frames at this scale (e.g. 0.5) to keep long procedures small.
    #[arg(long, value_name = "F", default_value_t = 1.0, value_parser = parse_scale)]
    log_scale: f32,
    /// One `.rrd` per clip, or per window of MINUTES, plus an index `.rrd` of the run's curves
    /// and events (written to OUT.rrd).
    #[arg(long, value_name = "clip|MINUTES", value_parser = Split::parse)]
    split: Option<Split>,
    /// Also log the model inputs as images (`inputs/...`).
    #[arg(long)]
    log_inputs: bool,
    /// Opacity of the confidence overlays.
    #[arg(long, default_value_t = 0.55, value_parser = parse_unit)]
    opacity: f32,
    /// Apply one corruption of the robustness protocol to every frame, NAME:SEVERITY (e.g.
    /// fog:3), to review the models' behaviour under it.
    #[arg(long, value_name = "NAME:SEVERITY", value_parser = parse_corruption)]
    corrupt: Option<(esd_corrupt::Corruption, esd_corrupt::Severity)>,
    /// Seed of the corruption's randomness.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// How the endoscope view is logged: as recorded (H.264 video as a VideoStream, its samples
    /// passed through; JPEG/PNG/raw as images), always H.264 video (compact; what cannot be
    /// passed through is encoded), or always JPEG images.
    #[arg(long, value_parser = super::choice::choice::<VideoMode>(), default_value_t = VideoMode::Auto)]
    video: VideoMode,
    #[command(flatten)]
    encode: super::video::EncodeArgs,
}

fn parse_scale(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("expected a scale in (0, 1], got {s:?}")),
    }
}

fn parse_unit(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("expected a value in [0, 1], got {s:?}")),
    }
}

/// `REC.mcap` → `REC.rrd`.
fn default_output(first: &Path) -> PathBuf {
    first.with_extension("rrd")
}

pub fn run(mut args: Args) -> anyhow::Result<ExitCode> {
    #[cfg(feature = "web")]
    let web = serve_web(&args)?;
    #[cfg(feature = "web")]
    let connect = web
        .as_ref()
        .map(|viewer| viewer.grpc_url().to_owned())
        .or(args.connect.clone());
    #[cfg(not(feature = "web"))]
    let connect = args.connect.clone();
    #[cfg(feature = "web")]
    let web_viewer = web.is_some();
    #[cfg(not(feature = "web"))]
    let web_viewer = false;
    let destination = match (&args.output, args.spawn, &connect) {
        (Some(p), _, _) => Destination::File(p.clone()),
        (None, true, _) => Destination::Spawn,
        (None, false, Some(url)) => Destination::Connect(url.clone()),
        (None, false, None) => Destination::File(default_output(&args.run.select.recordings[0])),
    };
    if args.realtime.is_some() && matches!(destination, Destination::File(_)) {
        eprintln!(
            "note: --realtime paces a live viewer; writing a file it only slows the run down"
        );
    }
    if args.split.is_some() && !matches!(destination, Destination::File(_)) {
        return Err(UsageError(
            "--split writes .rrd files; use it with -o, not --spawn or --connect".into(),
        )
        .into());
    }
    // (before any work: the folder the de-identified copies go to is the output's)
    let recorded = args.run.select.recordings.clone();
    let deidentified = args.deid.replace_recordings(
        &mut args.run.select,
        match &destination {
            Destination::File(path) => Some(
                path.parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .unwrap_or(Path::new(".")),
            ),
            _ => None,
        },
    )?;
    let mut cfg = config(&args.run)?;
    args.review.apply(&mut cfg);
    cfg.realtime = args.realtime;
    cfg.frame.keep_inputs = args.log_inputs;
    cfg.frame.corrupt = args.corrupt.map(|(c, s)| (c, s, args.seed));
    let stem = match &deidentified {
        Some(_) => "deidentified".to_owned(),
        None => recorded[0]
            .file_stem()
            .map_or_else(|| "esd-replay".into(), |s| s.to_string_lossy().into_owned()),
    };
    let recording_name = match args.corrupt {
        Some((c, s)) => format!("{stem} ({} {})", c.name(), s.get()),
        None => stem,
    };
    let mut rr = RerunOptions::new(destination.clone())
        .with_recording_name(recording_name)
        .with_log_every(args.log_every)
        .with_log_scale(args.log_scale)
        .with_overlay_opacity(args.opacity)
        .with_split(args.split)
        .with_episode_gap_s(args.review.episode_gap)
        .with_compare(cfg.compare.is_some())
        .with_dated(deidentified.is_none())
        .with_video(VideoOutput {
            mode: args.video,
            encode: args.encode.options(),
            // Recorded samples pass through only when every recorded frame reaches the sink as
            // recorded.
            passthrough_allowed: args.run.select.every == 1
                && args.corrupt.is_none()
                && args.log_scale == 1.0,
            viewer: if web_viewer {
                Viewer::Web
            } else {
                Viewer::Native
            },
        });
    // Encoding H.264 from images: the workers keep the decoded frame (not decoded twice).
    cfg.frame.keep_rgb = rr.needs_rgb() || args.corrupt.is_some() || args.video == VideoMode::H264;

    let prepared = prepare(cfg)?;
    if args.log_inputs {
        rr = rr.with_log_inputs(prepared.trajectory_card.frames);
    }
    let mut run_setup = setup(&prepared)?;
    if let Some(d) = &deidentified {
        run_setup.recordings = d.names();
    }
    // A file's id is the run's (a catalog's links outlive a re-run); a live viewer's stays the
    // SDK's random one, so that a run streamed again is not added to the last one.
    let id =
        matches!(destination, Destination::File(_)).then(|| recording_id(&run_setup, &recorded));
    if let Some(id) = &id {
        rr = rr.with_recording_id(id.clone());
    }
    let mut sink = RerunSink::open(rr).with_context(|| match &destination {
        Destination::Connect(url) => format!("--connect {url}"),
        _ => "Rerun".to_owned(),
    })?;
    let stop = stop_flag();
    let (totals, frames) =
        run_with_progress(&prepared, "replay", &stop, |r| Ok(sink.log_frame(r)?))?;
    let logged = sink.logged_frames();
    let mut report = args.review.compared(
        &prepared,
        Report::new(run_setup, &totals, frames, args.log_every, Some(logged)),
    );
    report.recording_id = id;
    if let Some(d) = &deidentified {
        let rrd = match &destination {
            Destination::File(path) => Some(path.as_path()),
            _ => None,
        };
        let record = d.write_record(rrd)?;
        report.deidentified = Some(d.note(record.as_deref()));
    }
    if let Some(note) = sink.video_note() {
        eprintln!("note: {note}");
        report.video_note = Some(note.to_owned());
    }
    let problems: Vec<String> = totals
        .problems
        .first
        .iter()
        .map(|p| p.to_string())
        .collect();
    let written = sink.finish(&report, &markdown_summary(&report), &problems)?;
    println!("{}", terminal_tables(&report));
    for path in &written {
        eprintln!("wrote {}", path.display());
    }
    if matches!(destination, Destination::File(_)) && !written.is_empty() {
        eprintln!(
            "open it with: rerun {}",
            written.last().expect("not empty").display()
        );
    }
    let code = finish(&report, &args.run.output, &totals)?;
    #[cfg(feature = "web")]
    if web.is_some() {
        stop.store(false, std::sync::atomic::Ordering::SeqCst);
        super::serve::wait_for_stop(&stop);
    }
    Ok(code)
}

/// With `--serve-web`: the web viewer started (and announced) before the run, for a replay
/// whose logged data a browser can hold.
#[cfg(feature = "web")]
fn serve_web(args: &Args) -> anyhow::Result<Option<esd_rerun::serve::WebViewer>> {
    let options = args.serve.options();
    if !args.serve_web {
        if options != esd_rerun::serve::ServeOptions::default() {
            return Err(UsageError(
                "--port, --grpc-port, --bind and --memory-limit set up --serve-web; add it".into(),
            )
            .into());
        }
        return Ok(None);
    }
    // What the viewer will hold, at most: the recordings' bytes, for the frames logged, at the
    // logged scale (an upper estimate: the logged JPEGs are no larger than the recorded images).
    let recorded_bytes = esd_rerun::serve::file_bytes(&args.run.select.recordings)?;
    let scale = f64::from(args.log_scale);
    let estimate = (recorded_bytes as f64 * scale * scale / f64::from(args.log_every)) as u64;
    options.check_size(estimate, "the replay (an estimate of what it logs)")?;
    let viewer = esd_rerun::serve::WebViewer::start(&options)?;
    super::serve::announce(&viewer, &options);
    Ok(Some(viewer))
}
