//! The pixels of a de-identified clip (docs/design.md#de-identified-clips): every frame decoded,
//! the pixels outside the field of view blacked out ([`super::fov`]), the frames of `--blank`
//! replaced by black ones, frames that look out of the body flagged ([`tissue_share`]), and each
//! encoded again as it was recorded — a JPEG with its own quantisation tables and sampling, an
//! H.264 stream as H.264 (openh264, keyframes where the recording had them, at the recorded
//! bitrate), a PNG as PNG, raw rows in their own layout.

use std::collections::HashMap;
use std::sync::Arc;

use image::RgbImage;

use super::fov::{FieldOfView, FovFinder, FovMask};
use crate::error::{Error, Result};
use crate::jpeg::JpegLayout;
use crate::messages::{ImageMsg, ImagePayload, Message, check_raw_layout};
use crate::source::{ChannelMeta, McapFile, ReadOptions, SchemaRegistry, Source};
use crate::video::{EncodeOptions, H264Encoder, StreamDecoder, h264};

/// A pixel is tissue-coloured when its hue is red to pink (300° to 30°, through 0°) or the blue
/// of the submucosal injection's dye (190° to 260°), its saturation (HSV) at least this, and its
/// value at least [`TISSUE_MIN_VALUE`]: grey walls, steel and white drapes are not.
pub const TISSUE_MIN_SATURATION: f64 = 0.08;
pub const TISSUE_MIN_VALUE: f64 = 0.10;

/// A frame is flagged as out of the body when less than this share of its field of view is
/// tissue-coloured (the demo's frames: 0.77 at least).
pub const OUT_OF_BODY_BELOW: f64 = 0.35;

/// The rule, as `CLIP.deid.json` states it.
pub const OUT_OF_BODY_RULE: &str = "tissue-coloured pixels (hue 300-30 deg or 190-260 deg, HSV \
     saturation >= 0.08, value >= 0.10) below 35% of the field of view (every other pixel in x \
     and y)";

/// Frames sampled to find the field of view: one at least this often (log time).
const FOV_SAMPLE_EVERY_NS: u64 = 100_000_000;

/// Whether a pixel is tissue-coloured (see [`TISSUE_MIN_SATURATION`]).
pub fn is_tissue_coloured([r, g, b]: [u8; 3]) -> bool {
    let (max, min) = (r.max(g).max(b), r.min(g).min(b));
    let value = f64::from(max) / 255.0;
    if value < TISSUE_MIN_VALUE || max == 0 {
        return false;
    }
    let chroma = f64::from(max - min);
    if chroma / f64::from(max) < TISSUE_MIN_SATURATION {
        return false;
    }
    let (r, g, b) = (f64::from(r), f64::from(g), f64::from(b));
    let hue = if max as f64 == r {
        ((g - b) / chroma).rem_euclid(6.0)
    } else if max as f64 == g {
        (b - r) / chroma + 2.0
    } else {
        (r - g) / chroma + 4.0
    } * 60.0;
    !(30.0..300.0).contains(&hue) || (190.0..=260.0).contains(&hue)
}

/// The share of the pixels `mask` keeps (every other one in x and y) that are tissue-coloured.
pub fn tissue_share(rgb: &RgbImage, mask: &FovMask) -> f64 {
    let (mut tissue, mut all) = (0u64, 0u64);
    for y in (0..rgb.height()).step_by(2) {
        for x in (0..rgb.width()).step_by(2) {
            if mask.keeps(x, y) {
                all += 1;
                tissue += u64::from(is_tissue_coloured(rgb.get_pixel(x, y).0));
            }
        }
    }
    if all == 0 {
        0.0
    } else {
        tissue as f64 / all as f64
    }
}

/// Where the mask came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskSource {
    /// Found from the clip's frames.
    Found,
    /// `--mask FILE.png`.
    Given,
}

/// The mask as `CLIP.deid.json` records it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MaskRecord {
    pub source: MaskSource,
    pub width_px: u32,
    pub height_px: u32,
    pub kept_px: u64,
    /// `[left, top, right, bottom]`, right and bottom exclusive.
    pub bounding_box_px: [u32; 4],
    /// Found: the fitted shape that is the mask; given: the shape fitted to it (for the record:
    /// the given pixels are the mask).
    pub geometry: Option<FieldOfView>,
    /// Found: frames sampled.
    pub frames_sampled: Option<u32>,
}

