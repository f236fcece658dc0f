//! The endoscope view as a Rerun `VideoStream`: the recorded samples passed through when the
//! recording holds video the viewer in use can play (the native viewer: H.264, H.265, AV1, VP9;
//! the web viewer, through the browser's WebCodecs: H.264, AV1, VP9, not H.265, which Linux
//! browsers lack), else the frames encoded as H.264 (`--video h264`, recorded video whose pictures
//! may come out of coding order: B-frames, which `VideoStream` cannot play, and H.265 for a web
//! viewer); or as images (`--video jpeg`, and JPEG/PNG/raw input by default). Each segment of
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
use esd_recording::video::{EncodeOptions, H264Encoder, VideoFormat};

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
    /// As recorded: video as a `VideoStream` (samples passed through where the viewer plays
    /// them), JPEG/PNG/raw as images.
    #[default]
    Auto,
    /// A `VideoStream` (H.264) whatever the input: recorded H.264 passed through where it can be,
    /// everything else encoded.
    H264,
    /// Images: video decoded and logged as JPEG, JPEG/PNG passed through.
    Jpeg,
}

/// The viewer the view is for: what its `VideoStream` decoder plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Viewer {
    /// Rerun's native viewer (a `.rrd` file, `--spawn`, `--connect`): H.264, H.265, AV1 and VP9,
    /// through the `ffmpeg` program (AV1 through dav1d).
    #[default]
    Native,
    /// The web viewer (`--serve-web`): the browser's WebCodecs, without H.265 on Linux.
    Web,
}

impl Viewer {
    /// Whether this viewer plays recorded `format` (without B-frames) as a `VideoStream`.
    pub fn plays(self, format: VideoFormat) -> bool {
        self.plays_codec(codec(format))
    }

    /// Whether this viewer plays a `VideoStream` of `codec` (without B-frames): what `serve`
    /// checks of the `.rrd` files it is given.
    pub fn plays_codec(self, codec: sdk::components::VideoCodec) -> bool {
        !(self == Viewer::Web && codec == sdk::components::VideoCodec::H265)
    }
}

/// The view's video options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoOutput {
    pub mode: VideoMode,
    pub encode: EncodeOptions,
    /// Whether recorded samples may be passed through: every recorded frame reaches the sink,
    /// unaltered (no `--every` thinning, no corruption). Otherwise video is encoded.
    pub passthrough_allowed: bool,
    /// The viewer in use.
    pub viewer: Viewer,
}

impl Default for VideoOutput {
    fn default() -> Self {
        VideoOutput {
            mode: VideoMode::Auto,
            encode: EncodeOptions::default(),
            passthrough_allowed: true,
            viewer: Viewer::Native,
        }
    }
}

/// What one segment's view is.
enum State {
    /// Decided at the segment's first frame.
    Undecided,
    Passthrough(VideoFormat),
    Encode(Box<H264Encoder>),
    Images,
}

/// Why recorded video was encoded again rather than passed through, said once and reported.
pub const REENCODED_REORDERING: &str = "the recorded H.264 may show its pictures out of coding \
     order (B-frames), which Rerun's VideoStream cannot play: the view is the decoded frames \
     encoded again as H.264 (openh264, no B-frames)";
pub const REENCODED_REORDERING_H265: &str = "the recorded H.265 may show its pictures out of \
     coding order (B-frames), which Rerun's VideoStream cannot play: the view is the decoded \
     frames encoded again as H.264 (openh264, no B-frames)";
pub const REENCODED_FOR_WEB: &str = "the recorded H.265 is not played by the web viewer \
     (browsers' WebCodecs on Linux have no H.265): the view is the decoded frames encoded again \
     as H.264 (openh264, no B-frames)";

/// How a segment's view is made from its first frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewDecision {
    Passthrough(VideoFormat),
    /// Encoded as H.264, and why when the recorded video could have been passed through but the
    /// viewer cannot play it ([`REENCODED_REORDERING`], [`REENCODED_FOR_WEB`]).
    Encode(Option<&'static str>),
    Images,
}

/// The view of a segment whose first frame holds a recorded sample of `recorded` (format, the
/// sample is a keyframe, its parameter sets let pictures out of coding order) or none.
pub fn decide_view(out: &VideoOutput, recorded: Option<(VideoFormat, bool, bool)>) -> ViewDecision {
    match (out.mode, recorded) {
        (VideoMode::Jpeg, _) | (VideoMode::Auto, None) => ViewDecision::Images,
        (_, None) => ViewDecision::Encode(None),
        (mode, Some((format, keyframe, reordering))) => {
            // `--video h264` passes through recorded H.264 only.
            let wanted = mode == VideoMode::Auto || format == VideoFormat::H264;
            if !(out.passthrough_allowed && keyframe && wanted) {
                ViewDecision::Encode(None)
            } else if reordering {
                ViewDecision::Encode(Some(if format == VideoFormat::H265 {
                    REENCODED_REORDERING_H265
                } else {
                    REENCODED_REORDERING
                }))
            } else if !out.viewer.plays(format) {
                ViewDecision::Encode(Some(REENCODED_FOR_WEB))
            } else {
                ViewDecision::Passthrough(format)
            }
        }
    }
}

/// One segment's view stream.
pub struct SegmentVideo {
    state: State,
    /// Why the recorded video was encoded again, when it was for the viewer's sake.
    reencoded: Option<&'static str>,
}

impl Default for SegmentVideo {
    fn default() -> Self {
        SegmentVideo {
            state: State::Undecided,
            reencoded: None,
        }
    }
}

