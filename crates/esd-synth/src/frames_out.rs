//! How synth writes its rendered frames: JPEG `CompressedImage`s (the default, and the demo), or
//! one H.264 stream of `CompressedVideo` samples (`synth --video h264`), the same pictures. A JPEG
//! is encoded by the worker that rendered the frame; H.264 needs the frames in order, so the
//! worker hands over the pixels and the writer's thread encodes them.

use image::RgbImage;

use crate::error::Result;
use esd_recording::messages::{ImageMsg, ImagePayload};
use esd_recording::profile::topics;
use esd_recording::video::{EncodeOptions, H264Encoder};

/// A rendered frame as a worker hands it to the writer.
pub(super) enum Rendered {
    Jpeg(Vec<u8>),
    Pixels(RgbImage),
}

/// The frames' encoder.
pub(super) enum FramesOut {
    Jpeg { quality: u8 },
    H264(Box<H264Encoder>),
}

impl FramesOut {
    pub(super) fn new(video: Option<EncodeOptions>, jpeg_quality: u8) -> Result<FramesOut> {
        Ok(match video {
            None => FramesOut::Jpeg {
                quality: jpeg_quality,
            },
            Some(options) => FramesOut::H264(Box::new(H264Encoder::new(options)?)),
        })
    }

    /// The worker's part: a JPEG encoded, or the pixels kept for the stream's encoder.
    pub(super) fn worker_side(video: bool, image: &RgbImage, jpeg_quality: u8) -> Result<Rendered> {
        Ok(if video {
            Rendered::Pixels(image.clone())
        } else {
            Rendered::Jpeg(super::encode_jpeg(image, jpeg_quality)?)
        })
    }

    /// The topic and message of the frame rendered at `stamp_ns` (frame time), in frame order: a
    /// worker's JPEG as it is, pixels through this stream's encoder.
    pub(super) fn message(
        &mut self,
        rendered: Rendered,
        stamp_ns: u64,
        frame_id: &str,
    ) -> Result<(&'static str, ImageMsg)> {
        let (topic, payload) = match (self, rendered) {
            (FramesOut::H264(encoder), Rendered::Pixels(image)) => (
                topics::IMAGE_VIDEO,
                ImagePayload::Video {
                    format: "h264".into(),
                    data: encoder.encode(&image, stamp_ns)?.data,
                },
            ),
            (FramesOut::Jpeg { quality }, Rendered::Pixels(image)) => (
                topics::IMAGE_COMPRESSED,
                ImagePayload::Compressed {
                    format: "jpeg".into(),
                    data: super::encode_jpeg(&image, *quality)?,
                },
            ),
            (_, Rendered::Jpeg(data)) => (
                topics::IMAGE_COMPRESSED,
                ImagePayload::Compressed {
                    format: "jpeg".into(),
                    data,
                },
            ),
        };
        Ok((
            topic,
            ImageMsg {
                stamp_ns,
                frame_id: frame_id.to_owned(),
                payload,
            },
        ))
    }
}