/// The mask a clip's frames get.
#[derive(Debug, Clone)]
pub struct MaskUsed {
    pub mask: FovMask,
    pub record: MaskRecord,
}

impl MaskUsed {
    pub fn given(mask: FovMask) -> MaskUsed {
        let record = MaskRecord {
            source: MaskSource::Given,
            width_px: mask.width,
            height_px: mask.height,
            kept_px: mask.kept_px(),
            bounding_box_px: mask.bounding_box_px(),
            geometry: mask.fitted(),
            frames_sampled: None,
        };
        MaskUsed { mask, record }
    }

    fn found(fov: FieldOfView, mask: FovMask, frames: u32) -> MaskUsed {
        let record = MaskRecord {
            source: MaskSource::Found,
            width_px: mask.width,
            height_px: mask.height,
            kept_px: mask.kept_px(),
            bounding_box_px: mask.bounding_box_px(),
            geometry: Some(fov),
            frames_sampled: Some(frames),
        };
        MaskUsed { mask, record }
    }
}

/// A frame that looks out of the body: its time (seconds from the clip's start), its place
/// among the clip's frames, its tissue-coloured share.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FlaggedFrame {
    pub t_s: f64,
    pub frame: u64,
    pub tissue_share: f64,
}

/// What the first pass over the clip's frames found: the field of view (when asked) and the
/// video stream's rate and size (which its re-encoding keeps).
pub(crate) struct FrameSurvey {
    pub mask: Option<MaskUsed>,
    pub video: EncodeOptions,
}

/// Reads the image channel `topic` of `file` from `from_ns` to `end_ns` (log times): the field of
/// view from sampled frames when `find_fov`, and a video stream's bitrate and frame rate.
pub(crate) fn survey(
    file: &McapFile,
    topic: &str,
    from_ns: u64,
    end_ns: u64,
    find_fov: bool,
) -> Result<FrameSurvey> {
    let read = ReadOptions {
        start_ns: Some(from_ns),
        end_ns: Some(end_ns),
        topics: Some([topic.to_owned()].into()),
    };
    let mut registry = SchemaRegistry::default();
    let mut finder = FovFinder::default();
    let mut next_sample_ns = 0u64;
    let mut decoder: StreamDecoder<()> = StreamDecoder::default();
    let (mut video_bytes, mut video_samples) = (0u64, 0u64);
    let mut stamps: Option<(u64, u64)> = None;
    let sample = |finder: &mut FovFinder, next: &mut u64, t_ns: u64, rgb: &RgbImage| {
        if find_fov && t_ns >= *next {
            *next = t_ns + FOV_SAMPLE_EVERY_NS;
            finder.add(rgb)?;
        }
        Ok::<(), Error>(())
    };
    for raw in Source::new(file, read) {
        let Ok(decoder_of) = registry.decoder(&raw.channel) else {
            continue;
        };
        let Ok(Message::Image(img)) = decoder_of.decode(&raw.data) else {
            continue;
        };
        match &img.payload {
            ImagePayload::Video { format, data } => {
                video_bytes += data.len() as u64;
                video_samples += 1;
                stamps = Some(stamps.map_or((img.stamp_ns, img.stamp_ns), |(a, b)| {
                    (a.min(img.stamp_ns), b.max(img.stamp_ns))
                }));
                if find_fov {
                    for out in decoder.push((), raw.log_time_ns, img.stamp_ns, format, data) {
                        if let Ok(rgb) = out.picture {
                            sample(&mut finder, &mut next_sample_ns, out.log_time_ns, &rgb)?;
                        }
                    }
                }
            }
            _ if find_fov && raw.log_time_ns >= next_sample_ns => {
                if let Ok(rgb) = img.to_rgb() {
                    sample(&mut finder, &mut next_sample_ns, raw.log_time_ns, &rgb)?;
                }
            }
            _ => {}
        }
    }
    for out in decoder.drain() {
        if let Ok(rgb) = out.picture {
            sample(&mut finder, &mut next_sample_ns, out.log_time_ns, &rgb)?;
        }
    }
    let mut video = EncodeOptions::default().with_keyframe_every_s(f64::MAX);
    if let Some((first, last)) = stamps.filter(|_| video_samples > 1) {
        // (the samples span their stamps plus one frame interval)
        let interval_s = (last - first) as f64 / 1e9 / (video_samples - 1) as f64;
        let span_s = interval_s * video_samples as f64;
        if span_s > 0.0 {
            let kbps = (video_bytes as f64 * 8.0 / 1000.0 / span_s).ceil();
            video = video
                .with_bitrate_kbps((kbps as u32).max(100))
                .with_fps((1.0 / interval_s) as f32);
        }
    }
    let mask = if find_fov {
        let (fov, mask) = finder.finish()?;
        Some(MaskUsed::found(fov, mask, finder.frames))
    } else {
        None
    };
    Ok(FrameSurvey { mask, video })
}

