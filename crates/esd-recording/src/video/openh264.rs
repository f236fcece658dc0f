//! H.264 through the embedded openh264 (the decoder of a build without FFmpeg): pictures in
//! presentation order through openh264's reorder buffer, matched to their samples by the samples'
//! presentation times.

use std::collections::VecDeque;

use image::RgbImage;
use openh264::decoder::{DecodeOptions, DecoderConfig, Flush};

use super::{Outcome, ParameterSets, VideoError, VideoFormat, Waiting, h264, lose_all};

/// One stream's decoder state. Pictures come out in presentation order: a stream whose SPS
/// allows reordering (B-frames) is decoded with openh264's reorder buffer, each picture given to
/// the waiting sample of the earliest presentation time once the stream has shown B slices (in
/// coding order before), and the waiting samples' log times in order.
pub struct OpenH264Stream<T> {
    /// Running since the last keyframe; `None` before the first one and after a damaged sample.
    decoder: Option<openh264::decoder::Decoder>,
    /// The SPS and PPS seen last, by id (given to a keyframe that comes without them).
    parameter_sets: ParameterSets,
    /// The last SPS allows reordering: pictures wait in openh264's reorder buffer.
    reordering: bool,
    /// The last SPS codes fields, which openh264 does not decode: every sample is refused.
    interlaced: bool,
    /// B slices were seen: pictures are matched to samples by presentation time.
    b_frames: bool,
    /// Whether a keyframe was decoded (later gaps wait for a keyframe after damage).
    started: bool,
    /// Samples decoded whose pictures have not come out, in coding order.
    waiting: Vec<Waiting<T>>,
    /// Their log times, in order.
    log_times_ns: VecDeque<u64>,
}

impl<T> Default for OpenH264Stream<T> {
    fn default() -> Self {
        OpenH264Stream {
            decoder: None,
            parameter_sets: ParameterSets::default(),
            reordering: false,
            interlaced: false,
            b_frames: false,
            started: false,
            waiting: Vec::new(),
            log_times_ns: VecDeque::new(),
        }
    }
}

impl<T> std::fmt::Debug for OpenH264Stream<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenH264Stream")
            .field("running", &self.decoder.is_some())
            .field("reordering", &self.reordering)
            .field("b_frames", &self.b_frames)
            .field("started", &self.started)
            .field("waiting", &self.waiting.len())
            .finish()
    }
}

impl<T> OpenH264Stream<T> {
    /// Whether the stream has shown B-frames (which Rerun's `VideoStream` cannot show).
    pub fn has_b_frames(&self) -> bool {
        self.b_frames
    }

    /// Whether pictures may come out later than their samples (the frame's log time earlier
    /// than the sample that completes it).
    pub fn reorders(&self) -> bool {
        self.reordering
    }

