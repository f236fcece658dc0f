//! `esd-replay robustness`: parses the protocol's options, runs it (`esd_pipeline::robustness`)
//! with a progress bar, prints and writes the table, and logs the conditions to Rerun with
//! `--rrd`.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_corrupt::{parse_list, parse_severities};
use esd_pipeline::robustness::RobustnessOptions;
use esd_report::Export as _;
use esd_rerun::RobustnessRecording;

use super::UsageError;
use super::run_args::{RunArgs, config, exit_code, prepare, stop_flag};

/// The scale of the corrupted frames in the `--rrd` recording.
const RRD_FRAME_SCALE: f32 = 0.5;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// `all`, or a comma-separated list (gaussian_noise, shot_noise, impulse_noise,
    /// speckle_noise, defocus_blur, motion_blur, zoom_blur, fog, brightness, contrast,
    /// elastic_transform, pixelate, jpeg_compression).
    #[arg(long, default_value = "all")]
    corruptions: String,
    /// Severities: a range (1-5), a list (1,3,5) or one.
    #[arg(long, default_value = "1-5")]
    severities: String,
    /// Seed of the random corruptions (the same seed gives the same table).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also log the corrupted frames with their predictions and the MAE by severity to Rerun.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let options = RobustnessOptions::new(
        parse_list(&args.corruptions).map_err(|e| UsageError(format!("--corruptions: {e}")))?,
        parse_severities(&args.severities).map_err(|e| UsageError(format!("--severities: {e}")))?,
    )
    .with_seed(args.seed)
    .with_keep_frames(args.rrd.is_some().then_some(RRD_FRAME_SCALE));
    let mut cfg = config(&args.run)?;
    options.configure(&mut cfg);
    let prepared = prepare(cfg)?;
    let mut rrd = args
        .rrd
        .as_deref()
        .map(|p| RobustnessRecording::create(p, &options.corruptions, &options.severities))
        .transpose()?;
    let stop = stop_flag();
    let bar = super::progress_bar(0, "robustness");
    let run =
        esd_pipeline::robustness::run::<anyhow::Error>(&prepared, &options, &stop, |frames| {
            if let Some(rec) = &mut rrd {
                for f in frames {
                    rec.log(f)?;
                }
            }
            bar.inc(1);
            Ok(())
        })?;
    bar.finish_and_clear();
    let table = &run.table;
    println!("{}", table.terminal());
    args.run.output.checked()?.write(table)?;
    if let Some(rec) = rrd
        && let Some(p) = rec.finish(table)?
    {
        eprintln!("wrote {}", p.display());
    }
    super::print_problems(&run.outcome.problems);
    eprintln!(
        "{} annotated frames x {} conditions in {:.1} s on {} ({} workers)",
        table.frames,
        options.conditions().len(),
        table.elapsed_s,
        prepared.engine.name(),
        prepared.config.workers
    );
    Ok(exit_code(
        run.failed,
        &run.outcome.lost,
        "frame runs",
        run.outcome.pool.stopped,
    ))
}