/// A video sample waiting for its picture.
struct Waiting {
    stamp_ns: u64,
    frame_id: String,
    keyframe: bool,
}

/// One video channel being re-encoded.
struct VideoStream {
    channel: Arc<ChannelMeta>,
    decoder: StreamDecoder<Waiting>,
    encoder: Option<H264Encoder>,
}

/// A frame to write at its log time from the clip's start: the message, or why the recorded
/// frame gives none (it does not decode).
pub(crate) type FrameOut = (u64, std::result::Result<ImageMsg, String>);

/// The frames of one de-identified clip.
pub(crate) struct Frames {
    pub mask: MaskUsed,
    /// `--blank` ranges, nanoseconds from the clip's start, inclusive.
    blank_ns: Vec<(u64, u64)>,
    video_options: EncodeOptions,
    streams: HashMap<u16, VideoStream>,
    /// Frames written so far.
    pub frames: u64,
    pub flagged: Vec<FlaggedFrame>,
    pub blanked_s: Vec<f64>,
    /// The IJG quality of the first JPEG (and whether its tables are exactly IJG's).
    pub jpeg_quality: Option<(u8, bool)>,
    pub jpeg_frames: u64,
    pub video_frames: u64,
}

impl Frames {
    pub(crate) fn new(mask: MaskUsed, blank_ns: Vec<(u64, u64)>, video: EncodeOptions) -> Self {
        Frames {
            mask,
            blank_ns,
            video_options: video,
            streams: HashMap::new(),
            frames: 0,
            flagged: Vec::new(),
            blanked_s: Vec::new(),
            jpeg_quality: None,
            jpeg_frames: 0,
            video_frames: 0,
        }
    }

    pub(crate) fn video_options(&self) -> EncodeOptions {
        self.video_options
    }

    /// Whether `t_ns` (from the clip's start) is in a `--blank` range.
    pub(crate) fn blanked(&self, t_ns: u64) -> bool {
        self.blank_ns.iter().any(|(a, b)| (*a..=*b).contains(&t_ns))
    }

    /// The frame at `t_ns` (from the clip's start) blacked out: wholly when blanked, else outside
    /// the field of view (then flagged when it looks out of the body).
    fn pixels(&mut self, t_ns: u64, rgb: &mut RgbImage) -> Result<()> {
        let frame = self.frames;
        self.frames += 1;
        if self.blanked(t_ns) {
            rgb.fill(0);
            self.blanked_s.push(t_ns as f64 / 1e9);
            return Ok(());
        }
        self.mask.mask.apply(rgb)?;
        let share = tissue_share(rgb, &self.mask.mask);
        if share < OUT_OF_BODY_BELOW {
            self.flagged.push(FlaggedFrame {
                t_s: t_ns as f64 / 1e9,
                frame,
                tissue_share: share,
            });
        }
        Ok(())
    }

