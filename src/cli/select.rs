//! The selection options shared by every command that reads recordings.

use clap::builder::TypedValueParser as _;
use std::collections::BTreeMap;
use std::path::PathBuf;
use strum::VariantArray as _;

use esd_recording::assemble::{AssembleOptions, TimeBound};
use esd_recording::profile::Role;
use esd_recording::video::DecoderChoice;

#[derive(clap::Args, Debug, Clone)]
pub struct Selection {
    /// Recordings (several files of one procedure replay as one timeline).
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// First frame: seconds from the recording start, or absolute nanoseconds.
    #[arg(long, value_parser = TimeBound::parse)]
    pub start: Option<TimeBound>,
    /// Last frame: seconds from the recording start, or absolute nanoseconds.
    #[arg(long, value_parser = TimeBound::parse)]
    pub end: Option<TimeBound>,
    /// Keep every N-th frame.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub every: u32,
    /// Topic overrides, ROLE=TOPIC (roles: image, joints_left, joints_right, tip_left, tip_right,
    /// camera_info, annotation, gt_confidence); repeat or separate with commas.
    #[arg(long, value_delimiter = ',', value_parser = parse_topic)]
    pub topics: Vec<(Role, String)>,
    /// The video decoder (`--version` lists those this build has).
    #[arg(
        long,
        default_value_t = DecoderChoice::Auto,
        value_parser = super::choice::choice::<DecoderChoice>().try_map(DecoderChoice::available)
    )]
    pub decoder: DecoderChoice,
}

pub fn parse_topic(s: &str) -> Result<(Role, String), String> {
    let (role, topic) = s
        .split_once('=')
        .ok_or_else(|| format!("expected ROLE=TOPIC, got {s:?}"))?;
    let role = role.trim().parse::<Role>().map_err(|_| {
        let names: Vec<&str> = Role::VARIANTS.iter().map(|r| r.name()).collect();
        format!("unknown role {role:?}; roles: {}", names.join(", "))
    })?;
    Ok((role, topic.trim().to_owned()))
}

impl Selection {
    pub fn assemble_options(&self) -> AssembleOptions {
        AssembleOptions::default()
            .with_topics(self.topics.iter().cloned().collect::<BTreeMap<_, _>>())
            .with_range(self.start, self.end)
            .with_every(self.every)
            .with_decoder(self.decoder)
    }
}
