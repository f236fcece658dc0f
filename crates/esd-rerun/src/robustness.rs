//! The robustness recording: each annotated frame under each condition (the corrupted frame,
//! the predicted map and trajectory, the annotated trajectory, the MAE) with the same loggers as
//! the replay, then the MAE of every corruption by severity and the table.

use crate::sdk;
use std::path::{Path, PathBuf};

use super::destination::{Destination, Stream};
use super::entities::{self, FrameImage, FramePaths, Shown};
use super::layout::{self, ConditionViews};
use super::{blueprint, rerun_err};
use crate::error::Result;
use esd_core::metrics::Metric;
use esd_corrupt::{Corruption, Severity};
use esd_pipeline::robustness::{ConditionFrame, RobustnessTable};

/// Opacity of the predicted maps over the corrupted frames.
const OVERLAY_OPACITY: f32 = 0.55;

/// The robustness recording being written.
pub struct RobustnessRecording {
    stream: Stream,
    shown: Shown,
}

impl RobustnessRecording {
    pub fn create(
        path: &Path,
        corruptions: &[Corruption],
        severities: &[Severity],
    ) -> Result<RobustnessRecording> {
        let stream = Stream::open(
            "esd-replay",
            "robustness",
            None,
            true,
            blueprint::robustness(corruptions, severities),
            &Destination::File(path.to_path_buf()),
        )?;
        Ok(RobustnessRecording {
            stream,
            shown: Shown::default(),
        })
    }

    /// One frame under one condition (its frame re-encoded by the workers, if kept).
    pub fn log(&mut self, c: ConditionFrame) -> Result<()> {
        let r = &c.result;
        self.stream.frame_size([r.width, r.height])?;
        let rec = &self.stream.rec;
        rec.set_time_sequence("frame", r.record.frame as i64);
        rec.set_timestamp_nanos_since_epoch("capture_time", r.log_time_ns as i64);
        let views = ConditionViews::of(&layout::condition(c.condition));
        let paths = FramePaths {
            image: &views.image,
            confidence: &views.confidence,
            trajectory_predicted: &views.trajectory_predicted,
            trajectory_gt: &views.trajectory_gt,
        };
        let image = c.jpeg.map(FrameImage::Jpeg);
        entities::frame_views(rec, &mut self.shown, &paths, r, image, OVERLAY_OPACITY)?;
        if let Some(conf) = &r.record.confidence {
            entities::scalar(rec, views.mae.as_str(), conf.mae)?;
        }
        Ok(())
    }

    /// The mean MAE of each corruption at each severity, on the `severity` timeline; the table
    /// as a document; then closes the file.
    pub fn finish(self, table: &RobustnessTable) -> Result<Option<PathBuf>> {
        let rec = &self.stream.rec;
        rec.reset_time();
        for row in &table.corruptions {
            let path = layout::robustness_mae(row.corruption);
            rec.log_static(
                path.as_str(),
                &sdk::SeriesLines::new().with_names([row.corruption.name()]),
            )
            .map_err(rerun_err)?;
            for cell in &row.per_severity {
                if let Some(mae) = cell.metrics.get(&Metric::Mae).and_then(|s| s.mean) {
                    rec.set_time_sequence("severity", i64::from(cell.severity));
                    entities::scalar(rec, path.as_str(), mae)?;
                }
            }
        }
        rec.log_static(
            layout::ROBUSTNESS_TABLE,
            &sdk::TextDocument::from_markdown(esd_report::robustness::markdown(table)),
        )
        .map_err(rerun_err)?;
        self.stream.finish()
    }
}
