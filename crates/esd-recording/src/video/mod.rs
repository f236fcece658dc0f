//! Video in: a recorded video stream decoded sample by sample, in order (a sample needs the ones
//! before it): by one decoder on the reader's thread ([`StreamDecoder`]), or group of pictures
//! by group on decoding threads, each with its own decoder ([`GroupDecoder`]). Every `CompressedVideo` format
//! (H.264, H.265, VP9, AV1) through FFmpeg's libavcodec in a build with the `ffmpeg` feature;
//! H.264 (B-frames included) through the embedded openh264 in every build
//! (docs/design.md#video-decoders). Pictures come out in presentation order; decoding starts at
//! a keyframe, a damaged sample costs the frames up to the next keyframe, and what cannot be
//! decoded (a format without a decoder in this build) is a problem naming the cause.

mod encode;
#[cfg(feature = "ffmpeg")]
pub mod ffmpeg;
mod format;
mod groups;
pub mod h264;
mod openh264;

pub use encode::{EncodeOptions, EncodedSample, H264Encoder};
pub use format::{GroupStart, ParameterSets, VideoFormat};
pub use groups::{COMPRESSED_AHEAD_BYTES, DECODED_AHEAD_BYTES_PER_WORKER, Decoded, GroupDecoder};

use std::collections::VecDeque;
use std::sync::Arc;

use image::RgbImage;

use crate::messages::{ImagePayload, Message};
use crate::source::problems::{LossCause, ProblemKind};
use crate::source::{McapFile, ReadOptions, SchemaRegistry, Source};
use esd_image::resize_bilinear;

/// A decoded video picture and its context image (at the trajectory model's size, or the
/// picture itself), shared, not copied, by the frames that show or refer to it.
#[derive(Debug, Clone)]
pub struct Picture {
    pub rgb: Arc<RgbImage>,
    pub context: Arc<RgbImage>,
}

impl Picture {
    /// `rgb` and its context image at `context_px` (`None`: the picture itself).
    pub fn new(rgb: RgbImage, context_px: Option<(u32, u32)>) -> Picture {
        let rgb = Arc::new(rgb);
        let context = match context_px {
            Some((w, h)) => Arc::new(resize_bilinear(&rgb, w, h)),
            None => Arc::clone(&rgb),
        };
        Picture { rgb, context }
    }

    /// The bytes its pixels take (the context image counted apart when it is one).
    pub fn bytes(&self) -> usize {
        let context = if Arc::ptr_eq(&self.rgb, &self.context) {
            0
        } else {
            self.context.as_raw().len()
        };
        self.rgb.as_raw().len() + context
    }
}

/// What a build without FFmpeg says of a format only FFmpeg decodes: what to install, how to build.
pub const FFMPEG_BUILD_HINT: &str = "build with FFmpeg for H.265, VP9 and AV1: apt-get install \
     libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libclang-dev pkg-config, then \
     cargo build --release --features ffmpeg";

/// Why a video sample gave no frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VideoError {
    #[error(
        "{format:?} video is not decoded by this build (its only video decoder is openh264, for \
         H.264): {FFMPEG_BUILD_HINT}"
    )]
    UnsupportedFormat { format: String },
    #[error(
        "interlaced H.264 (field or MBAFF coding) is not decoded by openh264: decode it with \
         FFmpeg (`--decoder ffmpeg`; {FFMPEG_BUILD_HINT})"
    )]
    UnsupportedInterlaced,
    #[error(
        "{format:?} is not a CompressedVideo format (h264, h265, vp9, av1): the stream is not \
         decoded"
    )]
    UnknownFormat { format: String },
    #[error("a sample before the stream's first keyframe (it cannot be decoded on its own)")]
    BeforeKeyframe,
    #[error("a sample after a damaged one: decoding resumes at the next keyframe")]
    AwaitingKeyframe,
    #[error("a damaged video sample ({message}); decoding resumes at the next keyframe")]
    Damaged { message: String },
    #[error("the video decoder could not be started: {message}")]
    Decoder { message: String },
}

impl VideoError {
    /// The recording problem this is.
    pub fn problem_kind(&self) -> ProblemKind {
        match self {
            VideoError::UnsupportedFormat { .. }
            | VideoError::UnsupportedInterlaced
            | VideoError::UnknownFormat { .. } => ProblemKind::UnsupportedVideo,
            VideoError::BeforeKeyframe => ProblemKind::BeforeKeyframe,
            VideoError::AwaitingKeyframe
            | VideoError::Damaged { .. }
            | VideoError::Decoder { .. } => ProblemKind::BadImage,
        }
    }

