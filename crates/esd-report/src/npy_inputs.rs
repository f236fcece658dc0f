//! The models' input tensors of each frame as `.npy` files (`eval --dump-inputs`): exactly what
//! the models see, the calibration set of `training/quantize.py`.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use esd_model::card::{ConfidenceCard, TrajectoryCard};
use esd_model::preprocess::planes_of;
use esd_pipeline::FrameResult;

/// Writes `DIR/confidence/NNNNNN.npy` (`[1, 3, H, W]`) and `DIR/trajectory/NNNNNN.npy`
/// (`[1, 3·N, H, W]`, the context frames oldest first) of every frame, float32, normalised.
pub struct InputDump {
    confidence_dir: PathBuf,
    trajectory_dir: PathBuf,
    confidence: ConfidenceCard,
    trajectory: TrajectoryCard,
}

impl InputDump {
    /// Creates the two folders under `dir`.
    pub fn create(
        dir: &Path,
        trajectory: &TrajectoryCard,
        confidence: &ConfidenceCard,
    ) -> Result<InputDump> {
        let (confidence_dir, trajectory_dir) = (dir.join("confidence"), dir.join("trajectory"));
        for d in [&confidence_dir, &trajectory_dir] {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        Ok(InputDump {
            confidence_dir,
            trajectory_dir,
            confidence: confidence.clone(),
            trajectory: trajectory.clone(),
        })
    }

    /// The frame's two inputs (none for a frame that failed before its inputs were made; the run
    /// must keep its inputs, `FrameOptions::keep_inputs`).
    pub fn write(&self, frame: &FrameResult) -> Result<()> {
        let Some(inputs) = &frame.inputs else {
            return Ok(());
        };
        let name = format!("{:06}.npy", frame.record.frame);
        let (c, t) = (&self.confidence, &self.trajectory);
        let confidence = planes_of(
            std::iter::once(&inputs.confidence),
            c.width,
            c.height,
            &c.normalization,
        );
        write(
            &self.confidence_dir.join(&name),
            confidence,
            3,
            c.width,
            c.height,
        )?;
        let trajectory = planes_of(
            inputs.trajectory.iter().map(|f| f.as_ref()),
            t.width,
            t.height,
            &t.normalization,
        );
        let channels = 3 * inputs.trajectory.len();
        write(
            &self.trajectory_dir.join(&name),
            trajectory,
            channels,
            t.width,
            t.height,
        )
    }
}

/// A float32 C-order array as an `.npy` file (format 1.0: the magic, a little-endian header
/// length, a Python dict literal padded to 64 bytes, the values little-endian). Written here: the
/// `ndarray-npy` crate pulls a Python-literal parser (pest) for this one header.
fn write(path: &Path, values: Vec<f32>, channels: usize, width: u32, height: u32) -> Result<()> {
    let shape = [1, channels, height as usize, width as usize];
    assert_eq!(values.len(), shape.iter().product::<usize>());
    let bytes = npy_bytes(&values, &shape);
    let mut file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    file.write_all(&bytes).map_err(|e| Error::io(path, e))
}

fn npy_bytes(values: &[f32], shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    // Magic (6) + version (2) + length (2) + header + '\n', a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 4 * values.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}
