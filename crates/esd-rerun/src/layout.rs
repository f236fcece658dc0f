//! The recording's layout (docs/design.md#rerun-layout), the one source of its entity paths: the endoscope view, the
//! kinematics, the error curves with their names and colours, the events and summary, the model
//! inputs (named from the trajectory card's frame count) and the robustness conditions.

use crate::sdk::{EntityPath, EntityPathPart};

use esd_core::metrics::Metric;
use esd_corrupt::{Corruption, Severity};

pub const ENDOSCOPE: &str = "endoscope";
pub const IMAGE: &str = "endoscope/image";
pub const TRAJECTORY_PREDICTED: &str = "endoscope/trajectory/predicted";
pub const TRAJECTORY_GT: &str = "endoscope/trajectory/ground_truth";
pub const SAFETY_MARGIN: &str = "endoscope/safety_margin";
pub const CONFIDENCE_PREDICTED: &str = "endoscope/confidence/predicted";
pub const CONFIDENCE_GT: &str = "endoscope/confidence/ground_truth";
/// Model pair B's overlays (A/B comparison).
pub const COMPARE: &str = "endoscope/compare";
pub const TRAJECTORY_B: &str = "endoscope/compare/trajectory";
pub const CONFIDENCE_B: &str = "endoscope/compare/confidence";
pub const TIP_LEFT: &str = "endoscope/tip/left";
pub const TIP_RIGHT: &str = "endoscope/tip/right";
pub const KINEMATICS: &str = "kinematics";
/// Where the trajectory metrics' curves are (each metric's path is in the metric table).
pub const METRICS_TRAJECTORY: &str = "metrics/trajectory";
pub const EVENTS: &str = "events";
/// One 0/1 curve per kind of event: 1 over its episodes.
pub const EPISODES: &str = "episodes";
/// The worst frames of each metric (TextLog rows at their frames, ranked on `WORST_TIMELINE`).
pub const WORST: &str = "worst";
/// The sequence that steps through the worst frames in order of severity, metric by metric.
pub const WORST_TIMELINE: &str = "worst";
pub const SUMMARY: &str = "summary";
pub const INPUTS: &str = "inputs";
pub const INPUT_CONFIDENCE: &str = "inputs/confidence";

/// An event kind's episode curve, `episodes/<kind>`.
pub fn episodes(kind: esd_pipeline::EventKind) -> String {
    format!("{EPISODES}/{}", <&str>::from(kind))
}

/// A curve of the recording: its path, its series name and colour, and the plot it is drawn in
/// (one plot per unit; the title names the unit).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Curve {
    pub path: String,
    pub name: String,
    pub rgb: [u8; 3],
    pub panel: String,
}

/// A metric's per-frame curve (the metric table's `series`); `None` for a metric without one.
pub fn metric_path(metric: Metric) -> Option<&'static str> {
    metric.spec().series.map(|s| s.path)
}

/// The per-frame curves: every metric of the table that has one.
pub fn curves() -> Vec<Curve> {
    Metric::all()
        .filter_map(|m| {
            let s = m.spec().series?;
            Some(Curve {
                path: s.path.to_string(),
                name: s.name.to_string(),
                rgb: m.spec().rgb,
                panel: s.panel.to_string(),
            })
        })
        .collect()
}

/// The A/B delta curves (B − A), `metrics/delta/<key>`, one per A/B metric of the table.
pub const DELTA: &str = "metrics/delta";

/// A metric's delta curve, in the delta plot of its unit.
pub fn delta_curve(metric: Metric) -> Curve {
    Curve {
        path: format!("{DELTA}/{}", metric.name()),
        name: format!("Δ{} B−A", metric.header()),
        rgb: metric.spec().rgb,
        panel: format!("A/B Δ B − A ({})", metric.spec().unit),
    }
}

/// Colours of the drawn geometry.
pub const PREDICTED_RGB: [u8; 3] = [235, 50, 40];
/// Model pair B's predicted trajectory.
pub const PREDICTED_B_RGB: [u8; 3] = [60, 140, 255];
pub const GROUND_TRUTH_RGB: [u8; 3] = [40, 220, 80];
pub const MARGIN_RGB: [u8; 3] = [250, 220, 40];
pub const GRASPER_RGB: [u8; 3] = [80, 200, 255];
pub const KNIFE_RGB: [u8; 3] = [255, 255, 255];

/// The trajectory model's input frames, oldest first: `inputs/trajectory/t-(n-1)` ...
/// `inputs/trajectory/t` for a model of `frames` input frames.
pub fn trajectory_inputs(frames: usize) -> Vec<String> {
    (0..frames)
        .rev()
        .map(|back| match back {
            0 => "inputs/trajectory/t".to_string(),
            k => format!("inputs/trajectory/t-{k}"),
        })
        .collect()
}

