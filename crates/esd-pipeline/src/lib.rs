//! The replay pipeline: a reader thread, a bounded channel, N workers, a reorder buffer and one
//! ordered sink. Memory is bounded by the frames in flight, never by the recording's length.

pub mod compare;
pub mod episodes;
pub mod error;
pub mod frame;
pub mod robustness;
mod run;

pub use error::{Error, Result};

pub use episodes::{DEFAULT_EPISODE_GAP_S, Episode, EpisodeTracker};
pub use frame::{Event, EventKind, FrameOptions, FrameResult, Processor, StageTimes};
pub use run::{Prepared, RunConfig, RunOutcome, RunTotals};
