//! `esd-replay robustness`: the paper's Table I protocol — every annotated frame under the 13
//! corruptions at 5 severities, both models, metrics against the ground truth.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use esd_replay::corrupt::{parse_list, parse_severities};
use esd_replay::output::rerun::{RobustnessRecording, condition_path, encode_jpeg};
use esd_replay::robustness::{ConditionResult, RobustnessOptions, RobustnessTable};

use super::UsageError;
use super::run_args::{RunArgs, config, prepare, stop_flag};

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
    /// Write the table (per corruption and severity) as JSON.
    #[arg(long, value_name = "F.json")]
    json: Option<PathBuf>,
    /// Write the per-corruption, per-severity means as CSV.
    #[arg(long, value_name = "F.csv")]
    csv: Option<PathBuf>,
    /// Write the table as markdown.
    #[arg(long, value_name = "F.md")]
    markdown: Option<PathBuf>,
    /// Also log the corrupted frames with their predictions and the MAE by severity to Rerun.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let options = RobustnessOptions {
        corruptions: parse_list(&args.corruptions)
            .map_err(|e| UsageError(format!("--corruptions: {e}")))?,
        severities: parse_severities(&args.severities)
            .map_err(|e| UsageError(format!("--severities: {e}")))?,
        seed: args.seed,
    };
    let mut cfg = config(&args.run)?;
    cfg.frame.keep_rgb = args.rrd.is_some();
    let prepared = prepare(cfg)?;
    let conditions = options.conditions();
    let rrd = match &args.rrd {
        Some(p) => Some(RobustnessRecording::create(
            p,
            &options.corruptions,
            &options.severities,
        )?),
        None => None,
    };
    let keep_jpeg = rrd.is_some();
    let stop = stop_flag();
    let bar = super::progress_bar(0, "robustness");
    let started = Instant::now();
    let mut results: Vec<ConditionResult> = Vec::new();
    let mut failed = 0u64;
    let outcome = prepared.run_frames(
        &stop,
        |_| {},
        |f| f.annotation.is_some() || f.gt_confidence.is_some(),
        |p, frame| {
            conditions
                .iter()
                .map(|c| {
                    let mut result =
                        p.process_with(frame.clone(), c.map(|(c, s)| (c, s, options.seed)), false);
                    let jpeg = if keep_jpeg {
                        result
                            .rgb
                            .take()
                            .and_then(|rgb| encode_jpeg(&rgb, 0.5).ok())
                    } else {
                        None
                    };
                    (
                        ConditionResult {
                            condition: *c,
                            result,
                        },
                        jpeg,
                    )
                })
                .collect::<Vec<_>>()
        },
        |frame_results| {
            for (r, jpeg) in frame_results {
                failed += u64::from(r.result.failed());
                if let Some(rec) = &rrd {
                    rec.log(&condition_path(r.condition), &r.result, jpeg.as_ref())?;
                }
                results.push(ConditionResult {
                    condition: r.condition,
                    result: strip(r.result),
                });
            }
            bar.inc(1);
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    let table = RobustnessTable::build(&results, &options, started.elapsed().as_secs_f64());
    println!("{}", table.terminal());
    if let Some(p) = &args.json {
        super::write_text(p, &table.to_json())?;
    }
    if let Some(p) = &args.csv {
        super::write_text(p, &table.csv())?;
    }
    if let Some(p) = &args.markdown {
        super::write_text(p, &table.markdown())?;
    }
    if let Some(rec) = rrd
        && let Some(p) = rec.finish(&table)?
    {
        eprintln!("wrote {}", p.display());
    }
    super::print_problems(&outcome.problems);
    eprintln!(
        "{} annotated frames x {} conditions in {:.1} s on {} ({} workers)",
        table.frames,
        conditions.len(),
        table.elapsed_s,
        prepared.engine.name(),
        prepared.config.workers
    );
    if failed > 0 {
        eprintln!("error: {failed} frame runs could not be processed");
        return Ok(ExitCode::from(1));
    }
    if outcome.pool.stopped {
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

/// Keeps only what the table needs (the metrics), so memory does not grow with the maps.
fn strip(mut r: esd_replay::pipeline::FrameResult) -> esd_replay::pipeline::FrameResult {
    r.confidence = None;
    r.gt_map = None;
    r.rgb = None;
    r.inputs = None;
    r
}
