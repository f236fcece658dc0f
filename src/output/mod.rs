//! Outputs: files written atomically, Rerun recordings (layout, blueprint, destinations), and the
//! report serialisers.

pub mod atomic;
pub mod colormap;
pub mod report;
pub mod rerun;
