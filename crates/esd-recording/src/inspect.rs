//! `inspect`: what a recording holds for the replay — channels, counts, time range, images,
//! annotations, roles, and every problem found reading it.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use strum::VariantArray as _;

use serde::Serialize;

use crate::assemble::{AssembleOptions, Frames};
use crate::error::Result;
use crate::messages::ImagePayload;
use crate::profile::Role;
use crate::source::ReadMode;
use crate::source::problems::{Problem, ProblemKind};
use crate::stream::{ChannelCount, Recording};

/// One channel's line of the report: what it held, its rate, and the role it plays.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelReport {
    #[serde(flatten)]
    pub count: ChannelCount,
    pub rate_hz: Option<f64>,
    pub role: Option<Role>,
}

/// The endoscope frames the replay will use.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ImageReport {
    pub topic: String,
    pub frames: u64,
    pub width: u32,
    pub height: u32,
    pub formats: BTreeSet<String>,
    /// Frames with the kinematics of both arms and the camera model.
    pub frames_with_kinematics: u64,
    /// The decoder that decoded the video (`openh264`, `ffmpeg hevc (libavcodec 59.37.100)`);
    /// none for images.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub video_decoder: Option<String>,
}

/// The expert annotations.
#[derive(Debug, Clone, Serialize, Default)]
pub struct AnnotationReport {
    pub topic: String,
    pub count: u64,
    /// Annotations attached to a frame.
    pub matched: u64,
    pub clips: BTreeSet<String>,
    pub max_trajectories: usize,
    pub max_margins: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TimeRange {
    pub start_ns: u64,
    pub end_ns: u64,
    pub duration_s: f64,
}

/// Everything `inspect` reports.
#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    pub path: String,
    pub size_bytes: u64,
    pub profile: String,
    pub library: String,
    pub read_mode: ReadMode,
    pub messages: u64,
    pub time_range: Option<TimeRange>,
    pub channels: Vec<ChannelReport>,
    pub roles: BTreeMap<Role, String>,
    pub image: Option<ImageReport>,
    pub annotations: Option<AnnotationReport>,
    /// Count of each kind of problem.
    pub problem_counts: BTreeMap<ProblemKind, u64>,
    /// The first problems of each kind per topic (up to `EXAMPLES_PER_KIND`), with their location.
    pub problems: Vec<Problem>,
    /// The video decoders this build has ([`crate::video::decoders_built_in`]).
    pub video_decoders: String,
}

/// Reads the whole recording once, as the replay will, and reports on it.
pub fn inspect(recording: &Recording) -> Result<InspectReport> {
    let file = &recording.files[0];
    let (profile, library) = file.header().unwrap_or_default();
    let mut frames = Frames::new(
        recording,
        AssembleOptions::default().with_all_channels(true),
    );
    let roles = frames.roles().clone();
    let annotation_count = frames.annotation_count() as u64;
    let mut image = roles.get(&Role::Image).map(|t| ImageReport {
        topic: t.clone(),
        ..ImageReport::default()
    });
    let mut annotations = roles.get(&Role::Annotation).map(|t| AnnotationReport {
        topic: t.clone(),
        count: annotation_count,
        ..AnnotationReport::default()
    });
    for frame in frames.by_ref() {
        if let Some(i) = image.as_mut() {
            i.frames += 1;
            if i.width == 0 {
                (i.width, i.height) = (frame.width, frame.height);
            }
            i.formats.insert(match &frame.image.payload {
                ImagePayload::Compressed { format, .. } | ImagePayload::Video { format, .. } => {
                    format.clone()
                }
                ImagePayload::Raw { encoding, .. } => encoding.clone(),
            });
            let complete = frame.joints_left.is_some()
                && frame.joints_right.is_some()
                && frame.camera.is_some();
            i.frames_with_kinematics += u64::from(complete);
        }
        if let (Some(r), Some(a)) = (annotations.as_mut(), &frame.annotation) {
            r.matched += 1;
            r.clips.extend(a.clip.clone());
            r.max_trajectories = r.max_trajectories.max(a.trajectories.len());
            r.max_margins = r.max_margins.max(a.safety_margins.len());
        }
    }
    if let Some(i) = image.as_mut() {
        i.video_decoder = frames.video_decoder();
    }
    let problems = frames.problems();
    let mut channels: Vec<ChannelReport> = frames
        .channel_counts()
        .values()
        .map(|c| ChannelReport {
            count: c.clone(),
            rate_hz: match (c.first_log_time_ns, c.last_log_time_ns) {
                (Some(a), Some(b)) if c.messages > 1 && b > a => {
                    Some((c.messages - 1) as f64 / ((b - a) as f64 * 1e-9))
                }
                _ => None,
            },
            role: roles
                .iter()
                .find(|(_, t)| **t == c.channel.topic)
                .map(|(r, _)| *r),
        })
        .collect();
    channels.sort_by_key(|c| (c.count.file, c.count.channel.id));
    let start = channels
        .iter()
        .filter_map(|c| c.count.first_log_time_ns)
        .min();
    let end = channels
        .iter()
        .filter_map(|c| c.count.last_log_time_ns)
        .max();
    Ok(InspectReport {
        path: file.path().display().to_string(),
        size_bytes: file.bytes().len() as u64,
        profile,
        library,
        read_mode: recording.stream(&Default::default()).modes()[0],
        messages: channels.iter().map(|c| c.count.messages).sum(),
        time_range: start.zip(end).map(|(s, e)| TimeRange {
            start_ns: s,
            end_ns: e,
            duration_s: (e - s) as f64 * 1e-9,
        }),
        channels,
        roles,
        image,
        annotations,
        problem_counts: problems.counts,
        problems: problems.first,
        video_decoders: crate::video::decoders_built_in(),
    })
}

