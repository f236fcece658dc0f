//! The layouts the recordings open on — the replay's (endoscope view with overlays, kinematics one
//! plot per arm and unit, the model inputs when logged, the error curves one unit per plot, events,
//! worst frames, episode curves and summary) and the robustness recording's (one tab per
//! corruption, one view per severity) — and how a layout is sent: its image views framed to the
//! frame (docs/design.md#rerun-layout).

use crate::sdk::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Grid, Horizontal, Spatial2DView, Tabs,
    TextDocumentView, TextLogView, TimeSeriesView, Vertical,
};
use crate::sdk::external::re_log_types::BlueprintActivationCommand;
use crate::sdk::log::LogMsg;
use crate::sdk::{ApplicationId, EntityPath, RecordingStream, RecordingStreamBuilder};

use super::layout::{self, Curve, JointGroup};
use super::rerun_err;
use crate::error::Result;
use esd_core::metrics::ab_metrics;
use esd_corrupt::{Corruption, Severity};

/// A layout and its image views, whose bounds are set to the frame once its size is known (the
/// Rust blueprint API has no visual-bounds setter: [`Layout::send`] logs each view's
/// `VisualBounds2D` property into the blueprint itself).
pub struct Layout {
    blueprint: Blueprint,
    /// Blueprint paths (`view/<id>`) of the views framed to the frame.
    framed: Vec<EntityPath>,
}

impl Layout {
    /// Whether the layout waits for the frame size before it is sent.
    pub fn has_framed_views(&self) -> bool {
        !self.framed.is_empty()
    }

    /// Sends the layout to `rec` (active and the application's default), its image views
    /// showing `[0, width] x [0, height]` when `frame_px` is given; with no date when not `dated`
    /// (the SDK's blueprint stream puts the time it was made on every row, as `log_time`).
    pub fn send(
        &self,
        rec: &RecordingStream,
        frame_px: Option<[u32; 2]>,
        dated: bool,
    ) -> Result<()> {
        let app: ApplicationId = rec
            .store_info()
            .map_or_else(|| "esd-replay".into(), |i| i.application_id().clone());
        // The blueprint's own messages, as the SDK writes them, caught in memory.
        // (no recording info of its own: its start time would be a date in the blueprint)
        let (scratch, storage) = RecordingStreamBuilder::new(app.clone())
            .send_properties(false)
            .memory()
            .map_err(rerun_err)?;
        let activation = BlueprintActivation {
            make_active: true,
            make_default: true,
        };
        self.blueprint
            .send(&scratch, activation)
            .map_err(rerun_err)?;
        scratch.flush_blocking().map_err(rerun_err)?;
        let msgs = storage.take();
        let Some(command) = msgs.iter().find_map(|m| match m {
            LogMsg::BlueprintActivationCommand(c) => Some(c.clone()),
            _ => None,
        }) else {
            return Err(rerun_err("the blueprint was not written"));
        };
        let mut blueprint: Vec<LogMsg> = msgs
            .into_iter()
            .filter(|m| {
                m.store_id() == &command.blueprint_id
                    && !matches!(m, LogMsg::BlueprintActivationCommand(_))
            })
            .collect();
        if let Some([width, height]) = frame_px {
            blueprint.extend(self.bounds_msgs(app, &command, width, height)?);
        }
        if !dated {
            blueprint = blueprint.into_iter().map(undated).collect::<Result<_>>()?;
        }
        rec.send_blueprint(blueprint, command);
        Ok(())
    }

    /// Each framed view's `VisualBounds2D` property, as messages of the blueprint `command` names.
    fn bounds_msgs(
        &self,
        app: ApplicationId,
        command: &BlueprintActivationCommand,
        width: u32,
        height: u32,
    ) -> Result<Vec<LogMsg>> {
        use crate::sdk::blueprint_archetypes::VisualBounds2D;
        use crate::sdk::datatypes::{Range1D, Range2D};
        let (props, storage) = RecordingStreamBuilder::new(app)
            .blueprint()
            .send_properties(false)
            .memory()
            .map_err(rerun_err)?;
        props.set_time_sequence("blueprint", 0);
        let bounds = VisualBounds2D::new(Range2D {
            x_range: Range1D([0.0, f64::from(width)]),
            y_range: Range1D([0.0, f64::from(height)]),
        });
        for view in &self.framed {
            props
                .log(view.join(&EntityPath::from("VisualBounds2D")), &bounds)
                .map_err(rerun_err)?;
        }
        props.flush_blocking().map_err(rerun_err)?;
        Ok(storage
            .take()
            .into_iter()
            .filter_map(|mut m| {
                matches!(m, LogMsg::ArrowMsg(..)).then(|| {
                    m.set_store_id(command.blueprint_id.clone());
                    m
                })
            })
            .collect())
    }
}

/// Collects the blueprint paths of the image views framed to the frame.
#[derive(Default)]
struct Framed(Vec<EntityPath>);

