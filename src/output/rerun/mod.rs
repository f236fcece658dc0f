//! Rerun output: the recording layout of DESIGN §8 (`layout`: every entity path), its blueprints,
//! the per-entity loggers, the destinations (an `.rrd` written atomically, a spawned viewer, a
//! running one), the replay's sink with `--split`, the endoscope view as video (`video`), the worst frames'
//! views on the `worst` timeline (`worst`), and the robustness recording.

mod blueprint;
mod destination;
mod entities;
pub mod layout;
mod robustness;
mod sink;
mod video;
mod worst;

pub use destination::Destination;
pub use entities::Jpeg;
pub use robustness::RobustnessRecording;
pub use sink::{RerunOptions, RerunSink, Split};
pub use video::{VideoMode, VideoOutput};

use crate::error::Error;

fn rerun_err(e: impl std::fmt::Display) -> Error {
    Error::Rerun(e.to_string())
}
