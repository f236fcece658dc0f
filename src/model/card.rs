//! Model cards (`NAME.json` beside `NAME.onnx`): the contract of a model, checked against its graph.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::{CardValueError, GraphMismatch, ModelError};
use crate::error::{Error, Result};

/// Scale, then per-channel mean and standard deviation (RGB order): `((x · scale) − mean) / std`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    pub scale: f32,
    pub mean: [f32; 3],
    pub std: [f32; 3],
}

/// The dissection-trajectory model: the last `frames` frames stacked on channels (oldest first),
/// `points` future 2-D points out, in model-input pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryCard {
    #[serde(default)]
    pub name: String,
    pub input: String,
    pub output: String,
    pub frames: usize,
    pub frame_interval_s: f64,
    pub height: u32,
    pub width: u32,
    pub normalization: Normalization,
    pub points: usize,
}

/// The confidence-map model: one frame in, a `[1, 1, H, W]` map out on the 0..`scale` range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfidenceCard {
    #[serde(default)]
    pub name: String,
    pub input: String,
    pub output: String,
    pub height: u32,
    pub width: u32,
    pub normalization: Normalization,
    /// The value the model gives on the optimal trajectory (255: RCMNet regresses 0..255).
    pub scale: f32,
}

/// A card of either task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "task", rename_all = "lowercase")]
pub enum ModelCard {
    Trajectory(TrajectoryCard),
    Confidence(ConfidenceCard),
}

/// A tensor as the graph declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSpec {
    pub name: String,
    /// `None` for a dimension the graph leaves symbolic.
    pub shape: Vec<Option<usize>>,
    pub is_f32: bool,
}

impl ModelCard {
    /// Reads `path` (a `.json` card) and checks its values.
    pub fn load(path: &Path) -> Result<ModelCard> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let card: ModelCard = serde_json::from_slice(&bytes)
            .map_err(|e| Error::model(path, ModelError::CardSyntax(e.to_string())))?;
        card.check()
            .map_err(|e| Error::model(path, ModelError::CardValue(e)))?;
        Ok(card)
    }

    fn check(&self) -> std::result::Result<(), CardValueError> {
        let (h, w, norm) = match self {
            ModelCard::Trajectory(c) => {
                if c.frames == 0 || c.points == 0 {
                    return Err(CardValueError::NoFramesOrPoints);
                }
                if !(c.frame_interval_s.is_finite() && c.frame_interval_s > 0.0) {
                    return Err(CardValueError::FrameInterval(c.frame_interval_s));
                }
                (c.height, c.width, &c.normalization)
            }
            ModelCard::Confidence(c) => {
                if !(c.scale.is_finite() && c.scale > 0.0) {
                    return Err(CardValueError::Scale(c.scale));
                }
                (c.height, c.width, &c.normalization)
            }
        };
        if h == 0 || w == 0 {
            return Err(CardValueError::NoPixels {
                width: w,
                height: h,
            });
        }
        if !(norm.scale.is_finite() && norm.std.iter().all(|s| s.is_finite() && *s > 0.0)) {
            return Err(CardValueError::Normalization);
        }
        Ok(())
    }

    /// The ONNX file beside a card (`NAME.json` → `NAME.onnx`).
    pub fn onnx_path(card_path: &Path) -> PathBuf {
        card_path.with_extension("onnx")
    }

    pub fn input_name(&self) -> &str {
        match self {
            ModelCard::Trajectory(c) => &c.input,
            ModelCard::Confidence(c) => &c.input,
        }
    }

    pub fn output_name(&self) -> &str {
        match self {
            ModelCard::Trajectory(c) => &c.output,
            ModelCard::Confidence(c) => &c.output,
        }
    }

    /// `[1, C, H, W]`.
    pub fn input_shape(&self) -> [usize; 4] {
        match self {
            ModelCard::Trajectory(c) => [1, 3 * c.frames, c.height as usize, c.width as usize],
            ModelCard::Confidence(c) => [1, 3, c.height as usize, c.width as usize],
        }
    }

    /// `[1, points, 2]` or `[1, 1, H, W]`.
    pub fn output_shape(&self) -> Vec<usize> {
        match self {
            ModelCard::Trajectory(c) => vec![1, c.points, 2],
            ModelCard::Confidence(c) => vec![1, 1, c.height as usize, c.width as usize],
        }
    }

    /// Checks the graph's input and output against the card: names, ranks, sizes, dtype.
    pub fn check_graph(
        &self,
        input: &TensorSpec,
        output: &TensorSpec,
    ) -> std::result::Result<(), ModelError> {
        let check = |what: &'static str, name: &str, want: &[usize], got: &TensorSpec| {
            let mismatch = |problem| ModelError::CardMismatch {
                what,
                name: name.to_owned(),
                problem,
            };
            if got.name != name {
                return Err(mismatch(GraphMismatch::Name {
                    graph: got.name.clone(),
                }));
            }
            if !got.is_f32 {
                return Err(mismatch(GraphMismatch::NotFloat32));
            }
            let fits = got.shape.len() == want.len()
                && got
                    .shape
                    .iter()
                    .zip(want)
                    .all(|(g, w)| g.is_none_or(|g| g == *w));
            if !fits {
                let shape: Vec<String> = got
                    .shape
                    .iter()
                    .map(|d| d.map_or("?".into(), |d| d.to_string()))
                    .collect();
                return Err(mismatch(GraphMismatch::Shape {
                    graph: shape.join(", "),
                    card: want.to_vec(),
                }));
            }
            Ok(())
        };
        check("input", self.input_name(), &self.input_shape(), input)?;
        check("output", self.output_name(), &self.output_shape(), output)
    }
}