/// The plot a joint is drawn in, one per unit: `sensor_msgs/JointState` carries no unit, so it
/// is told by the joint's name (docs/design.md#rerun-layout): a name with `insert` is the
/// prismatic insertion (metres), with `grip` or `jaw` the gripper's opening (radians), any other
/// a joint angle (radians).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointGroup {
    Angles,
    Insertion,
    Gripper,
}

impl JointGroup {
    pub const ALL: [JointGroup; 3] = [
        JointGroup::Angles,
        JointGroup::Insertion,
        JointGroup::Gripper,
    ];

    pub fn of(joint: &str) -> JointGroup {
        let name = joint.to_lowercase();
        if name.contains("insert") {
            JointGroup::Insertion
        } else if name.contains("grip") || name.contains("jaw") {
            JointGroup::Gripper
        } else {
            JointGroup::Angles
        }
    }

    /// Its path part below `kinematics/<side>`.
    pub fn part(self) -> &'static str {
        match self {
            JointGroup::Angles => "angles",
            JointGroup::Insertion => "insertion",
            JointGroup::Gripper => "gripper",
        }
    }

    /// Its plot's title for one arm, with the unit.
    pub fn title(self, side: &str) -> String {
        let what = match self {
            JointGroup::Angles => "angles (rad)",
            JointGroup::Insertion => "insertion (m)",
            JointGroup::Gripper => "gripper (rad)",
        };
        format!("{side}: {what}")
    }
}

/// `kinematics/<side>/<group>`: one arm's joints of one unit.
pub fn joint_group(side: &str, group: JointGroup) -> EntityPath {
    EntityPath::new(vec![
        EntityPathPart::new(KINEMATICS),
        EntityPathPart::new(side),
        EntityPathPart::new(group.part()),
    ])
}

/// `kinematics/<side>/<group>/<joint>`: the joint's name as one path part, escaped by Rerun (a `/`
/// or a space in a name stays in the name instead of making another level).
pub fn joint(side: &str, name: &str) -> EntityPath {
    joint_group(side, JointGroup::of(name)).join(&EntityPath::new(vec![EntityPathPart::new(name)]))
}

/// The MAE-by-severity curves of the robustness recording.
pub const ROBUSTNESS_MAE: &str = "robustness/mae";
/// The robustness table as a document.
pub const ROBUSTNESS_TABLE: &str = "robustness/table";

/// `robustness/<corruption>/s<severity>` (or `robustness/clean`): one condition's views.
pub fn condition(condition: Option<(Corruption, Severity)>) -> String {
    match condition {
        Some((c, s)) => format!("robustness/{}/s{}", c.name(), s.get()),
        None => "robustness/clean".into(),
    }
}

/// One corruption's MAE-by-severity curve.
pub fn robustness_mae(corruption: Corruption) -> String {
    format!("{ROBUSTNESS_MAE}/{}", corruption.name())
}

/// The views of one frame in the robustness recording, under its condition's path.
pub struct ConditionViews {
    pub image: String,
    pub confidence: String,
    pub trajectory_predicted: String,
    pub trajectory_gt: String,
    pub mae: String,
}

impl ConditionViews {
    pub fn of(condition_path: &str) -> ConditionViews {
        ConditionViews {
            image: format!("{condition_path}/image"),
            confidence: format!("{condition_path}/confidence"),
            trajectory_predicted: format!("{condition_path}/trajectory/predicted"),
            trajectory_gt: format!("{condition_path}/trajectory/ground_truth"),
            mae: format!("{condition_path}/mae"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_input_views_follow_the_cards_frame_count() {
        // The bug: the blueprint hard-coded t-2..t whatever the model's frame count.
        assert_eq!(trajectory_inputs(1), ["inputs/trajectory/t"]);
        assert_eq!(
            trajectory_inputs(4),
            [
                "inputs/trajectory/t-3",
                "inputs/trajectory/t-2",
                "inputs/trajectory/t-1",
                "inputs/trajectory/t"
            ]
        );
    }

    #[test]
    fn a_joint_name_is_one_escaped_path_part() {
        let p = joint("left", "wrist pitch/2");
        assert_eq!(p.len(), 4);
        assert_eq!(p.to_string(), r"/kinematics/left/angles/wrist\ pitch\/2");
        assert_eq!(
            joint("right", "right_yaw").to_string(),
            "/kinematics/right/angles/right_yaw"
        );
    }

    #[test]
    fn joints_are_plotted_by_unit() {
        // The bug: radians and metres of both arms shared one axis, the insertion flat at 0.
        assert_eq!(
            joint("left", "left_insertion").to_string(),
            "/kinematics/left/insertion/left_insertion"
        );
        assert_eq!(JointGroup::of("Gripper"), JointGroup::Gripper);
        assert_eq!(JointGroup::of("jaw_2"), JointGroup::Gripper);
        assert_eq!(JointGroup::of("left_pitch"), JointGroup::Angles);
    }
}
