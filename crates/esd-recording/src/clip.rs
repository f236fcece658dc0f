//! Teaching clips: a window of a recording written as a valid MCAP with what its replay needs —
//! the trajectory model's context before the window (a video channel from the keyframe before it),
//! the latest camera model, joint states and tip poses carried to its start, the annotations of
//! its images — each message copied as recorded (its schema, encoding and bytes), or
//! de-identified (`deid`).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use crate::assemble::TimeBound;
use crate::codec::MessageKind;
use crate::deid::fov::FovMask;
use crate::deid::frames::{self, Frames, MaskUsed};
use crate::deid::{DeidRecord, Deidentifier, LeftOut};
use crate::error::{Error, Result};
use crate::messages::Message;
use crate::profile::Role;
use crate::source::problems::{Location, ProblemKind, ProblemLog};
use crate::source::{
    ChannelInfo, ChannelMeta, McapFile, RawMessage, ReadMode, ReadOptions, SchemaRegistry, Source,
    resolve_roles,
};
use crate::video::keyframe_at_or_before;
use crate::writer::write_message;
use esd_core::atomic::AtomicFile;

/// How far before `start - context` a clip begins, as the replay reads before its `--start`: the
/// frame nearest to `t - context` may lie a little before it.
pub const CONTEXT_MARGIN_S: f64 = 0.5;

/// Which window, and what the clip keeps.
#[derive(Debug, Clone)]
pub struct ClipOptions {
    pub start: TimeBound,
    pub end: TimeBound,
    /// Seconds before `start` the trajectory model looks back (its card: `(frames - 1) x
    /// frame_interval_s`).
    pub context_s: f64,
    /// `--topics role=topic` overrides (which channels play the profile's roles).
    pub topics: BTreeMap<Role, String>,
    /// Drop metadata and attachment records and every channel that plays no role; shift every
    /// time to the clip's epoch, re-encode payloads with fixed strings, drop channel metadata
    /// ([`crate::deid`]).
    pub deidentify: bool,
    /// `--mask`: the field of view kept by `deidentify` (white pixels of a PNG); found from the
    /// frames when not given.
    pub mask: Option<PathBuf>,
    /// `--blank`: ranges of seconds from the clip's start (inclusive) whose frames `deidentify`
    /// replaces by black ones, their joint states and tip poses left out.
    pub blank_s: Vec<(f64, f64)>,
    /// With `deidentify`: the recorded log time that becomes [`crate::deid::EPOCH_NS`] (and that
    /// `--blank` counts from), when not the clip's own start — the earliest start of recordings
    /// de-identified to be replayed together, so that they keep their alignment. Clamped to the
    /// clip's start.
    pub time_origin_ns: Option<u64>,
}

impl ClipOptions {
    pub fn new(start: TimeBound, end: TimeBound) -> Self {
        ClipOptions {
            start,
            end,
            context_s: 2.0,
            topics: BTreeMap::new(),
            deidentify: false,
            mask: None,
            blank_s: Vec::new(),
            time_origin_ns: None,
        }
    }
    pub fn with_context_s(mut self, context_s: f64) -> Self {
        self.context_s = context_s;
        self
    }
    pub fn with_topics(mut self, topics: BTreeMap<Role, String>) -> Self {
        self.topics = topics;
        self
    }
    pub fn with_deidentify(mut self, deidentify: bool) -> Self {
        self.deidentify = deidentify;
        self
    }
    pub fn with_mask(mut self, mask: Option<PathBuf>) -> Self {
        self.mask = mask;
        self
    }
    pub fn with_blank_s(mut self, ranges: Vec<(f64, f64)>) -> Self {
        self.blank_s = ranges;
        self
    }
    pub fn with_time_origin_ns(mut self, origin_ns: Option<u64>) -> Self {
        self.time_origin_ns = origin_ns;
        self
    }
}

/// What a clip holds.
#[derive(Debug, Clone)]
pub struct ClipSummary {
    pub path: PathBuf,
    /// The window asked for (`--start`, `--end`), absolute log times.
    pub start_ns: u64,
    pub end_ns: u64,
    /// Where the clip begins (the context before `start_ns`, or a video channel's keyframe before
    /// that).
    pub clip_start_ns: u64,
    /// Each video channel's first sample in the clip: the keyframe at or before the context's
    /// start (topic, log time), as its samples before it cannot be decoded without the ones
    /// before the clip.
    pub video_starts: Vec<(String, u64)>,
    pub messages: u64,
    /// Topics whose latest message before the clip was carried to its start.
    pub carried: Vec<String>,
    pub annotations: u64,
    pub metadata: u64,
    pub attachments: u64,
    /// Channels left out by `--deidentify`.
    pub dropped_channels: Vec<String>,
    /// What `--deidentify` did, as written to `CLIP.deid.json` beside the clip.
    pub deid: Option<(PathBuf, DeidRecord)>,
    pub problems: ProblemLog,
}

