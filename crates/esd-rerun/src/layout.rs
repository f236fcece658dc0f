//! The recording's layout (docs/design.md#rerun-layout), the one source of its entity paths: the endoscope view, the
//! kinematics, the error curves with their names and colours, the events and summary, the model
//! inputs (named from the trajectory card's frame count) and the robustness conditions.

use crate::sdk::{EntityPath, EntityPathPart};

use esd_core::corrupt::{Corruption, Severity};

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
pub const METRICS_TRAJECTORY: &str = "metrics/trajectory";
pub const ADE: &str = "metrics/trajectory/ade";
pub const FDE: &str = "metrics/trajectory/fde";
pub const FRECHET: &str = "metrics/trajectory/frechet";
pub const MAE: &str = "metrics/confidence/mae";
pub const MSE: &str = "metrics/confidence/mse";
pub const IOU: &str = "metrics/confidence/iou";
pub const TIP_CONFIDENCE: &str = "metrics/tip_confidence";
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

/// The error curves with their series names and colours.
pub const SERIES: [(&str, &str, [u8; 3]); 7] = [
    (ADE, "ADE (px)", [230, 80, 60]),
    (FDE, "FDE (px)", [240, 170, 40]),
    (FRECHET, "Fréchet (px)", [150, 90, 220]),
    (MAE, "MAE (0..255)", [40, 150, 230]),
    (MSE, "MSE (0..255²)", [20, 90, 160]),
    (IOU, "margin IoU", [60, 180, 90]),
    (TIP_CONFIDENCE, "knife-tip confidence", [220, 60, 160]),
];

/// The A/B delta curves (B − A) with their names and colours.
pub const DELTA: &str = "metrics/delta";
pub const DELTA_SERIES: [(&str, &str, [u8; 3]); 4] = [
    ("metrics/delta/ade_128", "ΔADE (128) B−A", [230, 80, 60]),
    ("metrics/delta/fde_128", "ΔFDE (128) B−A", [240, 170, 40]),
    ("metrics/delta/mae", "ΔMAE B−A", [40, 150, 230]),
    ("metrics/delta/iou", "ΔIoU B−A", [60, 180, 90]),
];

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

/// `kinematics/<side>/<joint>`: the joint's name as one path part, escaped by Rerun (a `/` or
/// a space in a name stays in the name instead of making another level).
pub fn joint(side: &str, name: &str) -> EntityPath {
    EntityPath::new(vec![
        EntityPathPart::new(KINEMATICS),
        EntityPathPart::new(side),
        EntityPathPart::new(name),
    ])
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
        assert_eq!(p.len(), 3);
        assert_eq!(p.to_string(), r"/kinematics/left/wrist\ pitch\/2");
        assert_eq!(
            joint("right", "right_yaw").to_string(),
            "/kinematics/right/right_yaw"
        );
    }
}
