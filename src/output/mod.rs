//! Outputs: files written atomically (and, later, Rerun recordings and report serialisers).

pub mod atomic;
