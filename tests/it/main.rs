//! The end-to-end tests of the `esd-replay` binary and of the crates together, in one test
//! binary (each module a concern; `common` holds the shared helpers). Tests of one crate alone
//! live in that crate (`crates/*/tests`).

mod common;

mod backends;
mod bad_input;
mod catalog;
mod clip;
mod dataset;
mod deid_frames;
mod distributed;
mod dump_inputs;
mod entry_points;
mod exit_codes;
mod fixtures;
mod interop;
mod layouts;
mod merge;
mod model;
mod panels;
mod replay;
mod review;
mod serve;
mod source;
mod sweep;
mod synth;
mod video;