/// The report as a terminal table.
pub fn render_text(r: &InspectReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "file:      {} ({:.1} MB)",
        r.path,
        r.size_bytes as f64 / 1e6
    );
    let _ = writeln!(
        out,
        "profile:   {}   library: {}   read: {:?}",
        if r.profile.is_empty() {
            "-"
        } else {
            &r.profile
        },
        r.library,
        r.read_mode
    );
    if let Some(t) = &r.time_range {
        let _ = writeln!(
            out,
            "time:      {} .. {} ns ({:.2} s), {} messages",
            t.start_ns, t.end_ns, t.duration_s, r.messages
        );
    }
    let _ = writeln!(out, "\nchannels:");
    let _ = writeln!(
        out,
        "  {:<30} {:<32} {:<10} {:>8} {:>8}  {:<13} decoder",
        "topic", "schema", "encoding", "messages", "rate Hz", "role"
    );
    for ChannelReport {
        count: c,
        rate_hz,
        role,
    } in &r.channels
    {
        let _ = writeln!(
            out,
            "  {:<30} {:<32} {:<10} {:>8} {:>8}  {:<13} {}{}",
            c.channel.topic,
            c.channel.schema,
            c.channel.message_encoding,
            c.messages,
            rate_hz.map_or("-".into(), |h| format!("{h:.1}")),
            role.map_or("-", |r| r.name()),
            c.decoder,
            if c.decode_errors > 0 {
                format!(", {} decode errors", c.decode_errors)
            } else {
                String::new()
            }
        );
    }
    if let Some(i) = &r.image {
        let formats: Vec<&str> = i.formats.iter().map(String::as_str).collect();
        let _ = writeln!(
            out,
            "\nframes:    {} of {}x{} ({}) on {}, {} with both arms' kinematics and the camera model",
            i.frames,
            i.width,
            i.height,
            formats.join(", "),
            i.topic,
            i.frames_with_kinematics
        );
        if let Some(decoder) = &i.video_decoder {
            let _ = writeln!(out, "video:     decoded by {decoder}");
        }
    }
    let _ = writeln!(out, "decoders:  {}", r.video_decoders);
    match &r.annotations {
        Some(a) => {
            let _ = writeln!(
                out,
                "annotated: {} annotations, {} matched to frames, {} clips (up to {} trajectories, {} margins per frame)",
                a.count,
                a.matched,
                a.clips.len(),
                a.max_trajectories,
                a.max_margins
            );
        }
        None => {
            let _ = writeln!(out, "annotated: none (no ground truth; predictions only)");
        }
    }
    let _ = writeln!(out, "\nreplay uses:");
    for &role in Role::VARIANTS {
        let _ = writeln!(
            out,
            "  {:<14} {}",
            role.name(),
            r.roles.get(&role).map_or("(none)", String::as_str)
        );
    }
    if !r.problem_counts.is_empty() {
        let _ = writeln!(out, "\nproblems:");
        for (kind, n) in &r.problem_counts {
            let _ = writeln!(out, "  {n:>6} {kind:?}");
        }
        let _ = writeln!(out, "first occurrences:");
        for p in &r.problems {
            let _ = writeln!(out, "  - {p}");
        }
    }
    out
}
