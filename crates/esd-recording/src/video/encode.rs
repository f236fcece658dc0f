//! Frames encoded to H.264 (openh264's encoder): no B-frames, SPS and PPS before every IDR, an IDR
//! at the first frame and then every `keyframe_every_s` of frame time, a target bitrate. Used for
//! the compact review video of the replay (`--video h264`) and the synthetic video recordings.

use image::RgbImage;
use openh264::Timestamp;
use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};

use crate::error::{Error, Result};

use super::h264;

/// How frames are encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncodeOptions {
    /// An IDR (keyframe) at least this often, seconds of frame time.
    pub keyframe_every_s: f64,
    /// The target bitrate, kilobits per second of frame time.
    pub bitrate_kbps: u32,
    /// The frame rate the rate control plans for (the encoder also sees each frame's time).
    pub fps: f32,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        EncodeOptions {
            keyframe_every_s: 2.0,
            bitrate_kbps: 4000,
            fps: 30.0,
        }
    }
}

impl EncodeOptions {
    pub fn with_keyframe_every_s(mut self, s: f64) -> Self {
        self.keyframe_every_s = s;
        self
    }
    pub fn with_bitrate_kbps(mut self, kbps: u32) -> Self {
        self.bitrate_kbps = kbps;
        self
    }
    pub fn with_fps(mut self, fps: f32) -> Self {
        self.fps = fps;
        self
    }
}

/// One encoded frame: its Annex B NAL units and whether it is a keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedSample {
    pub data: Vec<u8>,
    pub keyframe: bool,
}

/// An H.264 encoder for frames of one size.
pub struct H264Encoder {
    encoder: Encoder,
    options: EncodeOptions,
    size_px: (u32, u32),
    first_ns: Option<u64>,
    last_keyframe_ns: Option<u64>,
}

fn check_even(w: u32, h: u32) -> Result<()> {
    if w % 2 == 1 || h % 2 == 1 {
        return Err(encode_err(format!(
            "a {w}x{h} frame: H.264 4:2:0 needs an even width and height"
        )));
    }
    Ok(())
}

fn encode_err(message: impl std::fmt::Display) -> Error {
    Error::Core(esd_core::Error::Encode {
        what: "H.264 video".into(),
        message: message.to_string(),
    })
}

impl H264Encoder {
    pub fn new(options: EncodeOptions) -> Result<H264Encoder> {
        if !(options.keyframe_every_s.is_finite() && options.keyframe_every_s > 0.0) {
            return Err(Error::invalid(format!(
                "the keyframe interval must be a positive number of seconds, got {}",
                options.keyframe_every_s
            )));
        }
        if options.bitrate_kbps == 0 {
            return Err(Error::invalid("the video bitrate must be above 0 kbit/s"));
        }
        let config = EncoderConfig::new()
            .bitrate(BitRate::from_bps(options.bitrate_kbps.saturating_mul(1000)))
            .max_frame_rate(FrameRate::from_hz(options.fps))
            .rate_control_mode(RateControlMode::Bitrate)
            .skip_frames(false);
        let encoder = Encoder::with_api_config(openh264::OpenH264API::from_source(), config)
            .map_err(encode_err)?;
        Ok(H264Encoder {
            encoder,
            options,
            size_px: (0, 0),
            first_ns: None,
            last_keyframe_ns: None,
        })
    }

    /// Makes the next frame an IDR: a keyframe where a stream being encoded again had one
    /// (`clip --deidentify`).
    pub fn force_keyframe(&mut self) {
        self.encoder.force_intra_frame();
    }

    /// Encodes the frame at `t_ns` (frame time). Every frame must have the first frame's size
    /// (even width and height, as 4:2:0 needs).
    pub fn encode(&mut self, rgb: &RgbImage, t_ns: u64) -> Result<EncodedSample> {
        let (w, h) = rgb.dimensions();
        check_even(w, h)?;
        let yuv =
            YUVBuffer::from_rgb8_source(RgbSliceU8::new(rgb.as_raw(), (w as usize, h as usize)));
        self.encode_yuv(&yuv, t_ns)
    }

    /// Encodes a frame converted to 4:2:0 by the caller (`clip --deidentify` converts with the
    /// exact inverse of the decoder's conversion, so that a stream encoded again keeps its
    /// colours).
    pub fn encode_yuv(&mut self, yuv: &YUVBuffer, t_ns: u64) -> Result<EncodedSample> {
        use openh264::formats::YUVSource as _;
        let (w, h) = yuv.dimensions();
        let (w, h) = (w as u32, h as u32);
        check_even(w, h)?;
        match self.last_keyframe_ns {
            None => self.size_px = (w, h),
            Some(_) if self.size_px != (w, h) => {
                return Err(encode_err(format!(
                    "a {w}x{h} frame in a {}x{} stream",
                    self.size_px.0, self.size_px.1
                )));
            }
            Some(k) => {
                let due = t_ns.saturating_sub(k) as f64 / 1e9 >= self.options.keyframe_every_s;
                if due {
                    self.encoder.force_intra_frame();
                }
            }
        }
        // Frame time drives the rate control (frames may come at any rate).
        let first_ns = *self.first_ns.get_or_insert(t_ns);
        let at = Timestamp::from_millis(t_ns.saturating_sub(first_ns) / 1_000_000);
        let data = self
            .encoder
            .encode_at(yuv, at)
            .map_err(encode_err)?
            .to_vec();
        let info = h264::inspect(&data);
        if !info.slices {
            return Err(encode_err("the encoder gave no picture for a frame"));
        }
        if info.keyframe {
            self.last_keyframe_ns = Some(t_ns);
        }
        Ok(EncodedSample {
            data,
            keyframe: info.keyframe,
        })
    }
}
