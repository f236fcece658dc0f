//! `esd-replay eval`: both models on every selected frame, metrics against the ground truth per
//! frame, per clip and over the run (the paper's units), no Rerun output.

use std::path::PathBuf;
use std::process::ExitCode;

use esd_report::npy_inputs::InputDump;
use esd_report::report::{Report, frames_table, terminal_tables};

use super::review_args::ReviewArgs;
use super::run_args::{RunArgs, config, finish, prepare, run_with_progress, setup, stop_flag};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    review: ReviewArgs,
    /// Also print the per-frame table (frames with a ground truth).
    #[arg(long)]
    per_frame: bool,
    /// Write every frame's model inputs, normalised as the models see them, as `.npy` files:
    /// DIR/confidence/NNNNNN.npy and DIR/trajectory/NNNNNN.npy (context frames included); the
    /// calibration set of `training/quantize.py`.
    #[arg(long, value_name = "DIR")]
    dump_inputs: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut cfg = config(&args.run)?;
    args.review.apply(&mut cfg);
    cfg.frame.keep_inputs = args.dump_inputs.is_some();
    let prepared = prepare(cfg)?;
    let dump = match &args.dump_inputs {
        Some(dir) => Some(InputDump::create(
            dir,
            &prepared.trajectory_card,
            &prepared.confidence_card,
        )?),
        None => None,
    };
    let stop = stop_flag();
    let (totals, frames) = run_with_progress(&prepared, "eval", &stop, |r| match &dump {
        Some(d) => Ok(d.write(r)?),
        None => Ok(()),
    })?;
    let report = args.review.compared(
        &prepared,
        Report::new(setup(&prepared)?, &totals, frames, 1, None),
    );
    if args.per_frame {
        println!("{}", frames_table(&report));
    }
    println!("{}", terminal_tables(&report));
    finish(&report, &args.run.output, &totals)
}
