//! The layouts the recordings open on: the replay's (endoscope view with overlays, kinematics,
//! the model inputs when logged, error curves, events, worst frames, episode curves and summary) and the robustness
//! recording's (one tab per corruption, one view per severity).

use crate::sdk::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, Spatial2DView, Tabs, TextDocumentView, TextLogView,
    TimeSeriesView, Vertical,
};

use super::layout;
use esd_core::corrupt::{Corruption, Severity};
use esd_core::metrics::Metric;

/// A view's content: the curve of `metric` (one the metric table gives a curve).
fn curve(metric: Metric) -> String {
    format!("/{}", layout::metric_path(metric).unwrap_or_default())
}

/// The replay's layout: the endoscope view with its overlays and the kinematics on the left (and,
/// with `inputs_frames` = the trajectory card's frame count, the model inputs); the error curves
/// and the event log (with the summary) on the right.
pub fn replay(inputs_frames: Option<usize>, compare: bool) -> Blueprint {
    let endoscope: ContainerLike = if compare {
        // A's view and B's view of the same frame, ground truth, margin and tips.
        let all = format!("+ /{}/**", layout::ENDOSCOPE);
        let a = Spatial2DView::new("Endoscope (A)")
            .with_origin(layout::ENDOSCOPE)
            .with_contents([all.clone(), format!("- /{}/**", layout::COMPARE)]);
        let b = Spatial2DView::new("Endoscope (B)")
            .with_origin(layout::ENDOSCOPE)
            .with_contents([
                all,
                format!("- /{}/**", layout::TRAJECTORY_PREDICTED),
                format!("- /{}/**", layout::CONFIDENCE_PREDICTED),
            ]);
        Horizontal::new([a.into(), b.into()]).into()
    } else {
        Spatial2DView::new("Endoscope")
            .with_origin(layout::ENDOSCOPE)
            .into()
    };
    let kinematics = TimeSeriesView::new("Kinematics").with_origin(layout::KINEMATICS);
    let trajectory =
        TimeSeriesView::new("Trajectory error (px)").with_origin(layout::METRICS_TRAJECTORY);
    let mae = TimeSeriesView::new("Confidence MAE")
        .with_contents([curve(Metric::Mae), curve(Metric::Mse)]);
    let unit = TimeSeriesView::new("IoU, knife-tip confidence (0..1)")
        .with_contents([curve(Metric::Iou), format!("/{}", layout::TIP_CONFIDENCE)]);
    let log = Tabs::new([
        TextLogView::new("Events")
            .with_origin(layout::EVENTS)
            .into(),
        TextLogView::new("Worst frames")
            .with_origin(layout::WORST)
            .into(),
        TextDocumentView::new("Summary")
            .with_origin(layout::SUMMARY)
            .into(),
        TimeSeriesView::new("Episodes (1: in an episode)")
            .with_origin(layout::EPISODES)
            .into(),
    ]);
    let left = match inputs_frames {
        Some(frames) => {
            let inputs = Horizontal::new(
                layout::trajectory_inputs(frames)
                    .into_iter()
                    .chain([layout::INPUT_CONFIDENCE.to_string()])
                    .map(|origin| input_view(&origin)),
            );
            Vertical::new([endoscope, inputs.into(), kinematics.into()])
                .with_row_shares([3.0, 1.0, 1.0])
        }
        None => Vertical::new([endoscope, kinematics.into()]).with_row_shares([3.0, 1.0]),
    };
    let mut right: Vec<ContainerLike> = vec![trajectory.into(), mae.into(), unit.into()];
    let mut shares = vec![1.0, 1.0, 1.0];
    if compare {
        right.push(
            TimeSeriesView::new("A/B delta (B − A)")
                .with_origin(layout::DELTA)
                .into(),
        );
        shares.push(1.0);
    }
    right.push(log.into());
    shares.push(1.2);
    let right = Vertical::new(right).with_row_shares(shares);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
        .with_auto_views(false)
}

/// A model input's view, named by its path below `inputs/`.
fn input_view(origin: &str) -> ContainerLike {
    let name = origin
        .strip_prefix(layout::INPUTS)
        .map_or(origin, |s| s.trim_start_matches('/'));
    Spatial2DView::new(name).with_origin(origin).into()
}

/// The robustness recording's layout: the clean frames beside the MAE-by-severity curves, then
/// one tab per corruption with one view per severity.
pub fn robustness(corruptions: &[Corruption], severities: &[Severity]) -> Blueprint {
    let curves = TimeSeriesView::new("MAE by severity").with_origin(layout::ROBUSTNESS_MAE);
    let clean = Horizontal::new([
        Spatial2DView::new("clean")
            .with_origin(layout::condition(None))
            .into(),
        curves.into(),
    ]);
    let tabs = std::iter::once(clean.into()).chain(corruptions.iter().map(|c| {
        Grid::new(severities.iter().map(|s| {
            Spatial2DView::new(format!("{} {}", c.name(), s.get()))
                .with_origin(layout::condition(Some((*c, *s))))
                .into()
        }))
        .into()
    }));
    Blueprint::new(Tabs::new(tabs)).with_auto_views(false)
}
