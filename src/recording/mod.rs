//! Recordings: the MCAP profile, message codecs, the recording source and the synthetic writer.

pub mod annotation;
