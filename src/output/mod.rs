//! Outputs: files written atomically, Rerun recordings (layout, blueprint, destinations), the
//! report serialisers, and the dataset merged from many reports.

pub mod atomic;
pub mod colormap;
pub mod merge;
pub mod report;
pub mod rerun;
