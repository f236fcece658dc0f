//! The recording's properties (docs/design.md#rerun-layout): the procedure, the models, the
//! frames, every metric's mean / median / p90 / max (from the one metric table), the episodes per
//! kind, the worst frame per metric and the A/B verdict with its intervals — the report's own
//! numbers, what a catalog's segment table shows and sorts (`property:<group>:<field>`).

use crate::sdk::{self, AnyValues, RecordingStream};
use strum::IntoEnumIterator;

use super::rerun_err;
use crate::error::Result;
use esd_core::metrics::{METRICS, paper_metrics};
use esd_pipeline::EventKind;
use esd_report::report::Report;

/// One property group's fields, built up and sent as one `AnyValues` (a field name Rerun refuses
/// is the error `send` returns).
struct Group {
    values: AnyValues,
    refused: Option<String>,
}

impl Group {
    fn new() -> Group {
        Group {
            values: AnyValues::default(),
            refused: None,
        }
    }

    fn with<C: sdk::Component>(
        mut self,
        field: &str,
        values: impl IntoIterator<Item = impl Into<C>>,
    ) -> Group {
        match sdk::ComponentIdentifier::try_from(field.to_owned()) {
            Ok(id) => self.values = self.values.with_component::<C>(id, values),
            Err(e) => self.refused = Some(format!("property field {field:?}: {e}")),
        }
        self
    }

    fn number(self, field: &str, value: f64) -> Group {
        self.with::<sdk::components::Scalar>(field, [value])
    }

    /// A number when there is one (a metric no frame had leaves no field, not a NaN).
    fn maybe(self, field: &str, value: Option<f64>) -> Group {
        match value {
            Some(v) if v.is_finite() => self.number(field, v),
            _ => self,
        }
    }

    fn texts<S: Into<String>>(self, field: &str, values: impl IntoIterator<Item = S>) -> Group {
        let values: Vec<String> = values.into_iter().map(Into::into).collect();
        self.with::<sdk::components::Text>(field, values)
    }

    fn send(self, rec: &RecordingStream, name: &str) -> Result<()> {
        if let Some(why) = self.refused {
            return Err(rerun_err(why));
        }
        rec.send_property(name, &self.values).map_err(rerun_err)
    }
}

/// Sends the report's numbers as the recording's properties.
pub fn send(rec: &RecordingStream, report: &Report) -> Result<()> {
    let s = &report.setup;
    let [width, height] = report.frame_px.unwrap_or([0, 0]);
    Group::new()
        .texts("recordings", s.recordings.iter().cloned())
        .texts("recording_sha256", s.recording_sha256.iter().cloned())
        .number("duration_s", report.duration_s)
        .number("frame_width", f64::from(width))
        .number("frame_height", f64::from(height))
        .number("frames", report.frames_total as f64)
        .number("frames_annotated", report.frames_annotated as f64)
        .number("frames_failed", report.frames_failed as f64)
        .send(rec, "procedure")?;
    Group::new()
        .texts("trajectory", [s.trajectory_model.clone()])
        .texts("trajectory_sha256", [s.trajectory_model_sha256.clone()])
        .texts("confidence", [s.confidence_model.clone()])
        .texts("confidence_sha256", [s.confidence_model_sha256.clone()])
        .texts("backend", [s.backend.clone()])
        .send(rec, "models")?;

    let mut metrics = Group::new();
    for spec in METRICS {
        let Some(m) = report.summary.metrics.get(&spec.metric) else {
            continue;
        };
        let key = spec.key;
        metrics = metrics
            .maybe(&format!("{key}_mean"), m.mean)
            .maybe(&format!("{key}_median"), m.median)
            .maybe(&format!("{key}_p90"), m.p90)
            .maybe(&format!("{key}_max"), m.max);
    }
    metrics.send(rec, "metrics")?;

    let mut episodes = Group::new();
    for kind in EventKind::iter() {
        let of_kind = report.events.iter().filter(|e| e.kind == kind);
        let name: &str = kind.into();
        episodes = episodes
            .number(name, of_kind.clone().count() as f64)
            .number(
                &format!("{name}_s"),
                of_kind.fold(0.0, |s, e| s + e.duration_s),
            );
    }
    episodes.send(rec, "episodes")?;

    let first_ns = report
        .frames
        .iter()
        .map(|f| f.log_time_ns)
        .min()
        .unwrap_or(0);
    let mut worst = Group::new();
    for m in paper_metrics() {
        let Some(w) = report.worst_frames.get(m).and_then(|w| w.first()) else {
            continue;
        };
        let key = m.name();
        worst = worst
            .number(&format!("{key}_frame"), w.frame as f64)
            .number(
                &format!("{key}_time_s"),
                w.log_time_ns.saturating_sub(first_ns) as f64 / 1e9,
            )
            .number(&format!("{key}_value"), w.value);
    }
    worst.send(rec, "worst")?;

    if let Some(c) = &report.compare {
        let mut ab = Group::new()
            .texts("verdict", [c.verdict.name()])
            .texts("trajectory_model_b", [c.trajectory_model_b.clone()])
            .texts("confidence_model_b", [c.confidence_model_b.clone()]);
        for (m, st) in &c.stats {
            let key = m.name();
            ab = ab
                .number(&format!("{key}_clips"), st.clips as f64)
                .maybe(&format!("{key}_delta"), st.mean_delta)
                .maybe(&format!("{key}_low"), st.interval.map(|i| i.low))
                .maybe(&format!("{key}_high"), st.interval.map(|i| i.high))
                .maybe(&format!("{key}_p"), st.wilcoxon.map(|w| w.p_value));
        }
        ab.send(rec, "compare")?;
    }
    Ok(())
}
