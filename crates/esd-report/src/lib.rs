//! esd-report: what a run leaves besides its Rerun recording — the report (JSON, CSV, markdown,
//! the terminal tables), the models' inputs as `.npy`, and the dataset merged from many reports.
//! No Rerun here (docs/design.md#crates).

pub mod error;
pub mod merge;
pub mod npy_inputs;
pub mod report;

pub use error::{Error, Result};
