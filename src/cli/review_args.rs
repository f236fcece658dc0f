//! The review options of `replay` and `eval`: how events join into episodes, and the A/B
//! comparison with a second model pair (its models, the regression thresholds).

use std::path::PathBuf;

use esd_model::ModelPaths;
use esd_pipeline::compare::Thresholds;
use esd_pipeline::{DEFAULT_EPISODE_GAP_S, Prepared, RunConfig};
use esd_report::report::Report;

#[derive(clap::Args, Debug, Clone)]
pub struct ReviewArgs {
    /// Frames of a condition seen on every frame (tip confidence, failures) at most S seconds
    /// apart join one episode (annotated-only conditions join over consecutive annotated frames).
    #[arg(long, value_name = "S", default_value_t = DEFAULT_EPISODE_GAP_S, value_parser = super::parse_non_negative)]
    pub episode_gap: f64,
    /// A/B: a second models folder (model pair B), run on every frame beside the models (A).
    #[arg(long, value_name = "DIR")]
    pub compare_models: Option<PathBuf>,
    /// A/B: model B's trajectory model (its card `NAME.json` beside it); the rest of B is A's
    /// (or --compare-models).
    #[arg(long, value_name = "F")]
    pub compare_trajectory_model: Option<PathBuf>,
    /// A/B: model B's confidence model (its card `NAME.json` beside it).
    #[arg(long, value_name = "F")]
    pub compare_confidence_model: Option<PathBuf>,
    /// A/B: a frame (and a clip's mean) where B's ADE (128 x 128 pixels) is worse than A's by
    /// more than PX is a regression.
    #[arg(long, value_name = "PX", default_value_t = 1.0, value_parser = super::parse_non_negative)]
    pub regression_ade: f64,
    /// A/B: a frame (and a clip's mean) where B's confidence MAE (0..255) is worse than A's by
    /// more than V is a regression.
    #[arg(long, value_name = "V", default_value_t = 1.0, value_parser = super::parse_non_negative)]
    pub regression_mae: f64,
}

impl ReviewArgs {
    /// Sets the run's review options: the episode gap, and model pair B (A's models with the
    /// `--compare-*` ones in their place) when any `--compare-*` is given.
    pub fn apply(&self, cfg: &mut RunConfig) {
        cfg.episode_gap_s = self.episode_gap;
        let any = self.compare_models.is_some()
            || self.compare_trajectory_model.is_some()
            || self.compare_confidence_model.is_some();
        if any {
            let mut b = match &self.compare_models {
                Some(dir) => ModelPaths::in_dir(dir),
                None => cfg.models.clone(),
            };
            if let Some(t) = &self.compare_trajectory_model {
                b.trajectory = ModelPaths::card_of(t);
            }
            if let Some(c) = &self.compare_confidence_model {
                b.confidence = ModelPaths::card_of(c);
            }
            cfg.compare = Some(b);
        }
    }

    /// The report with the A/B comparison, when the run compared.
    pub fn compared(&self, prepared: &Prepared, report: Report) -> Report {
        match &prepared.compare_names {
            Some(names) => report.with_comparison(
                Thresholds {
                    regression_ade: self.regression_ade,
                    regression_mae: self.regression_mae,
                },
                names.clone(),
            ),
            None => report,
        }
    }
}
