//! The expert annotation of one frame (`esd.DissectionAnnotation`): trajectories and safety margins,
//! their geometry and their checks. It sits below both the recording and the ground truth.

pub mod shape;
mod validate;

pub use validate::{AnnotationProblem, Shape, validate};

use serde::{Deserialize, Serialize};

/// A point in image pixels: x right, y down, origin at the top-left corner of the top-left pixel
/// (pixel centres at i + 0.5).
pub type PointPx = [f64; 2];

/// Schema name of the annotation channel.
pub const SCHEMA_NAME: &str = "esd.DissectionAnnotation";

/// One annotated frame, as recorded on `/annotations/dissection` (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DissectionAnnotation {
    /// Log time of the annotated image message.
    pub image_timestamp_ns: u64,
    /// Pixel frame of the coordinates.
    pub image_width: u32,
    pub image_height: u32,
    /// Optimal dissection trajectories: polylines of >= 2 points, in dissection order.
    pub trajectories: Vec<Vec<PointPx>>,
    /// Closed polygons bounding the dissection area (the last vertex joins the first).
    pub safety_margins: Vec<Vec<PointPx>>,
    /// Clip id, e.g. `video_050744/clip_0012`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<String>,
}

impl DissectionAnnotation {
    /// The same annotation in another pixel frame (annotations are scaled, never their bitmaps).
    pub fn scaled_to(&self, width: u32, height: u32) -> DissectionAnnotation {
        let sx = f64::from(width) / f64::from(self.image_width.max(1));
        let sy = f64::from(height) / f64::from(self.image_height.max(1));
        let scale = |lines: &[Vec<PointPx>]| -> Vec<Vec<PointPx>> {
            lines
                .iter()
                .map(|l| l.iter().map(|p| [p[0] * sx, p[1] * sy]).collect())
                .collect()
        };
        DissectionAnnotation {
            image_timestamp_ns: self.image_timestamp_ns,
            image_width: width,
            image_height: height,
            trajectories: scale(&self.trajectories),
            safety_margins: scale(&self.safety_margins),
            clip: self.clip.clone(),
        }
    }
}
