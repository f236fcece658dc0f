//! The decoded messages of the recording profile, independent of their wire encoding.

use crate::jpeg::{Reduced, decode_covering};
use esd_core::annotation::DissectionAnnotation;

/// Pixel layout of an uncompressed image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum PixelEncoding {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
    Mono8,
}

impl PixelEncoding {
    /// A recorded encoding name; OpenCV's `8UC3`/`8UC4` (as `cv_bridge` publishes them) are in
    /// OpenCV's channel order, BGR(A).
    pub fn parse(name: &str) -> Option<PixelEncoding> {
        Some(match name {
            "rgb8" => PixelEncoding::Rgb8,
            "bgr8" | "8UC3" => PixelEncoding::Bgr8,
            "rgba8" => PixelEncoding::Rgba8,
            "bgra8" | "8UC4" => PixelEncoding::Bgra8,
            "mono8" | "8UC1" => PixelEncoding::Mono8,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            PixelEncoding::Rgb8 => "rgb8",
            PixelEncoding::Bgr8 => "bgr8",
            PixelEncoding::Rgba8 => "rgba8",
            PixelEncoding::Bgra8 => "bgra8",
            PixelEncoding::Mono8 => "mono8",
        }
    }

    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            PixelEncoding::Rgb8 | PixelEncoding::Bgr8 => 3,
            PixelEncoding::Rgba8 | PixelEncoding::Bgra8 => 4,
            PixelEncoding::Mono8 => 1,
        }
    }
}

/// The pixels of an image message, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub enum ImagePayload {
    /// Encoded bytes (`format` is `jpeg` or `png`), kept as recorded so they can be logged unchanged.
    Compressed { format: String, data: Vec<u8> },
    /// One sample of a compressed video stream (`format` is `h264`, `h265`, `vp9`, `av1`; H.264 in
    /// Annex B), kept as recorded; its pixels come from the stream's decoder
    /// ([`crate::video`]), which needs the samples before it.
    Video { format: String, data: Vec<u8> },
    /// Uncompressed rows; `encoding` is the recorded name (`rgb8`, `bgr8`, ...).
    Raw {
        width: u32,
        height: u32,
        encoding: String,
        step: u32,
        data: Vec<u8>,
    },
}

/// Why an image message gives no pixels.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PixelError {
    #[error("unsupported pixel encoding {0:?}")]
    UnsupportedEncoding(String),
    #[error("zero-sized image ({width}x{height})")]
    ZeroSized { width: u32, height: u32 },
    #[error("step {step} is shorter than a row of {row} bytes")]
    ShortStep { step: u32, row: u64 },
    #[error("{width}x{height} {encoding} needs {need} bytes, the message has {len}")]
    Truncated {
        width: u32,
        height: u32,
        encoding: String,
        need: u64,
        len: usize,
    },
    #[error("{format:?} data of {len} bytes is no known image")]
    UnknownFormat { format: String, len: usize },
    #[error("{format} image: {message}")]
    Compressed { format: String, message: String },
    #[error("a {format} video sample has no pixels of its own (its stream's decoder gives them)")]
    VideoSample { format: String },
}

/// Checks that raw rows of `width` x `height` pixels in `encoding`, `step` bytes apart, fit in
/// `len` bytes; returns the pixel encoding.
pub fn check_raw_layout(
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    len: usize,
) -> Result<PixelEncoding, PixelError> {
    let enc = PixelEncoding::parse(encoding)
        .ok_or_else(|| PixelError::UnsupportedEncoding(encoding.to_owned()))?;
    if width == 0 || height == 0 {
        return Err(PixelError::ZeroSized { width, height });
    }
    let row = u64::from(width) * u64::from(enc.bytes_per_pixel());
    if u64::from(step) < row {
        return Err(PixelError::ShortStep { step, row });
    }
    let need = u64::from(step) * u64::from(height - 1) + row;
    if (len as u64) < need {
        return Err(PixelError::Truncated {
            width,
            height,
            encoding: encoding.to_owned(),
            need,
            len,
        });
    }
    Ok(enc)
}

/// An endoscope frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub payload: ImagePayload,
}

