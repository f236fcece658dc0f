//! Outputs: files written atomically and named safely, Rerun recordings (layout, blueprints,
//! entity loggers, destinations, the replay sink, the robustness recording), the report
//! serialisers, and the dataset merged from many reports.

pub mod atomic;
pub mod colormap;
pub mod file_name;
pub mod merge;
pub mod npy_inputs;
pub mod report;
pub mod rerun;
#[cfg(feature = "web")]
pub mod serve;
