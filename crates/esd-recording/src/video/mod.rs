//! Video in: a recorded video stream decoded sample by sample, in order (a sample needs the ones
//! before it), on the reader's thread ahead of the workers. H.264 (Annex B) through openh264;
//! decoding starts at a keyframe, a damaged sample costs the frames up to the next keyframe, and
//! what cannot be decoded (another format, B-frames) is a problem naming the cause.

mod encode;
pub mod h264;

pub use encode::{EncodeOptions, EncodedSample, H264Encoder};

use image::RgbImage;

use crate::messages::{ImagePayload, Message};
use crate::source::problems::{LossCause, ProblemKind};
use crate::source::{McapFile, ReadOptions, SchemaRegistry, Source};

/// Why a video sample gave no frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VideoError {
    #[error(
        "{format:?} video is not decoded: the only video decoder built in is H.264 (openh264); \
         re-encode the stream as H.264"
    )]
    UnsupportedFormat { format: String },
    #[error(
        "the H.264 stream has B-frames, which openh264 does not decode (and Rerun cannot show); \
         re-encode it without B-frames (e.g. libx264 -bf 0); the stream is not decoded from here on"
    )]
    BFrames,
    #[error("a sample before the stream's first keyframe (it cannot be decoded on its own)")]
    BeforeKeyframe,
    #[error("a sample after a damaged one: decoding resumes at the next keyframe")]
    AwaitingKeyframe,
    #[error("a damaged H.264 sample ({message}); decoding resumes at the next keyframe")]
    Damaged { message: String },
    #[error("the H.264 decoder could not be started: {message}")]
    Decoder { message: String },
}

impl VideoError {
    /// The recording problem this is.
    pub fn problem_kind(&self) -> ProblemKind {
        match self {
            VideoError::UnsupportedFormat { .. } | VideoError::BFrames => {
                ProblemKind::UnsupportedVideo
            }
            VideoError::BeforeKeyframe => ProblemKind::BeforeKeyframe,
            VideoError::AwaitingKeyframe
            | VideoError::Damaged { .. }
            | VideoError::Decoder { .. } => ProblemKind::BadImage,
        }
    }

    /// Why the sample's frame is lost.
    pub fn loss_cause(&self) -> LossCause {
        match self {
            VideoError::UnsupportedFormat { .. } | VideoError::BFrames => {
                LossCause::UnsupportedVideo
            }
            VideoError::BeforeKeyframe => LossCause::BeforeFirstKeyframe,
            VideoError::AwaitingKeyframe => LossCause::AfterDamage,
            VideoError::Damaged { .. } => LossCause::DamagedSample,
            VideoError::Decoder { .. } => LossCause::Decoder,
        }
    }
}

/// Whether `format` (a `CompressedVideo.format`) names H.264.
pub fn is_h264(format: &str) -> bool {
    format.eq_ignore_ascii_case("h264")
}

/// One stream's decoder state.
#[derive(Default)]
pub struct StreamDecoder {
    /// Running since the last keyframe; `None` before the first one and after a damaged sample.
    decoder: Option<openh264::decoder::Decoder>,
    /// The SPS and PPS seen last (given to a keyframe that comes without them).
    parameter_sets: Vec<u8>,
    /// Set once the stream shows something it cannot decode.
    refused: Option<VideoError>,
    /// Whether a keyframe was decoded (later gaps wait for a keyframe after damage).
    started: bool,
}

impl std::fmt::Debug for StreamDecoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamDecoder")
            .field("running", &self.decoder.is_some())
            .field("refused", &self.refused)
            .field("started", &self.started)
            .finish()
    }
}

