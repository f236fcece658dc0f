//! `inspect`: what a recording holds for the replay — channels, counts, time range, images, roles.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::io::Cursor;

use serde::Serialize;

use crate::error::Result;
use crate::recording::codec::Unsupported;
use crate::recording::messages::{ImagePayload, Message};
use crate::recording::profile::Role;
use crate::recording::source::{ChannelInfo, McapFile, SchemaRegistry, resolve_roles};

/// One channel's line of the report.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelReport {
    #[serde(flatten)]
    pub channel: ChannelInfo,
    pub messages: u64,
    pub decode_errors: u64,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
    pub rate_hz: Option<f64>,
    /// `ok`, `unknown schema (skipped)`, or why it cannot be decoded.
    pub decoder: String,
    pub role: Option<Role>,
}

/// The endoscope images of the image role.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ImageReport {
    pub topic: String,
    pub frames: u64,
    pub width: u32,
    pub height: u32,
    pub formats: BTreeSet<String>,
}

/// The expert annotations.
#[derive(Debug, Clone, Serialize, Default)]
pub struct AnnotationReport {
    pub topic: String,
    pub count: u64,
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
    pub indexed: bool,
    pub chunks: u64,
    pub messages: u64,
    pub time_range: Option<TimeRange>,
    pub channels: Vec<ChannelReport>,
    pub roles: BTreeMap<Role, String>,
    pub image: Option<ImageReport>,
    pub annotations: Option<AnnotationReport>,
    pub problems: Vec<String>,
}

fn read_header(bytes: &[u8]) -> (String, String) {
    let mut reader = mcap::read::LinearReader::new(bytes).ok();
    if let Some(Ok(mcap::records::Record::Header(h))) = reader.as_mut().and_then(|r| r.next()) {
        return (h.profile, h.library);
    }
    (String::new(), String::new())
}

fn image_size(payload: &ImagePayload) -> Option<(u32, u32)> {
    match payload {
        ImagePayload::Compressed { data, .. } => image::ImageReader::new(Cursor::new(data))
            .with_guessed_format()
            .ok()?
            .into_dimensions()
            .ok(),
        ImagePayload::Raw { width, height, .. } => Some((*width, *height)),
    }
}

/// Reads the whole file once and reports on it.
pub fn inspect(file: &McapFile) -> Result<InspectReport> {
    let bytes = file.bytes();
    let mut problems = Vec::new();
    let summary = match file.summary() {
        Ok(s) => s,
        Err(e) => {
            problems.push(format!(
                "summary unreadable ({e}); counted by a linear scan"
            ));
            None
        }
    };
    let (profile, library) = read_header(bytes);
    let mut registry = SchemaRegistry::default();
    let mut channels: BTreeMap<u16, ChannelReport> = BTreeMap::new();
    let mut images: BTreeMap<String, ImageReport> = BTreeMap::new();
    let mut annotations = AnnotationReport::default();
    let mut messages = 0u64;
    let mut pending = Vec::new();
    let stream = file.messages()?;
    for item in stream {
        let msg = match item {
            Ok(m) => m,
            Err(e) => {
                problems.push(format!("reading stopped after {messages} messages: {e}"));
                break;
            }
        };
        messages += 1;
        let entry = channels
            .entry(msg.channel.id)
            .or_insert_with(|| ChannelReport {
                channel: ChannelInfo::of(&msg.channel),
                messages: 0,
                decode_errors: 0,
                first_log_time_ns: None,
                last_log_time_ns: None,
                rate_hz: None,
                decoder: String::new(),
                role: None,
            });
        entry.messages += 1;
        entry.first_log_time_ns = Some(
            entry
                .first_log_time_ns
                .map_or(msg.log_time, |t| t.min(msg.log_time)),
        );
        entry.last_log_time_ns = Some(
            entry
                .last_log_time_ns
                .map_or(msg.log_time, |t| t.max(msg.log_time)),
        );
        let decoder = match registry.decoder(&msg.channel) {
            Ok(d) => {
                entry.decoder = "ok".into();
                d
            }
            Err(Unsupported::UnknownSchema) => {
                entry.decoder = "unknown schema (skipped)".into();
                continue;
            }
            Err(Unsupported::Invalid(why)) => {
                entry.decoder = why.clone();
                continue;
            }
        };
        match decoder.decode(&msg.data) {
            Ok(decoded) => pending.push((msg.channel.topic.clone(), decoded)),
            Err(e) => {
                entry.decode_errors += 1;
                if entry.decode_errors == 1 {
                    problems.push(format!(
                        "{}: message at log time {} does not decode: {e}",
                        msg.channel.topic, msg.log_time
                    ));
                }
            }
        }
        // Only images and annotations are summarised further; keep memory flat.
        if pending.len() > 64 {
            summarise(&mut pending, &mut images, &mut annotations);
        }
    }
    summarise(&mut pending, &mut images, &mut annotations);

    let infos: Vec<ChannelInfo> = channels.values().map(|c| c.channel.clone()).collect();
    let roles = resolve_roles(&infos, &BTreeMap::new());
    for c in channels.values_mut() {
        c.role = roles
            .iter()
            .find(|(_, t)| **t == c.channel.topic)
            .map(|(r, _)| *r);
        if let (Some(a), Some(b)) = (c.first_log_time_ns, c.last_log_time_ns)
            && c.messages > 1
            && b > a
        {
            c.rate_hz = Some((c.messages - 1) as f64 / ((b - a) as f64 * 1e-9));
        }
    }
    // Images and annotations of the channels that play those roles only.
    let image = roles.get(&Role::Image).and_then(|t| images.remove(t));
    let annotations =
        (roles.get(&Role::Annotation) == Some(&annotations.topic)).then_some(annotations);

    let start = channels.values().filter_map(|c| c.first_log_time_ns).min();
    let end = channels.values().filter_map(|c| c.last_log_time_ns).max();
    let time_range = start.zip(end).map(|(s, e)| TimeRange {
        start_ns: s,
        end_ns: e,
        duration_s: (e - s) as f64 * 1e-9,
    });
    if let Some(stats) = summary.as_ref().and_then(|s| s.stats.as_ref())
        && stats.message_count != messages
    {
        problems.push(format!(
            "the summary counts {} messages, the file holds {messages}",
            stats.message_count
        ));
    }
    for role in [Role::Image] {
        if !roles.contains_key(&role) {
            problems.push(format!("no channel for the {} role", role.name()));
        }
    }
    Ok(InspectReport {
        path: file.path().display().to_string(),
        size_bytes: bytes.len() as u64,
        profile,
        library,
        indexed: summary
            .as_ref()
            .is_some_and(|s| !s.chunk_indexes.is_empty()),
        chunks: summary.as_ref().map_or(0, |s| s.chunk_indexes.len() as u64),
        messages,
        time_range,
        channels: channels.into_values().collect(),
        roles,
        image,
        annotations,
        problems,
    })
}