impl ClipSummary {
    /// `t_ns` (a recorded log time) as seconds from the clip's start: what `--start`/`--end` of a
    /// replay of the clip take, de-identified or not.
    pub fn clip_relative_s(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.clip_start_ns) as f64 / 1e9
    }
}

/// The header's `library` of every clip.
const LIBRARY: &str = concat!("esd-replay clip ", env!("CARGO_PKG_VERSION"));

/// The channels of a file and its first and last log times (from the summary when it has one,
/// else from a pass over the data).
fn survey(file: &McapFile) -> (Vec<std::sync::Arc<ChannelMeta>>, Option<(u64, u64)>) {
    let source = Source::new(file, ReadOptions::default());
    if source.mode() == ReadMode::Indexed
        && let (Some(first), Some(last)) = (source.start_time_ns(), source.end_time_ns())
    {
        return (source.channels(), Some((first, last)));
    }
    let mut span: Option<(u64, u64)> = None;
    let mut source = source;
    for m in source.by_ref() {
        span = Some(span.map_or((m.log_time_ns, m.log_time_ns), |(a, b)| {
            (a.min(m.log_time_ns), b.max(m.log_time_ns))
        }));
    }
    (source.channels(), span)
}

/// Writes the clip of `input` to `output` (atomically: nothing is left on failure).
pub fn write_clip(input: &Path, output: &Path, options: &ClipOptions) -> Result<ClipSummary> {
    if !options.context_s.is_finite() || options.context_s < 0.0 {
        return Err(Error::invalid(format!(
            "--context must be a number of seconds >= 0, got {}",
            options.context_s
        )));
    }
    if !options.deidentify && (options.mask.is_some() || !options.blank_s.is_empty()) {
        return Err(Error::invalid("--mask and --blank go with --deidentify"));
    }
    for (a, b) in &options.blank_s {
        if !(a.is_finite() && b.is_finite() && *a >= 0.0 && a <= b) {
            return Err(Error::invalid(format!(
                "--blank {a}-{b}: a range is START-END, seconds from the clip's start, 0 <= START                  <= END"
            )));
        }
    }
    // (read first: a bad mask is refused before any work)
    let given_mask = options.mask.as_deref().map(FovMask::load).transpose()?;
    let file = McapFile::open(input)?;
    let (channels, span) = survey(&file);
    let Some((first_ns, last_ns)) = span else {
        return Err(Error::invalid(format!(
            "{}: holds no message to clip",
            input.display()
        )));
    };
    let start_ns = options.start.resolve(first_ns);
    let end_ns = options.end.resolve(first_ns);
    if start_ns > end_ns {
        return Err(Error::invalid(
            "the clip is empty: --start resolves after --end",
        ));
    }
    if start_ns > last_ns || end_ns < first_ns {
        return Err(Error::invalid(format!(
            "--start/--end select nothing: the recording spans {:.3} s (log times {first_ns} to \
             {last_ns} ns); --start and --end take seconds from the start or absolute nanoseconds",
            last_ns.saturating_sub(first_ns) as f64 / 1e9
        )));
    }
    let lead_ns = ((options.context_s + CONTEXT_MARGIN_S) * 1e9).round() as u64;
    let context_start_ns = start_ns.saturating_sub(lead_ns).max(first_ns);

    let infos: Vec<ChannelInfo> = channels.iter().map(|c| ChannelInfo::of(c)).collect();
    let roles = resolve_roles(&infos, &options.topics);
    for (role, topic) in &options.topics {
        if roles.get(role) != Some(topic) {
            return Err(Error::invalid(format!(
                "--topics {}={topic} matches no channel of a fitting schema in {}",
                role.name(),
                input.display()
            )));
        }
    }
    if !roles.contains_key(&Role::Image) {
        return Err(Error::invalid(format!(
            "{}: no channel plays the image role; the channels: {}",
            input.display(),
            infos
                .iter()
                .map(|c| format!("{} ({})", c.topic, c.schema))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let role_topics: BTreeSet<&str> = roles.values().map(String::as_str).collect();
    let dropped_channels: Vec<String> = if options.deidentify {
        channels
            .iter()
            .filter(|c| !role_topics.contains(c.topic.as_str()))
            .map(|c| c.topic.clone())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    } else {
        Vec::new()
    };
    let annotation_topic = roles.get(&Role::Annotation).cloned();
    // A video channel starts at the keyframe at or before the context's start (the replay of the
    // clip decodes from there, as the replay of the whole recording does); with none before it,
    // the samples before its first keyframe in the clip could not be decoded anyway.
    let mut video_from_ns: HashMap<u16, u64> = HashMap::new();
    let mut video_starts = Vec::new();
    for c in channels.iter().filter(|c| {
        MessageKind::from_schema_name(&c.schema_name) == Some(MessageKind::CompressedVideo)
            && !dropped_channels.contains(&c.topic)
    }) {
        let from_ns = keyframe_at_or_before(
            std::slice::from_ref(&file),
            &c.topic,
            context_start_ns,
            first_ns,
        )
        .unwrap_or(context_start_ns);
        video_from_ns.insert(c.id, from_ns);
        video_starts.push((c.topic.clone(), from_ns));
    }
    let clip_start_ns = video_from_ns
        .values()
        .fold(context_start_ns, |a, b| a.min(*b));

    let atomic = AtomicFile::create(output)?;
    let profile = file
        .header()
        .map(|(profile, _)| profile)
        .unwrap_or_default();
    let deid = if options.deidentify {
        let image_topic = &roles[&Role::Image];
        let found = frames::survey(
            &file,
            image_topic,
            clip_start_ns,
            end_ns,
            given_mask.is_none(),
        )?;
        let mask = match (given_mask, found.mask) {
            (Some(given), _) => MaskUsed::given(given),
            (None, found) => found.ok_or_else(|| Error::invalid("no field of view found"))?,
        };
        let blank_ns = options
            .blank_s
            .iter()
            .map(|(a, b)| ((a * 1e9).round() as u64, (b * 1e9).round() as u64))
            .collect();
        Some(Deidentifier::new(
            options
                .time_origin_ns
                .map_or(clip_start_ns, |o| o.min(clip_start_ns)),
            input,
            Frames::new(mask, blank_ns, found.video),
        ))
    } else {
        None
    };
    let mut writer = ClipWriter::new(atomic.writer()?, &profile, deid)?;
    let mut summary = ClipSummary {
        path: output.to_path_buf(),
        start_ns,
        end_ns,
        clip_start_ns,
        video_starts,
        messages: 0,
        carried: Vec::new(),
        annotations: 0,
        metadata: 0,
        attachments: 0,
        dropped_channels,
        deid: None,
        problems: ProblemLog::default(),
    };

    let read = ReadOptions {
        start_ns: None,
        end_ns: None,
        topics: options
            .deidentify
            .then(|| role_topics.iter().map(|t| (*t).to_owned()).collect()),
    };
    let mut source = Source::new(&file, read);
    let mut registry = SchemaRegistry::default();
    // The latest kinematics and camera message of each channel before the clip.
    let mut latest: BTreeMap<u16, RawMessage> = BTreeMap::new();
    let mut in_clip = false;
    for m in source.by_ref() {
        if annotation_topic.as_deref() == Some(m.channel.topic.as_str()) {
            // An annotation belongs to the clip when its image does (it may be logged before or
            // after it), or, when it does not decode, where it was logged.
            let image_ns = match registry.decoder(&m.channel) {
                Ok(decoder) => match decoder.decode(&m.data) {
                    Ok(Message::Annotation(a)) => Some(a.image_timestamp_ns),
                    _ => None,
                },
                Err(_) => None,
            };
            let t = image_ns.unwrap_or(m.log_time_ns);
            if (clip_start_ns..=end_ns).contains(&t) {
                if !in_clip && m.log_time_ns >= clip_start_ns {
                    in_clip = true;
                    summary.carried = writer.carry(&mut latest, clip_start_ns)?;
                }
                writer.copy(&m, m.log_time_ns)?;
                summary.annotations += 1;
            }
            continue;
        }
        if video_from_ns
            .get(&m.channel.id)
            .is_some_and(|from_ns| m.log_time_ns < *from_ns)
        {
            // (a video sample of the GOP before the clip's)
            continue;
        }
        if m.log_time_ns < clip_start_ns {
            let kind = MessageKind::from_schema_name(&m.channel.schema_name);
            if matches!(
                kind,
                Some(MessageKind::JointState | MessageKind::TipPose | MessageKind::CameraModel)
            ) {
                latest.insert(m.channel.id, m);
            }
            continue;
        }
        if m.log_time_ns > end_ns {
            // (read on: an annotation of the clip's images may come later)
            continue;
        }
        if !in_clip {
            in_clip = true;
            summary.carried = writer.carry(&mut latest, clip_start_ns)?;
        }
        writer.copy(&m, m.log_time_ns)?;
    }
    if !in_clip {
        summary.carried = writer.carry(&mut latest, clip_start_ns)?;
    }
    writer.finish_frames()?;
    summary.messages = writer.written;
    summary.problems = source.problems().clone();
    let (metadata, attachments) = copy_records(
        &file,
        (!options.deidentify).then_some(&mut writer.mcap),
        &mut summary.problems,
    )?;
    if let Some(deid) = writer.deid.take() {
        let record = DeidRecord::new(
            LeftOut {
                metadata_records: metadata,
                attachments,
                channels: summary.dropped_channels.len() as u64,
                undecodable_messages: deid.undecodable,
            },
            LIBRARY,
            &deid,
            &options.blank_s,
        );
        summary.problems.merge(deid.problems);
        let path = DeidRecord::path_for(output);
        let record_file = AtomicFile::create(&path)?;
        let mut w = record_file.writer()?;
        serde_json::to_writer_pretty(&mut w, &record)
            .map_err(|e| Error::encode(path.display().to_string(), e.to_string()))?;
        record_file.commit(w)?;
        summary.deid = Some((path, record));
    } else {
        summary.metadata = metadata;
        summary.attachments = attachments;
    }
    let sink = writer.finish()?;
    atomic.commit(sink)?;
    Ok(summary)
}

/// `replay --deidentify`: each of `inputs` de-identified whole (every message from its first to
/// its last, as `clip --deidentify` writes a window) to `outputs`, every time shifted by the one
/// offset that puts the earliest of their first log times at [`crate::deid::EPOCH_NS`], so
/// recordings of one procedure replayed together keep their alignment (`--start` and `--blank`
/// then count seconds from that earliest start, as the replay of the recorded files does).
pub fn write_deidentified(
    inputs: &[PathBuf],
    outputs: &[PathBuf],
    options: &ClipOptions,
) -> Result<Vec<ClipSummary>> {
    debug_assert_eq!(inputs.len(), outputs.len());
    let mut firsts_ns = Vec::with_capacity(inputs.len());
    for input in inputs {
        let file = McapFile::open(input)?;
        let (_, span) = survey(&file);
        let (first_ns, _) = span.ok_or_else(|| {
            Error::invalid(format!("{}: holds no message to replay", input.display()))
        })?;
        firsts_ns.push(first_ns);
    }
    let origin_ns = firsts_ns.iter().copied().min();
    inputs
        .iter()
        .zip(outputs)
        .zip(&firsts_ns)
        .map(|((input, output), first_ns)| {
            let whole = ClipOptions {
                start: TimeBound::AbsoluteNs(*first_ns),
                end: TimeBound::AbsoluteNs(u64::MAX),
                context_s: 0.0,
                deidentify: true,
                time_origin_ns: origin_ns,
                ..options.clone()
            };
            write_clip(input, output, &whole)
        })
        .collect()
}

/// Counts the metadata and attachment records of `file` and copies them to `out` if given (a
/// top-level pass; a damaged record ends it, counted as a problem).
fn copy_records<W: std::io::Write + std::io::Seek>(
    file: &McapFile,
    mut out: Option<&mut mcap::Writer<W>>,
    problems: &mut ProblemLog,
) -> Result<(u64, u64)> {
    let (mut metadata, mut attachments) = (0, 0);
    let reader = match mcap::read::LinearReader::new(file.bytes()) {
        Ok(r) => r,
        Err(e) => {
            problems.report(ProblemKind::BadRecord, location(file), e.to_string());
            return Ok((0, 0));
        }
    };
    for record in reader {
        match record {
            Ok(mcap::records::Record::Metadata(m)) => {
                if let Some(out) = out.as_deref_mut() {
                    out.write_metadata(&m)?;
                }
                metadata += 1;
            }
            Ok(mcap::records::Record::Attachment { header, data, .. }) => {
                if let Some(out) = out.as_deref_mut() {
                    out.attach(&mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })?;
                }
                attachments += 1;
            }
            Ok(_) => {}
            Err(e) => {
                problems.report(
                    ProblemKind::BadRecord,
                    location(file),
                    format!("metadata and attachments after this were not copied: {e}"),
                );
                break;
            }
        }
    }
    Ok((metadata, attachments))
}

fn location(file: &McapFile) -> Location {
    Location {
        file: file.path().display().to_string(),
        ..Location::default()
    }
}

/// The output: the input's schemas and channels declared on first use, messages copied (or
/// de-identified: the profile's schemas, the messages re-encoded at the clip's times).
struct ClipWriter<W: std::io::Write + std::io::Seek> {
    mcap: mcap::Writer<W>,
    schemas: HashMap<u16, u16>,
    channels: HashMap<u16, (u16, u32)>,
    deid: Option<Deidentifier>,
    /// Messages written.
    written: u64,
}

impl<W: std::io::Write + std::io::Seek> ClipWriter<W> {
    fn new(sink: W, profile: &str, deid: Option<Deidentifier>) -> Result<Self> {
        let mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile(profile)
            .library(LIBRARY)
            .create(sink)?;
        Ok(ClipWriter {
            mcap,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            deid,
            written: 0,
        })
    }

    /// Writes `m` at `log_time_ns` (its channel, and schema, declared on first use); de-identified,
    /// what [`Deidentifier::payloads`] gives for it.
    fn copy(&mut self, m: &RawMessage, log_time_ns: u64) -> Result<()> {
        match &mut self.deid {
            None => self.write_on(&m.channel, log_time_ns, &m.data),
            Some(deid) => {
                for (t_ns, data) in deid.payloads(m, log_time_ns)? {
                    self.write_on(&m.channel, t_ns, &data)?;
                }
                Ok(())
            }
        }
    }

    /// Writes the frames still in the de-identifier's video decoders.
    fn finish_frames(&mut self) -> Result<()> {
        if let Some(deid) = &mut self.deid {
            for (channel, t_ns, data) in deid.finish_frames()? {
                self.write_on(&channel, t_ns, &data)?;
            }
        }
        Ok(())
    }

    fn write_on(&mut self, c: &ChannelMeta, log_time_ns: u64, data: &[u8]) -> Result<()> {
        let (channel_id, sequence) = match self.channels.get_mut(&c.id) {
            Some(entry) => {
                entry.1 += 1;
                *entry
            }
            None => {
                let id = self.declare(c)?;
                self.channels.insert(c.id, (id, 1));
                (id, 1)
            }
        };
        self.written += 1;
        write_message(&mut self.mcap, channel_id, sequence, log_time_ns, data)
    }

    /// Declares the channel `c` (and its schema, on first use): as recorded, or de-identified.
    fn declare(&mut self, c: &ChannelMeta) -> Result<u16> {
        let deid = match &self.deid {
            Some(deid) => Some(deid.channel(c)?),
            None => None,
        };
        let schema_id = match (c.schema_id, self.schemas.get(&c.schema_id)) {
            (0, _) => 0,
            (_, Some(id)) => *id,
            (_, None) => {
                let id = match &deid {
                    Some((spec, _)) => self.mcap.add_schema(
                        spec.schema_name,
                        spec.schema_encoding.as_ref(),
                        &spec.schema_data,
                    )?,
                    None => {
                        self.mcap
                            .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)?
                    }
                };
                self.schemas.insert(c.schema_id, id);
                id
            }
        };
        let metadata = deid.as_ref().map_or(&c.metadata, |(_, metadata)| metadata);
        Ok(self
            .mcap
            .add_channel(schema_id, &c.topic, &c.message_encoding, metadata)?)
    }

    /// Writes the latest message of each kinematics and camera channel at the clip's start; their
    /// topics.
    fn carry(
        &mut self,
        latest: &mut BTreeMap<u16, RawMessage>,
        clip_start_ns: u64,
    ) -> Result<Vec<String>> {
        let mut topics = Vec::new();
        for m in std::mem::take(latest).into_values() {
            self.copy(&m, clip_start_ns)?;
            topics.push(m.channel.topic.clone());
        }
        Ok(topics)
    }

    fn finish(mut self) -> Result<W> {
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }
}