    /// The frames to write for the recorded image `img` at `t_ns` (from the clip's start) on
    /// `channel`: the image itself re-encoded, or for a video sample the pictures it completes
    /// (a stream with B-frames gives them later, in presentation order).
    pub(crate) fn image(
        &mut self,
        channel: &Arc<ChannelMeta>,
        t_ns: u64,
        img: ImageMsg,
    ) -> Result<Vec<FrameOut>> {
        let ImageMsg {
            stamp_ns,
            frame_id,
            payload,
        } = img;
        let payload = match payload {
            ImagePayload::Video { format, data } => {
                let stream = self
                    .streams
                    .entry(channel.id)
                    .or_insert_with(|| VideoStream {
                        channel: channel.clone(),
                        decoder: StreamDecoder::default(),
                        encoder: None,
                    });
                let waiting = Waiting {
                    stamp_ns,
                    frame_id,
                    keyframe: h264::inspect(&data).keyframe,
                };
                let outcomes = stream.decoder.push(waiting, t_ns, stamp_ns, &format, &data);
                return self.pictures(channel.id, outcomes);
            }
            ImagePayload::Compressed { format, data } => {
                let mut rgb = match image::load_from_memory(&data) {
                    Ok(decoded) => decoded.into_rgb8(),
                    Err(e) => return Ok(vec![(t_ns, Err(format!("{format} image: {e}")))]),
                };
                self.pixels(t_ns, &mut rgb)?;
                let data = if data.starts_with(&[0xFF, 0xD8]) {
                    let layout = match JpegLayout::read(&data) {
                        Ok(layout) => layout,
                        Err(e) => return Ok(vec![(t_ns, Err(format!("its JPEG markers: {e}")))]),
                    };
                    if self.jpeg_quality.is_none() {
                        self.jpeg_quality = layout.ijg_quality();
                    }
                    self.jpeg_frames += 1;
                    layout
                        .encode_like(&rgb)
                        .map_err(|e| Error::encode("a de-identified JPEG frame", e))?
                } else {
                    let mut bytes = std::io::Cursor::new(Vec::new());
                    rgb.write_to(&mut bytes, image::ImageFormat::Png)
                        .map_err(|e| Error::encode("a de-identified PNG frame", e.to_string()))?;
                    bytes.into_inner()
                };
                ImagePayload::Compressed { format, data }
            }
            ImagePayload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            } => {
                let enc = match check_raw_layout(width, height, &encoding, step, data.len()) {
                    Ok(enc) => enc,
                    Err(e) => return Ok(vec![(t_ns, Err(e.to_string()))]),
                };
                let recorded = ImageMsg {
                    stamp_ns,
                    frame_id: String::new(),
                    payload: ImagePayload::Raw {
                        width,
                        height,
                        encoding: encoding.clone(),
                        step,
                        data,
                    },
                };
                // (blacked out as RGB, written back in the recorded layout)
                let mut rgb = recorded.to_rgb()?;
                self.pixels(t_ns, &mut rgb)?;
                ImagePayload::Raw {
                    width,
                    height,
                    encoding,
                    step,
                    data: raw_from(&rgb, enc, step as usize, height as usize),
                }
            }
        };
        Ok(vec![(
            t_ns,
            Ok(ImageMsg {
                stamp_ns,
                frame_id,
                payload,
            }),
        )])
    }

    /// The decoded pictures of a video channel, blacked out and encoded again.
    fn pictures(
        &mut self,
        channel: u16,
        outcomes: Vec<crate::video::Outcome<Waiting>>,
    ) -> Result<Vec<FrameOut>> {
        let mut out = Vec::new();
        for outcome in outcomes {
            let mut rgb = match outcome.picture {
                Ok(rgb) => rgb,
                Err(why) => {
                    out.push((outcome.log_time_ns, Err(why.to_string())));
                    continue;
                }
            };
            self.pixels(outcome.log_time_ns, &mut rgb)?;
            let options = self.video_options;
            let stream = self.streams.get_mut(&channel).ok_or_else(|| {
                Error::invalid("a picture of a video channel that was never seen")
            })?;
            let encoder = match &mut stream.encoder {
                Some(encoder) => encoder,
                None => stream.encoder.insert(H264Encoder::new(options)?),
            };
            if outcome.tag.keyframe {
                encoder.force_keyframe();
            }
            let sample = encoder.encode_yuv(&to_yuv420(&rgb)?, outcome.tag.stamp_ns)?;
            self.video_frames += 1;
            out.push((
                outcome.log_time_ns,
                Ok(ImageMsg {
                    stamp_ns: outcome.tag.stamp_ns,
                    frame_id: outcome.tag.frame_id,
                    payload: ImagePayload::Video {
                        format: "h264".into(),
                        data: sample.data,
                    },
                }),
            ));
        }
        Ok(out)
    }

    /// The pictures still in the video decoders at the end of the clip, with their channels.
    pub(crate) fn finish(&mut self) -> Result<Vec<(Arc<ChannelMeta>, FrameOut)>> {
        let mut out = Vec::new();
        let ids: Vec<u16> = self.streams.keys().copied().collect();
        for id in ids {
            let (channel, outcomes) = {
                let stream = self.streams.get_mut(&id).expect("listed above");
                (stream.channel.clone(), stream.decoder.drain())
            };
            for frame in self.pictures(id, outcomes)? {
                out.push((channel.clone(), frame));
            }
        }
        Ok(out)
    }
}