impl StreamDecoder {
    /// Decodes the stream's next sample into its frame.
    pub fn decode(&mut self, format: &str, sample: &[u8]) -> Result<RgbImage, VideoError> {
        if !is_h264(format) {
            return Err(VideoError::UnsupportedFormat {
                format: format.to_owned(),
            });
        }
        if let Some(why) = &self.refused {
            return Err(why.clone());
        }
        let info = h264::inspect(sample);
        if info.parameter_sets {
            self.parameter_sets = h264::parameter_sets(sample);
        }
        if info.b_slices {
            self.decoder = None;
            self.refused = Some(VideoError::BFrames);
            return Err(VideoError::BFrames);
        }
        if info.keyframe && self.decoder.is_none() {
            let mut decoder =
                openh264::decoder::Decoder::new().map_err(|e| VideoError::Decoder {
                    message: e.to_string(),
                })?;
            if !info.parameter_sets && !self.parameter_sets.is_empty() {
                // Parameter sets alone give no picture; an error shows in the keyframe's decode.
                let _ = decoder.decode(&self.parameter_sets);
            }
            self.decoder = Some(decoder);
        }
        let Some(decoder) = self.decoder.as_mut() else {
            return Err(if self.started {
                VideoError::AwaitingKeyframe
            } else {
                VideoError::BeforeKeyframe
            });
        };
        let decoded = match decoder.decode(sample) {
            Ok(Some(yuv)) => to_rgb(&yuv),
            Ok(None) => Ok(None),
            Err(e) => Err(e.to_string()),
        };
        match decoded {
            Ok(Some(rgb)) if rgb.width() > 0 && rgb.height() > 0 => {
                self.started = true;
                Ok(rgb)
            }
            Ok(_) => {
                self.decoder = None;
                Err(VideoError::Damaged {
                    message: "it gave no picture".into(),
                })
            }
            Err(message) => {
                self.decoder = None;
                Err(VideoError::Damaged { message })
            }
        }
    }
}

/// A decoded picture as RGB (limited-range BT.601, as openh264's own conversion and FFmpeg's
/// default for a stream that does not say), by `yuvutils-rs`'s SIMD conversion: openh264's
/// `write_rgb8` takes a per-pixel float path when the width is not a multiple of 8 (23 ms a
/// 1300x1024 frame here, four times the decode itself).
fn to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> Result<Option<RgbImage>, String> {
    use openh264::formats::YUVSource as _;
    let (w, h) = yuv.dimensions();
    let (y_stride, u_stride, v_stride) = yuv.strides();
    let planar = yuvutils_rs::YuvPlanarImage {
        y_plane: yuv.y(),
        y_stride: y_stride as u32,
        u_plane: yuv.u(),
        u_stride: u_stride as u32,
        v_plane: yuv.v(),
        v_stride: v_stride as u32,
        width: w as u32,
        height: h as u32,
    };
    let mut rgb = vec![0u8; w * h * 3];
    yuvutils_rs::yuv420_to_rgb(
        &planar,
        &mut rgb,
        (w * 3) as u32,
        yuvutils_rs::YuvRange::Limited,
        yuvutils_rs::YuvStandardMatrix::Bt601,
    )
    .map_err(|e| format!("the decoded picture did not convert to RGB: {e}"))?;
    Ok(RgbImage::from_raw(w as u32, h as u32, rgb))
}

/// The log time of the last keyframe at or before `t_ns` on the video `topic` of `files`, looking
/// back in growing windows (an indexed file reads only the chunks of each window); `None` when
/// there is none after `from_ns`, the recordings' start.
pub fn keyframe_at_or_before(
    files: &[McapFile],
    topic: &str,
    t_ns: u64,
    from_ns: u64,
) -> Option<u64> {
    let mut window_ns: u64 = 4_000_000_000;
    let mut end_ns = t_ns;
    loop {
        let start_ns = end_ns.saturating_sub(window_ns).max(from_ns);
        let read = ReadOptions {
            start_ns: Some(start_ns),
            end_ns: Some(end_ns),
            topics: Some([topic.to_owned()].into()),
        };
        let mut last = None;
        for file in files {
            let mut registry = SchemaRegistry::default();
            for raw in Source::new(file, read.clone()) {
                let Ok(decoder) = registry.decoder(&raw.channel) else {
                    continue;
                };
                if let Ok(Message::Image(img)) = decoder.decode(&raw.data)
                    && let ImagePayload::Video { format, data } = &img.payload
                    && is_h264(format)
                    && h264::inspect(data).keyframe
                {
                    last = last.max(Some(raw.log_time_ns));
                }
            }
        }
        if last.is_some() || start_ns <= from_ns {
            return last;
        }
        end_ns = start_ns;
        window_ns = window_ns.saturating_mul(2);
    }
}