impl ImageMsg {
    /// The pixels as RGB, a JPEG decoded at the largest DCT reduction (1/2, 1/4, 1/8) whose
    /// sides are still at least `min_width` x `min_height` ([`crate::jpeg`]); any other
    /// image as [`ImageMsg::to_rgb`] gives it (reduction 1).
    pub fn to_rgb_covering(&self, min_width: u32, min_height: u32) -> Result<Reduced, PixelError> {
        if let ImagePayload::Compressed { format, data } = &self.payload
            && data.starts_with(&[0xFF, 0xD8, 0xFF])
        {
            let reduced = decode_covering(data, min_width, min_height).map_err(|message| {
                PixelError::Compressed {
                    format: format.clone(),
                    message,
                }
            })?;
            if let Some(r) = reduced {
                return Ok(r);
            }
        }
        Ok(Reduced {
            rgb: self.to_rgb()?,
            reduction: 1,
            warning: None,
        })
    }

    /// The pixels as RGB: compressed data decoded, raw rows converted (BGR/BGRA/mono to RGB).
    pub fn to_rgb(&self) -> Result<image::RgbImage, PixelError> {
        match &self.payload {
            ImagePayload::Compressed { format, data } => image::load_from_memory(data)
                .map(image::DynamicImage::into_rgb8)
                .map_err(|e| PixelError::Compressed {
                    format: format.clone(),
                    message: e.to_string(),
                }),
            ImagePayload::Video { format, .. } => Err(PixelError::VideoSample {
                format: format.clone(),
            }),
            ImagePayload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            } => {
                let enc = check_raw_layout(*width, *height, encoding, *step, data.len())?;
                let (w, step) = (*width as usize, *step as usize);
                let bpp = enc.bytes_per_pixel() as usize;
                let mut out = image::RgbImage::new(*width, *height);
                for (y, row) in out.rows_mut().enumerate() {
                    let src = &data[y * step..y * step + w * bpp];
                    for (px, s) in row.zip(src.chunks_exact(bpp)) {
                        px.0 = match enc {
                            PixelEncoding::Rgb8 | PixelEncoding::Rgba8 => [s[0], s[1], s[2]],
                            PixelEncoding::Bgr8 | PixelEncoding::Bgra8 => [s[2], s[1], s[0]],
                            PixelEncoding::Mono8 => [s[0], s[0], s[0]],
                        };
                    }
                }
                Ok(out)
            }
        }
    }
}

/// `sensor_msgs/msg/JointState`: one arm's joints (radians or metres) and gripper.
#[derive(Debug, Clone, PartialEq)]
pub struct JointStateMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// An instrument tip pose in the camera frame (metres; quaternion x, y, z, w).
#[derive(Debug, Clone, PartialEq)]
pub struct TipPoseMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub position_m: [f64; 3],
    pub orientation_xyzw: [f64; 4],
}

/// A pinhole camera model (`sensor_msgs/msg/CameraInfo`, `foxglove.CameraCalibration`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModelMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    /// Intrinsics, row-major 3x3.
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3x3.
    pub r: [f64; 9],
    /// Projection, row-major 3x4.
    pub p: [f64; 12],
}

impl CameraModelMsg {
    /// An undistorted pinhole model with the given focal lengths and principal point (ROS pixel
    /// convention: the centre of the top-left pixel is (0, 0)).
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        CameraModelMsg {
            stamp_ns: 0,
            frame_id: "endoscope_optical".into(),
            width,
            height,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }

    /// Projects a point in the camera frame (metres, z forward) to image pixels in the profile's
    /// convention (pixel centres at i + 0.5). Distortion is ignored (the profile records rectified
    /// frames); `None` behind the camera.
    pub fn project_to_image_px(&self, point_in_camera_m: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = point_in_camera_m;
        if z.is_nan() || z <= 1e-9 || !x.is_finite() || !y.is_finite() {
            return None;
        }
        let [fx, _, cx, _, fy, cy, ..] = self.k;
        Some([fx * x / z + cx + 0.5, fy * y / z + cy + 0.5])
    }

    /// The point at depth `z_m` that projects to `image_px` (the inverse of `project_to_image_px`).
    pub fn back_project(&self, image_px: [f64; 2], z_m: f64) -> [f64; 3] {
        let [fx, _, cx, _, fy, cy, ..] = self.k;
        [
            (image_px[0] - 0.5 - cx) * z_m / fx,
            (image_px[1] - 0.5 - cy) * z_m / fy,
            z_m,
        ]
    }
}

/// One decoded message of a role the replay understands.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Image(ImageMsg),
    JointState(JointStateMsg),
    TipPose(TipPoseMsg),
    CameraModel(CameraModelMsg),
    Annotation(DissectionAnnotation),
}
