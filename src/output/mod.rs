//! Outputs: files written atomically and named safely, Rerun recordings (layout, blueprints,
//! entity loggers, destinations, the replay sink, the robustness recording), and the report
//! serialisers.

pub mod atomic;
pub mod colormap;
pub mod file_name;
pub mod report;
pub mod rerun;
