//! The endoscope view as a Rerun `VideoStream` (H.264): the recorded samples passed through when
//! the recording holds H.264 the viewer can play, else the frames encoded (`--video h264`, and
//! recorded H.264 whose pictures may come out of coding order: B-frames, which `VideoStream`
//! cannot play); or as images (`--video jpeg`, and JPEG/PNG/raw input by default). Each segment of
//! `--split` is a stream of its own that starts at a keyframe.

use crate::sdk;
use std::sync::Arc;

use crate::sdk::RecordingStream;
use image::RgbImage;

use super::entities::FrameImage;
use super::rerun_err;
use crate::error::Result;
use esd_pipeline::FrameResult;
use esd_recording::messages::ImagePayload;
use esd_recording::video::{self, EncodeOptions, H264Encoder};

/// How the endoscope view is logged.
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
    serde::Serialize,
)]
#[strum(serialize_all = "lowercase")]
#[serde(rename_all = "lowercase")]
pub enum VideoMode {
    /// As recorded: H.264 video as a `VideoStream` (samples passed through), JPEG/PNG/raw as images.
    #[default]
    Auto,
    /// A `VideoStream` (H.264) whatever the input: recorded H.264 passed through where it can be,
    /// everything else encoded.
    H264,
    /// Images: video decoded and logged as JPEG, JPEG/PNG passed through.
    Jpeg,
}

/// The view's video options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoOutput {
    pub mode: VideoMode,
    pub encode: EncodeOptions,
    /// Whether recorded samples may be passed through: every recorded frame reaches the sink,
    /// unaltered (no `--every` thinning, no corruption). Otherwise video is encoded.
    pub passthrough_allowed: bool,
}

impl Default for VideoOutput {
    fn default() -> Self {
        VideoOutput {
            mode: VideoMode::Auto,
            encode: EncodeOptions::default(),
            passthrough_allowed: true,
        }
    }
}

/// What one segment's view is.
enum State {
    /// Decided at the segment's first frame.
    Undecided,
    Passthrough,
    Encode(Box<H264Encoder>),
    Images,
}

/// Why recorded H.264 was encoded again rather than passed through, said once and reported.
pub const REENCODED_REORDERING: &str = "the recorded H.264 may show its pictures out of coding \
     order (B-frames), which Rerun's VideoStream cannot play: the view is the decoded frames \
     encoded again as H.264 (openh264, no B-frames)";

/// One segment's view stream.
pub struct SegmentVideo {
    state: State,
    /// Set when recorded H.264 was encoded again because of its B-frames.
    reencoded_reordering: bool,
}

impl Default for SegmentVideo {
    fn default() -> Self {
        SegmentVideo {
            state: State::Undecided,
            reencoded_reordering: false,
        }
    }
}

/// A frame's recorded H.264 sample, if it has one.
fn recorded_h264(r: &FrameResult) -> Option<&[u8]> {
    match &r.image.payload {
        ImagePayload::Video { format, data } if video::is_h264(format) => Some(data),
        _ => None,
    }
}

/// The pixels to encode: the kept frame (scaled, corrupted), the decoded video frame, or the
/// recorded image decoded.
fn pixels(r: &FrameResult) -> Option<Arc<RgbImage>> {
    match (&r.rgb, &r.pixels) {
        (Some(rgb), _) => Some(Arc::clone(rgb)),
        (None, Some(p)) => Some(Arc::clone(p)),
        (None, None) => r.image.to_rgb().ok().map(Arc::new),
    }
}

impl SegmentVideo {
    /// Whether the segment logs a video stream (after its first frame).
    pub fn is_video(&self) -> bool {
        matches!(self.state, State::Passthrough | State::Encode(_))
    }

    /// Whether every frame's view is needed (a video stream, or not decided yet), not only the
    /// frames `--log-every` keeps.
    pub fn wants_every_frame(&self) -> bool {
        !matches!(self.state, State::Images)
    }

    /// Whether a frame may start a new segment here: a passed-through stream is cut only at a
    /// keyframe (each segment starts with one).
    pub fn may_cut_before(&self, r: &FrameResult) -> bool {
        !matches!(self.state, State::Passthrough)
            || recorded_h264(r).is_some_and(|s| video::h264::inspect(s).keyframe)
    }

    /// Whether recorded H.264 was encoded again because of its B-frames
    /// ([`REENCODED_REORDERING`]).
    pub fn reencoded_reordering(&self) -> bool {
        self.reencoded_reordering
    }

    fn decide(&mut self, out: &VideoOutput, r: &FrameResult, rec: &RecordingStream) -> Result<()> {
        let keyframe = recorded_h264(r)
            .map(video::h264::inspect)
            .filter(|info| info.keyframe);
        // The keyframe's SPS says whether pictures may be shown out of coding order.
        let reordering = keyframe.as_ref().is_some_and(|info| info.reordering);
        let passthrough = out.passthrough_allowed && keyframe.is_some() && !reordering;
        self.state = match (out.mode, recorded_h264(r).is_some()) {
            (VideoMode::Jpeg, _) | (VideoMode::Auto, false) => State::Images,
            (VideoMode::Auto | VideoMode::H264, _) if passthrough => State::Passthrough,
            _ => State::Encode(Box::new(H264Encoder::new(out.encode)?)),
        };
        self.reencoded_reordering = reordering && matches!(self.state, State::Encode(_));
        if self.is_video() {
            rec.log_static(
                super::layout::IMAGE,
                &sdk::VideoStream::new(sdk::components::VideoCodec::H264).with_draw_order(0.0),
            )
            .map_err(rerun_err)?;
        }
        Ok(())
    }

    /// The frame's view: a video sample, an image, or nothing (it does not decode).
    pub fn frame_image(
        &mut self,
        out: &VideoOutput,
        r: &FrameResult,
        rec: &RecordingStream,
        log_scale: f32,
    ) -> Result<Option<FrameImage>> {
        if matches!(self.state, State::Undecided) {
            self.decide(out, r, rec)?;
        }
        Ok(match &mut self.state {
            State::Undecided | State::Images => FrameImage::of(r, log_scale)?,
            State::Passthrough => recorded_h264(r).map(|s| FrameImage::Video {
                sample: s.to_vec(),
                keyframe: video::h264::inspect(s).keyframe,
                size_px: [r.width, r.height],
            }),
            State::Encode(encoder) => match pixels(r) {
                Some(rgb) => {
                    let scaled = scale_even(&rgb, log_scale);
                    let size_px = [scaled.width(), scaled.height()];
                    let sample = encoder.encode(&scaled, r.log_time_ns)?;
                    Some(FrameImage::Video {
                        sample: sample.data,
                        keyframe: sample.keyframe,
                        size_px,
                    })
                }
                None => None,
            },
        })
    }
}

/// `rgb` at `scale`, with an even width and height (H.264 4:2:0).
fn scale_even(rgb: &RgbImage, scale: f32) -> RgbImage {
    let even = |v: u32| (((v as f32 * scale).round() as u32) & !1).max(2);
    let (w, h) = (even(rgb.width()), even(rgb.height()));
    if (w, h) == rgb.dimensions() {
        rgb.clone()
    } else {
        esd_core::image::resize_bilinear(rgb, w, h)
    }
}