/// `rgb` as 4:2:0 limited-range BT.601, rounded (`yuvutils-rs`): the exact inverse of the
/// decoder's conversion ([`crate::video`]), so a stream encoded again keeps its colours
/// (openh264's own conversion truncates: each generation darkened the frames by about a level).
fn to_yuv420(rgb: &RgbImage) -> Result<openh264::formats::YUVBuffer> {
    use yuvutils_rs::{
        YuvChromaSubsampling, YuvConversionMode, YuvPlanarImageMut, YuvRange, YuvStandardMatrix,
    };
    let (w, h) = rgb.dimensions();
    if w % 2 == 1 || h % 2 == 1 {
        return Err(Error::encode(
            "a de-identified H.264 frame",
            format!("a {w}x{h} frame: H.264 4:2:0 needs an even width and height"),
        ));
    }
    let mut planar = YuvPlanarImageMut::alloc(w, h, YuvChromaSubsampling::Yuv420);
    yuvutils_rs::rgb_to_yuv420(
        &mut planar,
        rgb.as_raw(),
        w * 3,
        YuvRange::Limited,
        YuvStandardMatrix::Bt601,
        YuvConversionMode::Balanced,
    )
    .map_err(|e| Error::encode("a de-identified H.264 frame", e.to_string()))?;
    let mut yuv = Vec::with_capacity((w * h * 3 / 2) as usize);
    yuv.extend_from_slice(planar.y_plane.borrow());
    yuv.extend_from_slice(planar.u_plane.borrow());
    yuv.extend_from_slice(planar.v_plane.borrow());
    Ok(openh264::formats::YUVBuffer::from_vec(
        yuv, w as usize, h as usize,
    ))
}

/// `rgb` written back in a raw layout (`step` bytes a row; BGR(A) and mono as recorded, alpha
/// opaque).
fn raw_from(
    rgb: &RgbImage,
    enc: crate::messages::PixelEncoding,
    step: usize,
    height: usize,
) -> Vec<u8> {
    use crate::messages::PixelEncoding as P;
    let mut data = vec![0u8; step * height];
    for (y, row) in rgb.rows().enumerate() {
        let out = &mut data[y * step..];
        for (x, px) in row.enumerate() {
            let [r, g, b] = px.0;
            match enc {
                P::Rgb8 => out[3 * x..3 * x + 3].copy_from_slice(&[r, g, b]),
                P::Bgr8 => out[3 * x..3 * x + 3].copy_from_slice(&[b, g, r]),
                P::Rgba8 => out[4 * x..4 * x + 4].copy_from_slice(&[r, g, b, 255]),
                P::Bgra8 => out[4 * x..4 * x + 4].copy_from_slice(&[b, g, r, 255]),
                P::Mono8 => out[x] = r,
            }
        }
    }
    data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tissue_colours_count_and_a_grey_room_does_not() {
        // The bug: a hue range that misses pink (wrapping through 0°) or the dye's blue, or one
        // that counts grey walls and steel as tissue.
        for tissue in [
            [204, 117, 102],
            [170, 120, 140],
            [150, 170, 220],
            [153, 43, 38],
        ] {
            assert!(is_tissue_coloured(tissue), "{tissue:?}");
        }
        for other in [
            [128, 128, 128],
            [150, 152, 158],
            [10, 5, 5],
            [90, 160, 90],
            [200, 200, 60],
        ] {
            assert!(!is_tissue_coloured(other), "{other:?}");
        }
    }
}
