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
        let card = ModelCard::parse(&bytes)
            .map_err(|why| Error::model(path, ModelError::CardSyntax(why)))?;
        card.check()
            .map_err(|e| Error::model(path, ModelError::CardValue(e)))?;
        Ok(card)
    }

    /// The card in `bytes`, or why not, naming the field of a value of the wrong type (serde's
    /// errors of the task-tagged enum name none: the card is read as JSON, then as its task's
    /// struct with the path tracked).
    fn parse(bytes: &[u8]) -> std::result::Result<ModelCard, String> {
        let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
        fn read<T: serde::de::DeserializeOwned>(
            value: &serde_json::Value,
        ) -> std::result::Result<T, String> {
            serde_path_to_error::deserialize(value).map_err(|e| match e.path().to_string() {
                root if root == "." => e.inner().to_string(),
                field => format!("{field}: {}", e.inner()),
            })
        }
        match value.get("task").map(|t| t.as_str()) {
            Some(Some("trajectory")) => read(&value).map(ModelCard::Trajectory),
            Some(Some("confidence")) => read(&value).map(ModelCard::Confidence),
            Some(Some(other)) => Err(format!(
                "task: unknown task `{other}`, expected `trajectory` or `confidence`"
            )),
            Some(None) => Err("task: expected a string, `trajectory` or `confidence`".into()),
            None => Err("missing field `task` (`trajectory` or `confidence`)".into()),
        }
    }

    /// Every value in its range, the first one out of it named by its field.
    fn check(&self) -> std::result::Result<(), CardValueError> {
        use CardValueError::*;
        let at_least_one = |field, value: u64| match value {
            0 => Err(AtLeastOne { field, value }),
            _ => Ok(()),
        };
        let positive = |field, value: f64| match value.is_finite() && value > 0.0 {
            true => Ok(()),
            false => Err(NotPositive { field, value }),
        };
        let (h, w, norm) = match self {
            ModelCard::Trajectory(c) => {
                at_least_one("frames", c.frames as u64)?;
                at_least_one("points", c.points as u64)?;
                positive("frame_interval_s", c.frame_interval_s)?;
                (c.height, c.width, &c.normalization)
            }
            ModelCard::Confidence(c) => {
                positive("scale", f64::from(c.scale))?;
                (c.height, c.width, &c.normalization)
            }
        };
        at_least_one("height", h.into())?;
        at_least_one("width", w.into())?;
        // A zero or negative scale maps every pixel to one value, or inverts the image.
        positive("normalization.scale", f64::from(norm.scale))?;
        if !norm.mean.iter().all(|m| m.is_finite()) {
            return Err(NotFiniteRgb {
                field: "normalization.mean",
                values: norm.mean,
            });
        }
        if !norm.std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(NotPositiveRgb {
                field: "normalization.std",
                values: norm.std,
            });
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
