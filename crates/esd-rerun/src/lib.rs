//! Rerun output: the recording layout of docs/design.md#rerun-layout (`layout`: every entity path), its blueprints,
//! the per-entity loggers, the destinations (an `.rrd` written atomically, a spawned viewer, a
//! running one), the replay's sink with `--split`, the endoscope view as video (`video`), the worst frames'
//! views on the `worst` timeline (`worst`), and the robustness recording.

mod blueprint;
#[cfg(feature = "web")]
pub mod catalog;
mod destination;
mod entities;
pub mod error;
pub mod layout;
#[cfg(feature = "web")]
pub mod links;
mod properties;
mod robustness;
mod sdk;
#[cfg(feature = "web")]
pub mod serve;
mod sink;
mod video;
mod worst;

pub use error::{Error, Result};

pub use destination::{Destination, VIEWER_TIMEOUT};
pub use robustness::RobustnessRecording;
pub use sink::{RerunOptions, RerunSink, Split};
pub use video::{VideoMode, VideoOutput, Viewer};

fn rerun_err(e: impl std::fmt::Display) -> Error {
    Error::Rerun(e.to_string())
}