/// A frame's recorded video sample, if it has one of a `CompressedVideo` format.
fn recorded_video(r: &FrameResult) -> Option<(VideoFormat, &[u8])> {
    match &r.image.payload {
        ImagePayload::Video { format, data } => {
            VideoFormat::parse(format).map(|f| (f, data.as_slice()))
        }
        _ => None,
    }
}

/// Rerun's codec of a passed-through format.
fn codec(format: VideoFormat) -> sdk::components::VideoCodec {
    use sdk::components::VideoCodec;
    match format {
        VideoFormat::H264 => VideoCodec::H264,
        VideoFormat::H265 => VideoCodec::H265,
        VideoFormat::Vp9 => VideoCodec::VP9,
        VideoFormat::Av1 => VideoCodec::AV1,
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
        matches!(self.state, State::Passthrough(_) | State::Encode(_))
    }

    /// Whether every frame's view is needed (a video stream, or not decided yet), not only the
    /// frames `--log-every` keeps.
    pub fn wants_every_frame(&self) -> bool {
        !matches!(self.state, State::Images)
    }

    /// Whether a frame may start a new segment here: a passed-through stream is cut only at a
    /// keyframe (each segment starts with one).
    pub fn may_cut_before(&self, r: &FrameResult) -> bool {
        match self.state {
            State::Passthrough(format) => {
                recorded_video(r).is_some_and(|(f, s)| f == format && format.is_keyframe(s))
            }
            _ => true,
        }
    }

    /// Why the recorded video was encoded again for the viewer (B-frames, H.265 for a web
    /// viewer), when it was.
    pub fn reencoded(&self) -> Option<&'static str> {
        self.reencoded
    }

    fn decide(&mut self, out: &VideoOutput, r: &FrameResult, rec: &RecordingStream) -> Result<()> {
        // The keyframe's parameter sets say whether pictures may be shown out of coding order.
        let recorded = recorded_video(r).map(|(format, sample)| {
            let keyframe = format.is_keyframe(sample);
            let reordering = keyframe && format.reordering(sample).unwrap_or(false);
            (format, keyframe, reordering)
        });
        let decision = decide_view(out, recorded);
        let (state, stream_codec) = match decision {
            ViewDecision::Images => (State::Images, None),
            ViewDecision::Passthrough(format) => (State::Passthrough(format), Some(codec(format))),
            ViewDecision::Encode(_) => (
                State::Encode(Box::new(H264Encoder::new(out.encode)?)),
                Some(sdk::components::VideoCodec::H264),
            ),
        };
        self.state = state;
        self.reencoded = match decision {
            ViewDecision::Encode(why) => why,
            _ => None,
        };
        if let Some(stream_codec) = stream_codec {
            rec.log_static(
                super::layout::IMAGE,
                &sdk::VideoStream::new(stream_codec).with_draw_order(0.0),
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
            State::Passthrough(format) => recorded_video(r).map(|(f, s)| FrameImage::Video {
                sample: s.to_vec(),
                keyframe: f == *format && format.is_keyframe(s),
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
        esd_image::resize_bilinear(rgb, w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn output(mode: VideoMode, viewer: Viewer) -> VideoOutput {
        VideoOutput {
            mode,
            viewer,
            ..VideoOutput::default()
        }
    }

    /// Catches H.265 passed through to a web viewer (Linux browsers cannot play it), a format
    /// the native viewer plays encoded again, B-frames passed through, `--video h264` passing
    /// H.265 through: each viewer gets what it plays, the rest H.264 with the reason.
    #[test]
    fn the_view_passes_through_what_the_viewer_plays_and_encodes_the_rest() {
        let native = output(VideoMode::Auto, Viewer::Native);
        let web = output(VideoMode::Auto, Viewer::Web);
        for format in [
            VideoFormat::H264,
            VideoFormat::H265,
            VideoFormat::Vp9,
            VideoFormat::Av1,
        ] {
            let key = Some((format, true, false));
            assert_eq!(decide_view(&native, key), ViewDecision::Passthrough(format));
            let on_web = if format == VideoFormat::H265 {
                ViewDecision::Encode(Some(REENCODED_FOR_WEB))
            } else {
                ViewDecision::Passthrough(format)
            };
            assert_eq!(decide_view(&web, key), on_web, "{format:?}");
        }
        assert_eq!(
            decide_view(&native, Some((VideoFormat::H265, true, true))),
            ViewDecision::Encode(Some(REENCODED_REORDERING_H265))
        );
        assert_eq!(
            decide_view(&web, Some((VideoFormat::H264, true, true))),
            ViewDecision::Encode(Some(REENCODED_REORDERING))
        );
        let h264 = output(VideoMode::H264, Viewer::Native);
        assert_eq!(
            decide_view(&h264, Some((VideoFormat::H265, true, false))),
            ViewDecision::Encode(None)
        );
        assert_eq!(
            decide_view(&h264, Some((VideoFormat::H264, true, false))),
            ViewDecision::Passthrough(VideoFormat::H264)
        );
        // a stream starting without a keyframe, and images
        assert_eq!(
            decide_view(&native, Some((VideoFormat::Vp9, false, false))),
            ViewDecision::Encode(None)
        );
        assert_eq!(decide_view(&native, None), ViewDecision::Images);
        assert_eq!(decide_view(&h264, None), ViewDecision::Encode(None));
        let jpeg = output(VideoMode::Jpeg, Viewer::Web);
        assert_eq!(
            decide_view(&jpeg, Some((VideoFormat::H264, true, false))),
            ViewDecision::Images
        );
    }
}
