//! The embedded backend: `tract-onnx` (pure Rust), one optimised plan per model instance.

use std::path::Path;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::DimLike;

use super::card::{ModelCard, TensorSpec};
use super::error::ModelError;
use super::{Backend, InferenceError};

/// A tract failure at `stage` of loading.
fn graph_err<E: std::fmt::Display>(stage: &'static str) -> impl Fn(E) -> ModelError {
    move |e| ModelError::Graph {
        backend: "tract",
        stage,
        message: e.to_string(),
    }
}

fn run_err(e: impl std::fmt::Display) -> InferenceError {
    InferenceError::Backend {
        backend: "tract",
        message: e.to_string(),
    }
}

pub struct TractBackend {
    /// One state kept across runs (spawning a state per run grows the heap by ~17 KB a run).
    state: TypedSimpleState,
    shape: [usize; 4],
}

fn spec(
    model: &TypedModel,
    outlet: OutletId,
    name: String,
) -> std::result::Result<TensorSpec, ModelError> {
    let fact = model.outlet_fact(outlet).map_err(graph_err("type"))?;
    Ok(TensorSpec {
        name,
        shape: fact.shape.iter().map(|d| d.to_usize().ok()).collect(),
        is_f32: fact.datum_type == f32::datum_type(),
    })
}

impl TractBackend {
    /// Loads and optimises `path`; returns the graph's input and output as declared.
    pub fn load(
        path: &Path,
        card: &ModelCard,
    ) -> std::result::Result<(TractBackend, TensorSpec, TensorSpec), ModelError> {
        let shape = card.input_shape();
        let mut model = tract_onnx::onnx()
            .model_for_path(path)
            .map_err(graph_err("read"))?;
        if model.inputs.len() != 1 || model.outputs.len() != 1 {
            return Err(ModelError::GraphArity {
                inputs: model.inputs.len(),
                outputs: model.outputs.len(),
            });
        }
        // A graph with fixed sizes is checked as declared; symbolic sizes are pinned to the card's.
        let declared = model.input_fact(0).map_err(graph_err("read"))?.clone();
        let declared_shape = declared.shape.as_concrete_finite().ok().flatten();
        if declared_shape.is_none() {
            model
                .set_input_fact(0, f32::fact(shape).into())
                .map_err(graph_err("type"))?;
        }
        let typed = model.into_typed().map_err(graph_err("type"))?;
        let input_outlet = typed.input_outlets().map_err(graph_err("type"))?[0];
        let output_outlet = typed.output_outlets().map_err(graph_err("type"))?[0];
        let input_name = typed.node(input_outlet.node).name.clone();
        let output_name = typed
            .outlet_label(output_outlet)
            .map(str::to_owned)
            .unwrap_or_else(|| typed.node(output_outlet.node).name.clone());
        let mut input = spec(&typed, input_outlet, input_name)?;
        if let Some(dims) = declared_shape {
            input.shape = dims.into_iter().map(Some).collect();
        }
        let output = spec(&typed, output_outlet, output_name)?;
        let plan = typed
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(graph_err("optimise"))?;
        let state = plan.spawn().map_err(graph_err("start"))?;
        Ok((TractBackend { state, shape }, input, output))
    }
}

impl Backend for TractBackend {
    fn name(&self) -> &'static str {
        "tract"
    }

    fn run(&mut self, input: &[f32]) -> std::result::Result<Vec<f32>, InferenceError> {
        let array =
            tract_ndarray::Array4::from_shape_vec(self.shape, input.to_vec()).map_err(run_err)?;
        let outputs = self
            .state
            .run(tvec!(Tensor::from(array).into()))
            .map_err(run_err)?;
        let view = outputs[0].to_plain_array_view::<f32>().map_err(run_err)?;
        Ok(view.iter().copied().collect())
    }
}
