//! Datasets on disk: ground-truth map export, the mmseg layout the paper's code trains on, and
//! import of the published ETSM layout into a recording.

pub mod error;
mod export;
mod import;

pub use error::{Error, Result};

pub use export::{ExportOptions, ExportSummary, GtExportSummary, SplitBy, export_gt, export_mmseg};
pub use import::{ImportOptions, ImportSummary, import_etsm};
