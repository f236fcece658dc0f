//! Recordings: the MCAP profile, message codecs, the recording source, frame assembly and the
//! synthetic writer.

pub mod assemble;
pub mod clip;
pub mod codec;
pub mod inspect;
pub mod jpeg;
pub mod messages;
pub mod profile;
pub mod source;
pub mod stream;
pub mod synth;
pub mod video;
pub mod writer;
