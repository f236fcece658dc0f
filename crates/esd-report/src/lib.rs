//! esd-report: what a run leaves besides its Rerun recording — the report (JSON, CSV, markdown,
//! the terminal tables), the robustness table's documents, the models' inputs as `.npy`, and the
//! dataset merged from many reports; one table model and one set of output options for all of
//! them. No Rerun here (docs/design.md#crates).

pub mod error;
pub mod export;
pub mod merge;
pub mod npy_inputs;
pub mod report;
pub mod robustness;
pub mod table;

pub use error::{Error, Result};
pub use export::{Export, OutputOptions};
