//! A deterministic stand-in for a model, so the pipeline is testable without any ONNX engine.

use super::card::ModelCard;
use super::{Backend, InferenceError};

/// Computes outputs from the input alone: trajectory points along a line set by the mean of each
/// frame's planes; confidence `clamp(128 + 40·x, 0, 255)` of the first plane's value `x`.
pub struct MockBackend {
    card: ModelCard,
    /// Give NaN outputs (to exercise the non-finite path).
    pub nan: bool,
    /// Sleep a random time up to this before answering (out-of-order completion in tests).
    pub delay_ms: u64,
}

impl MockBackend {
    pub fn new(card: ModelCard) -> MockBackend {
        MockBackend {
            card,
            nan: false,
            delay_ms: 0,
        }
    }

    pub fn with_delay_ms(mut self, ms: u64) -> MockBackend {
        self.delay_ms = ms;
        self
    }

    pub fn with_nan(mut self, nan: bool) -> MockBackend {
        self.nan = nan;
        self
    }
}

impl Backend for MockBackend {
    fn name(&self) -> &'static str {
        "mock"
    }

    fn run(&mut self, input: &[f32]) -> std::result::Result<Vec<f32>, InferenceError> {
        if self.delay_ms > 0 {
            let ms = rand::random_range(0..=self.delay_ms);
            std::thread::sleep(std::time::Duration::from_millis(ms));
        }
        let [_, c, h, w] = self.card.input_shape();
        if input.len() != c * h * w {
            return Err(InferenceError::Backend {
                backend: "mock",
                message: format!("input has {} values, expected {}", input.len(), c * h * w),
            });
        }
        let mut out: Vec<f32> = match &self.card {
            ModelCard::Trajectory(card) => {
                let plane = h * w;
                let mean =
                    |k: usize| input[k * plane..(k + 1) * plane].iter().sum::<f32>() / plane as f32;
                let (mx, my) = (mean(0) + mean(c - 3), mean(1) + mean(c - 2));
                (0..card.points)
                    .flat_map(|i| {
                        let s = (i + 1) as f32 / card.points as f32;
                        [
                            (w as f32 * (0.25 + 0.5 * s + 0.05 * mx)).clamp(0.0, w as f32),
                            (h as f32 * (0.5 + 0.1 * my * s)).clamp(0.0, h as f32),
                        ]
                    })
                    .collect()
            }
            ModelCard::Confidence(_) => input[..h * w]
                .iter()
                .map(|x| (128.0 + 40.0 * x).clamp(0.0, 255.0))
                .collect(),
        };
        if self.nan {
            out.iter_mut().for_each(|v| *v = f32::NAN);
        }
        Ok(out)
    }
}