fn summarise(
    pending: &mut Vec<(String, Message)>,
    images: &mut BTreeMap<String, ImageReport>,
    annotations: &mut AnnotationReport,
) {
    for (topic, msg) in pending.drain(..) {
        match msg {
            Message::Image(img) => {
                let report = images.entry(topic.clone()).or_insert_with(|| ImageReport {
                    topic,
                    ..ImageReport::default()
                });
                report.frames += 1;
                if report.width == 0
                    && let Some((w, h)) = image_size(&img.payload)
                {
                    report.width = w;
                    report.height = h;
                }
                report.formats.insert(match &img.payload {
                    ImagePayload::Compressed { format, .. } => format.clone(),
                    ImagePayload::Raw { encoding, .. } => encoding.clone(),
                });
            }
            Message::Annotation(a) => {
                annotations.topic = topic;
                annotations.count += 1;
                if let Some(clip) = a.clip {
                    annotations.clips.insert(clip);
                }
                annotations.max_trajectories =
                    annotations.max_trajectories.max(a.trajectories.len());
                annotations.max_margins = annotations.max_margins.max(a.safety_margins.len());
            }
            _ => {}
        }
    }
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
        "profile:   {}   library: {}",
        if r.profile.is_empty() {
            "-"
        } else {
            &r.profile
        },
        r.library
    );
    let _ = writeln!(
        out,
        "layout:    {} chunks, {}",
        r.chunks,
        if r.indexed {
            "indexed"
        } else {
            "no index (linear reading)"
        }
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
    for c in &r.channels {
        let _ = writeln!(
            out,
            "  {:<30} {:<32} {:<10} {:>8} {:>8}  {:<13} {}{}",
            c.channel.topic,
            c.channel.schema,
            c.channel.message_encoding,
            c.messages,
            c.rate_hz.map_or("-".into(), |h| format!("{h:.1}")),
            c.role.map_or("-", |r| r.name()),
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
            "\nimages:    {} frames of {}x{} ({}) on {}",
            i.frames,
            i.width,
            i.height,
            formats.join(", "),
            i.topic
        );
    }
    match &r.annotations {
        Some(a) => {
            let _ = writeln!(
                out,
                "annotated: {} frames in {} clips (up to {} trajectories, {} margins per frame)",
                a.count,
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
    for role in Role::ALL {
        let _ = writeln!(
            out,
            "  {:<14} {}",
            role.name(),
            r.roles.get(&role).map_or("(none)", String::as_str)
        );
    }
    if !r.problems.is_empty() {
        let _ = writeln!(out, "\nproblems:");
        for p in &r.problems {
            let _ = writeln!(out, "  - {p}");
        }
    }
    out
}
