//! The H.264 encoder's options, shared by `replay --video h264` and `synth --video h264`.

use esd_recording::video::EncodeOptions;

#[derive(clap::Args, Debug, Clone)]
pub struct EncodeArgs {
    /// With H.264 output: a keyframe (IDR, with SPS/PPS) at least every S seconds of frame time.
    #[arg(long, value_name = "S", default_value_t = 2.0, value_parser = super::parse_positive)]
    pub keyframe_every: f64,
    /// With H.264 output: the target bitrate, kbit/s.
    #[arg(long, value_name = "KBPS", default_value_t = 4000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub video_bitrate: u32,
}

impl EncodeArgs {
    pub fn options(&self) -> EncodeOptions {
        EncodeOptions::default()
            .with_keyframe_every_s(self.keyframe_every)
            .with_bitrate_kbps(self.video_bitrate)
    }
}
