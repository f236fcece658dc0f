//! esd-core: what every other crate of esd-replay builds on, with no heavy dependency — the
//! expert annotations, the ground-truth algorithm, the metrics, the A/B statistics, the worker
//! pool, the CPU clock and atomic output files (docs/design.md#crates).

pub mod annotation;
pub mod atomic;
pub mod colormap;
pub mod cpu_clock;
pub mod digest;
pub mod error;
pub mod file_name;
pub mod ground_truth;
pub mod metrics;
pub mod pool;
pub mod stats;

pub use error::{Error, ExitClass, Result};
