//! esd-recording: recordings of ESD procedures — the MCAP profile, message codecs, the recording
//! source, frame assembly, video, clips and their de-identification, inspection and the MCAP writer (docs/design.md#crates).

pub mod assemble;
pub mod clip;
pub mod codec;
pub mod deid;
pub mod error;
pub mod inspect;
pub mod jpeg;
pub mod messages;
pub mod profile;
pub mod source;
pub mod stream;
pub mod video;
pub mod writer;

pub use error::{Error, Result};