    /// Why the sample's frame is lost.
    pub fn loss_cause(&self) -> LossCause {
        match self {
            VideoError::UnsupportedFormat { .. }
            | VideoError::UnsupportedInterlaced
            | VideoError::UnknownFormat { .. } => LossCause::UnsupportedVideo,
            VideoError::BeforeKeyframe => LossCause::BeforeFirstKeyframe,
            VideoError::AwaitingKeyframe => LossCause::AfterDamage,
            VideoError::Damaged { .. } => LossCause::DamagedSample,
            VideoError::Decoder { .. } => LossCause::Decoder,
        }
    }
}

/// Whether `format` (a `CompressedVideo.format`) names H.264.
pub fn is_h264(format: &str) -> bool {
    VideoFormat::parse(format) == Some(VideoFormat::H264)
}

/// Which decoder a stream gets (`--decoder`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantArray,
    strum::EnumMessage,
    strum::EnumProperty,
)]
#[strum(serialize_all = "lowercase")]
pub enum DecoderChoice {
    /// FFmpeg where this build has it (every format), else openh264 (H.264 only).
    #[default]
    Auto,
    /// The embedded openh264 for H.264 (other formats still go to FFmpeg where built in).
    Openh264,
    /// FFmpeg's libavcodec for every format (a build with `--features ffmpeg`).
    Ffmpeg,
}

impl DecoderChoice {
    /// The choice, refused in one line where this build cannot honour it (`ffmpeg` without
    /// FFmpeg).
    pub fn available(self) -> Result<DecoderChoice, String> {
        if self == DecoderChoice::Ffmpeg && !cfg!(feature = "ffmpeg") {
            return Err(format!(
                "this build has no FFmpeg decoder (only openh264): {FFMPEG_BUILD_HINT}"
            ));
        }
        Ok(self)
    }
}

/// The video decoders this build has, for `--version` and `inspect`: `openh264 (H.264)` and,
/// with FFmpeg, `FFmpeg libavcodec 59.37.100 (h264, hevc, vp9, libdav1d)`.
pub fn decoders_built_in() -> String {
    #[cfg(feature = "ffmpeg")]
    {
        let names: Vec<String> = ffmpeg::available()
            .iter()
            .map(|(f, n)| format!("{}: {n}", f.name()))
            .collect();
        format!(
            "FFmpeg libavcodec {} ({}; every format, H.264 by default), openh264 (H.264, \
             --decoder openh264)",
            ffmpeg::libavcodec_version(),
            names.join(", ")
        )
    }
    #[cfg(not(feature = "ffmpeg"))]
    {
        "openh264 (H.264 only; no FFmpeg in this build: H.265, VP9 and AV1 are refused)".to_owned()
    }
}

/// The decoder of one stream, chosen at its first sample.
enum Backend<T> {
    Undecided,
    OpenH264(openh264::OpenH264Stream<T>),
    #[cfg(feature = "ffmpeg")]
    Ffmpeg(ffmpeg::FfmpegStream<T>),
    /// A format this build does not decode: every sample is lost for `why`.
    Refused(VideoError),
}

/// One stream's decoder: FFmpeg or openh264 (by format and [`DecoderChoice`]), pictures in
/// presentation order, each given to the sample of its presentation time, at the samples' log
/// times taken in order.
pub struct StreamDecoder<T> {
    choice: DecoderChoice,
    backend: Backend<T>,
}

impl<T> Default for StreamDecoder<T> {
    fn default() -> Self {
        StreamDecoder::new(DecoderChoice::Auto)
    }
}

impl<T> std::fmt::Debug for StreamDecoder<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamDecoder")
            .field("choice", &self.choice)
            .field("decoder", &self.decoder_name())
            .finish()
    }
}

impl<T> StreamDecoder<T> {
    pub fn new(choice: DecoderChoice) -> StreamDecoder<T> {
        StreamDecoder {
            choice,
            backend: Backend::Undecided,
        }
    }

    /// Which decoder ran, once the stream's first sample chose it: `openh264`, `ffmpeg hevc`.
    pub fn decoder_name(&self) -> Option<String> {
        match &self.backend {
            Backend::Undecided | Backend::Refused(_) => None,
            Backend::OpenH264(_) => Some("openh264".to_owned()),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => Some(format!(
                "ffmpeg {} (libavcodec {})",
                d.name(),
                ffmpeg::libavcodec_version()
            )),
        }
    }

