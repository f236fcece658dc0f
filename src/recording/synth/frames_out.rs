//! How synth writes its rendered frames: JPEG `CompressedImage`s (the default, and the demo), or
//! one H.264 stream of `CompressedVideo` samples (`synth --video h264`), the same pictures.

use image::RgbImage;

use crate::error::Result;
use crate::recording::messages::{ImageMsg, ImagePayload};
use crate::recording::profile::topics;
use crate::recording::video::{EncodeOptions, H264Encoder};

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

    /// The topic and message of the frame rendered at `stamp_ns` (frame time).
    pub(super) fn message(
        &mut self,
        image: &RgbImage,
        stamp_ns: u64,
        frame_id: &str,
    ) -> Result<(&'static str, ImageMsg)> {
        let (topic, payload) = match self {
            FramesOut::Jpeg { quality } => (
                topics::IMAGE_COMPRESSED,
                ImagePayload::Compressed {
                    format: "jpeg".into(),
                    data: super::encode_jpeg(image, *quality)?,
                },
            ),
            FramesOut::H264(encoder) => (
                topics::IMAGE_VIDEO,
                ImagePayload::Video {
                    format: "h264".into(),
                    data: encoder.encode(image, stamp_ns)?.data,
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
