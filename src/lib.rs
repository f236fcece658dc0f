//! esd-replay: replay robot-assisted ESD recordings, infer, compare with ground truth, log to Rerun.
//!
//! The library does the work; the binary (`src/main.rs`, `src/cli/`) only parses and dispatches.

pub mod annotation;
pub mod corrupt;
pub mod dataset;
pub mod error;
pub mod ground_truth;
pub mod metrics;
pub mod model;
pub mod output;
pub mod pipeline;
pub mod recording;
pub mod robustness;

pub use error::{Error, Result};