impl Framed {
    /// `view` as a container entry, its path kept.
    fn view(&mut self, view: Spatial2DView) -> ContainerLike {
        let entry: ContainerLike = view.into();
        if let ContainerLike::View(v) = &entry {
            self.0.push(v.blueprint_path());
        }
        entry
    }
}

/// A time-series view of `curves`, titled by their panel (which names the unit).
fn plot(title: &str, curves: &[&Curve]) -> ContainerLike {
    TimeSeriesView::new(title)
        .with_contents(curves.iter().map(|c| format!("/{}", c.path)))
        .into()
}

/// One plot per panel of `curves`, in the order the panels first appear.
fn plots(curves: &[Curve]) -> Vec<ContainerLike> {
    let mut panels: Vec<&str> = Vec::new();
    for c in curves {
        if !panels.contains(&c.panel.as_str()) {
            panels.push(&c.panel);
        }
    }
    panels
        .into_iter()
        .map(|p| {
            let of: Vec<&Curve> = curves.iter().filter(|c| c.panel == p).collect();
            plot(p, &of)
        })
        .collect()
}

/// The kinematics: one plot per arm and unit (joint angles, insertion, gripper).
fn kinematics() -> ContainerLike {
    let views = ["left", "right"].into_iter().flat_map(|side| {
        JointGroup::ALL.into_iter().map(move |g| {
            TimeSeriesView::new(g.title(side))
                .with_origin(layout::joint_group(side, g))
                .into()
        })
    });
    Grid::new(views)
        .with_grid_columns(JointGroup::ALL.len() as u32)
        .into()
}

/// The replay's layout: the endoscope view with its overlays and the kinematics on the left (and,
/// with `inputs_frames` = the trajectory card's frame count, the model inputs); the error curves,
/// one plot per unit, and the event log (with the summary) on the right.
pub fn replay(inputs_frames: Option<usize>, compare: bool) -> Layout {
    let mut framed = Framed::default();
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
        Horizontal::new([framed.view(a), framed.view(b)]).into()
    } else {
        framed.view(Spatial2DView::new("Endoscope").with_origin(layout::ENDOSCOPE))
    };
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
            Vertical::new([endoscope, inputs.into(), kinematics()]).with_row_shares([3.0, 1.0, 1.5])
        }
        None => Vertical::new([endoscope, kinematics()]).with_row_shares([3.0, 1.5]),
    };
    let mut right = plots(&layout::curves());
    let mut shares = vec![1.0; right.len()];
    if compare {
        let deltas: Vec<Curve> = ab_metrics()
            .iter()
            .map(|&m| layout::delta_curve(m))
            .collect();
        right.push(Tabs::new(plots(&deltas)).into());
        shares.push(1.0);
    }
    right.push(log.into());
    shares.push(1.2);
    let right = Vertical::new(right).with_row_shares(shares);
    Layout {
        blueprint: Blueprint::new(
            Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]),
        )
        .with_auto_views(false),
        framed: framed.0,
    }
}

/// A model input's view, named by its path below `inputs/` (at the model's resolution: not
/// framed to the frame).
fn input_view(origin: &str) -> ContainerLike {
    let name = origin
        .strip_prefix(layout::INPUTS)
        .map_or(origin, |s| s.trim_start_matches('/'));
    Spatial2DView::new(name).with_origin(origin).into()
}

/// The robustness recording's layout: the clean frames beside the MAE-by-severity curves, then
/// one tab per corruption with one view per severity.
pub fn robustness(corruptions: &[Corruption], severities: &[Severity]) -> Layout {
    let mut framed = Framed::default();
    let curves =
        TimeSeriesView::new("MAE by severity (0..255)").with_origin(layout::ROBUSTNESS_MAE);
    let clean = Horizontal::new([
        framed.view(Spatial2DView::new("clean").with_origin(layout::condition(None))),
        curves.into(),
    ]);
    let mut tabs = vec![clean.into()];
    for c in corruptions {
        let views: Vec<ContainerLike> = severities
            .iter()
            .map(|s| {
                framed.view(
                    Spatial2DView::new(format!("{} {}", c.name(), s.get()))
                        .with_origin(layout::condition(Some((*c, *s)))),
                )
            })
            .collect();
        tabs.push(Grid::new(views).into());
    }
    Layout {
        blueprint: Blueprint::new(Tabs::new(tabs)).with_auto_views(false),
        framed: framed.0,
    }
}

/// A blueprint message with only its `blueprint` timeline (the one the viewer orders a blueprint's
/// rows by): the SDK's `log_time`, when it was made, left out.
fn undated(msg: LogMsg) -> Result<LogMsg> {
    use crate::sdk::log::Chunk;
    match msg {
        LogMsg::ArrowMsg(store_id, arrow) => {
            let chunk = Chunk::from_arrow_msg(&arrow).map_err(rerun_err)?;
            let kept = chunk.timeline_sliced(crate::sdk::time::TimelineName::from("blueprint"));
            Ok(LogMsg::ArrowMsg(
                store_id,
                kept.to_arrow_msg().map_err(rerun_err)?,
            ))
        }
        other => Ok(other),
    }
}