    /// Whether a picture came out.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Decodes the stream's next sample (`stamp_ns`: its presentation time, `log_time_ns` its
    /// log time); gives what became of it and of the samples before it whose pictures it
    /// completed, in presentation order.
    pub fn push(
        &mut self,
        tag: T,
        log_time_ns: u64,
        stamp_ns: u64,
        sample: &[u8],
    ) -> Vec<Outcome<T>> {
        let lost = |tag, why| {
            vec![Outcome {
                tag,
                log_time_ns,
                picture: Err(why),
            }]
        };
        let info = h264::inspect(sample);
        if info.parameter_sets {
            self.reordering = info.reordering;
            self.interlaced = info.interlaced;
        }
        if self.interlaced {
            // openh264 takes field-coded slices for damage: refused as unsupported instead
            self.decoder = None;
            let mut out = lose_all(&mut self.waiting, &mut self.log_times_ns, || {
                VideoError::UnsupportedInterlaced
            });
            out.extend(lost(tag, VideoError::UnsupportedInterlaced));
            return out;
        }
        self.parameter_sets.remember(VideoFormat::H264, sample);
        self.b_frames |= info.b_slices;
        let mut out = Vec::new();
        if info.keyframe && self.decoder.is_none() {
            match new_decoder() {
                Ok(mut decoder) => {
                    if !info.parameter_sets && self.parameter_sets.covers(VideoFormat::H264) {
                        // Parameter sets alone give no picture; an error shows in the keyframe's
                        // decode.
                        let _ = decoder.decode(&self.parameter_sets.annex_b());
                    }
                    self.decoder = Some(decoder);
                }
                Err(why) => return lost(tag, why),
            }
        }
        let Some(decoder) = self.decoder.as_mut() else {
            let why = if self.started {
                VideoError::AwaitingKeyframe
            } else {
                VideoError::BeforeKeyframe
            };
            return lost(tag, why);
        };
        let flush = if self.reordering {
            Flush::NoFlush
        } else {
            Flush::Flush
        };
        let decoded = match decoder
            .decode_with_options(sample, DecodeOptions::new().flush_after_decode(flush))
        {
            Ok(Some(yuv)) => to_rgb(&yuv),
            Ok(None) => Ok(None),
            Err(e) => Err(e.to_string()),
        };
        match decoded {
            Ok(picture) => {
                self.waiting.push(Waiting { stamp_ns, tag });
                self.log_times_ns.push_back(log_time_ns);
                if let Some(rgb) = picture {
                    out.extend(self.picture_out(rgb));
                }
                if !self.reordering && !self.waiting.is_empty() {
                    // A stream shown as coded gives each sample its picture at once.
                    self.decoder = None;
                    out.extend(self.lose_waiting(|| VideoError::Damaged {
                        message: "it gave no picture".into(),
                    }));
                }
            }
            Err(message) => {
                out.extend(self.drain());
                out.extend(lost(tag, VideoError::Damaged { message }));
            }
        }
        out
    }

    /// The pictures still in the decoder at the end of the stream (or before it starts again
    /// after damage), in presentation order; samples left without one are lost.
    pub fn drain(&mut self) -> Vec<Outcome<T>> {
        let mut out = Vec::new();
        if let Some(mut decoder) = self.decoder.take() {
            let pictures: Vec<Result<Option<RgbImage>, String>> = match decoder.flush_remaining() {
                Ok(yuvs) => yuvs.iter().map(to_rgb).collect(),
                Err(_) => Vec::new(),
            };
            for picture in pictures.into_iter().filter_map(|p| p.ok().flatten()) {
                out.extend(self.picture_out(picture));
            }
        }
        out.extend(self.lose_waiting(|| VideoError::AwaitingKeyframe));
        out
    }

    /// The picture that came out, given to its sample: the earliest presentation time once
    /// B-frames were seen, else the first waiting.
    fn picture_out(&mut self, rgb: RgbImage) -> Option<Outcome<T>> {
        let index = if self.b_frames {
            (0..self.waiting.len()).min_by_key(|i| self.waiting[*i].stamp_ns)?
        } else if self.waiting.is_empty() {
            return None;
        } else {
            0
        };
        let sample = self.waiting.remove(index);
        let log_time_ns = self.log_times_ns.pop_front()?;
        self.started = true;
        Some(Outcome {
            tag: sample.tag,
            log_time_ns,
            picture: if rgb.width() > 0 && rgb.height() > 0 {
                Ok(rgb)
            } else {
                Err(VideoError::Damaged {
                    message: "it gave an empty picture".into(),
                })
            },
        })
    }

    /// Every waiting sample, lost for `why`.
    fn lose_waiting(&mut self, why: impl Fn() -> VideoError) -> Vec<Outcome<T>> {
        lose_all(&mut self.waiting, &mut self.log_times_ns, why)
    }
}

/// openh264's decoder, its reorder buffer flushed only when asked.
fn new_decoder() -> Result<openh264::decoder::Decoder, VideoError> {
    openh264::decoder::Decoder::with_api_config(
        openh264::OpenH264API::from_source(),
        DecoderConfig::new().flush_after_decode(Flush::NoFlush),
    )
    .map_err(|e| VideoError::Decoder {
        message: e.to_string(),
    })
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