    /// Whether the stream has shown B-frames (which Rerun's `VideoStream` cannot show).
    pub fn has_b_frames(&self) -> bool {
        match &self.backend {
            Backend::OpenH264(d) => d.has_b_frames(),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => d.reorders(),
            _ => false,
        }
    }

    /// Whether pictures may come out later than their samples (the frame's log time earlier
    /// than the sample that completes it).
    pub fn reorders(&self) -> bool {
        match &self.backend {
            Backend::OpenH264(d) => d.reorders(),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => d.reorders(),
            _ => false,
        }
    }

    /// Whether a picture came out (a later sample before a keyframe is after damage).
    pub fn started(&self) -> bool {
        match &self.backend {
            Backend::OpenH264(d) => d.started(),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => d.started(),
            _ => false,
        }
    }

    fn choose(&self, format: &str) -> Backend<T> {
        let Some(parsed) = VideoFormat::parse(format) else {
            return Backend::Refused(VideoError::UnknownFormat {
                format: format.to_owned(),
            });
        };
        #[cfg(feature = "ffmpeg")]
        if !(parsed == VideoFormat::H264 && self.choice == DecoderChoice::Openh264) {
            return Backend::Ffmpeg(ffmpeg::FfmpegStream::new(parsed));
        }
        if parsed == VideoFormat::H264 {
            Backend::OpenH264(openh264::OpenH264Stream::default())
        } else {
            Backend::Refused(VideoError::UnsupportedFormat {
                format: format.to_owned(),
            })
        }
    }

    /// Decodes the stream's next sample (`stamp_ns`: its presentation time, `log_time_ns` its
    /// log time); gives what became of it and of the samples before it whose pictures it
    /// completed, in presentation order. The stream's format is its first sample's.
    pub fn push(
        &mut self,
        tag: T,
        log_time_ns: u64,
        stamp_ns: u64,
        format: &str,
        sample: &[u8],
    ) -> Vec<Outcome<T>> {
        if matches!(self.backend, Backend::Undecided) {
            self.backend = self.choose(format);
        }
        match &mut self.backend {
            Backend::OpenH264(d) => d.push(tag, log_time_ns, stamp_ns, sample),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => d.push(tag, log_time_ns, stamp_ns, sample),
            Backend::Refused(why) => vec![Outcome {
                tag,
                log_time_ns,
                picture: Err(why.clone()),
            }],
            Backend::Undecided => vec![Outcome {
                tag,
                log_time_ns,
                picture: Err(VideoError::Decoder {
                    message: "no decoder was chosen for the stream".into(),
                }),
            }],
        }
    }

    /// The pictures still in the decoder at the end of the stream, in presentation order;
    /// samples left without one are lost.
    pub fn drain(&mut self) -> Vec<Outcome<T>> {
        match &mut self.backend {
            Backend::OpenH264(d) => d.drain(),
            #[cfg(feature = "ffmpeg")]
            Backend::Ffmpeg(d) => d.drain(),
            _ => Vec::new(),
        }
    }
}

/// A sample given to the decoder, waiting for its picture.
struct Waiting<T> {
    /// The sample's presentation time (`CompressedVideo.timestamp`): which waiting sample a
    /// picture shown out of coding order belongs to.
    stamp_ns: u64,
    tag: T,
}

/// Every waiting sample (with the log times, in order, that the next pictures take), lost for
/// `why`: what both decoders do when damage or the end of a stream leaves samples without a picture.
fn lose_all<T>(
    waiting: &mut Vec<Waiting<T>>,
    log_times_ns: &mut VecDeque<u64>,
    why: impl Fn() -> VideoError,
) -> Vec<Outcome<T>> {
    waiting
        .drain(..)
        .zip(log_times_ns.drain(..))
        .map(|(w, log_time_ns)| Outcome {
            tag: w.tag,
            log_time_ns,
            picture: Err(why()),
        })
        .collect()
}

/// What became of one sample: its picture (or why it has none), at a log time.
#[derive(Debug)]
pub struct Outcome<T> {
    /// The caller's tag of the sample.
    pub tag: T,
    /// The frame's log time: the samples' log times taken in presentation order (a stream
    /// without reordering: the sample's own), so frames stay in log-time order; a lost
    /// sample's own log time.
    pub log_time_ns: u64,
    pub picture: Result<RgbImage, VideoError>,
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
                    && VideoFormat::parse(format).is_some_and(|f| f.is_keyframe(data))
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
