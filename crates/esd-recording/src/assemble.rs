//! Frame assembly: each endoscope image with the latest kinematics and camera model at or before it,
//! its expert annotation, an imported GT map, and the context frames the trajectory model needs.
//! Video samples are decoded on this thread in stream order, or group of pictures by group on
//! decoding threads whose outcomes this thread takes back in stream order (see [`crate::video`]):
//! a frame of video carries its pixels, its context frames their pixels at the trajectory
//! model's size.

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::io::Cursor;
use std::sync::Arc;

use image::RgbImage;
use strum::VariantArray as _;

use crate::error::Error;
use crate::messages::{
    CameraModelMsg, ImageMsg, ImagePayload, JointStateMsg, Message, PixelError, TipPoseMsg,
    check_raw_layout,
};
use crate::profile::Role;
use crate::source::problems::{FramesLost, Location, LossCause, ProblemKind, ProblemLog};
use crate::source::{ChannelInfo, ReadMode, ReadOptions, SchemaRegistry, Source, resolve_roles};
use crate::stream::{ChannelCount, DecodedMessage, MessageStream, Recording};
use crate::video::{self, Decoded, DecoderChoice, GroupDecoder, Picture, StreamDecoder};
use esd_core::annotation::{AnnotationProblem, DissectionAnnotation, validate};

/// A time given on the command line: seconds from the recording's start, or absolute nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeBound {
    SecondsFromStart(f64),
    AbsoluteNs(u64),
}

impl TimeBound {
    /// `12.5` is seconds from the start; an integer of 13 digits or more is absolute nanoseconds.
    pub fn parse(s: &str) -> Result<TimeBound, String> {
        let s = s.trim();
        if s.len() >= 13
            && let Ok(ns) = s.parse::<u64>()
        {
            return Ok(TimeBound::AbsoluteNs(ns));
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => Ok(TimeBound::SecondsFromStart(v)),
            _ => Err(format!(
                "expected seconds from the start or absolute nanoseconds, got {s:?}"
            )),
        }
    }

    /// The absolute log time, for a recording that starts at `start_ns`.
    pub fn resolve(self, start_ns: u64) -> u64 {
        match self {
            TimeBound::AbsoluteNs(ns) => ns,
            TimeBound::SecondsFromStart(s) => start_ns.saturating_add((s * 1e9).round() as u64),
        }
    }
}

/// Which frames to assemble, and how.
#[derive(Debug, Clone)]
pub struct AssembleOptions {
    /// `--topics role=topic` overrides.
    pub topics: BTreeMap<Role, String>,
    pub start: Option<TimeBound>,
    pub end: Option<TimeBound>,
    /// Keep every N-th frame (1: all).
    pub every: u32,
    /// Context frames before each frame, seconds (the trajectory model's t-1 s, t-2 s), oldest first.
    pub context_offsets_s: Vec<f64>,
    /// Read (and count) every channel, not only those that play a role (`inspect`).
    pub all_channels: bool,
    /// The size the trajectory model takes its frames at: decoded video context frames are kept
    /// at this size (not the full frame) while they wait to be context.
    pub context_size_px: Option<(u32, u32)>,
    /// Which decoder video streams get (`--decoder`).
    pub decoder: DecoderChoice,
    /// Decoding threads for video, each decoding whole groups of pictures with its own decoder;
    /// 0: one decoder on the reader's thread (the serial reference).
    pub decode_workers: usize,
}

impl Default for AssembleOptions {
    fn default() -> Self {
        AssembleOptions {
            topics: BTreeMap::new(),
            start: None,
            end: None,
            every: 1,
            context_offsets_s: vec![2.0, 1.0],
            all_channels: false,
            context_size_px: None,
            decoder: DecoderChoice::Auto,
            decode_workers: 0,
        }
    }
}

impl AssembleOptions {
    pub fn with_topics(mut self, topics: BTreeMap<Role, String>) -> Self {
        self.topics = topics;
        self
    }
    pub fn with_range(mut self, start: Option<TimeBound>, end: Option<TimeBound>) -> Self {
        self.start = start;
        self.end = end;
        self
    }
    pub fn with_every(mut self, every: u32) -> Self {
        self.every = every.max(1);
        self
    }
    pub fn with_decoder(mut self, decoder: DecoderChoice) -> Self {
        self.decoder = decoder;
        self
    }
    pub fn with_decode_workers(mut self, workers: usize) -> Self {
        self.decode_workers = workers;
        self
    }
    pub fn with_all_channels(mut self, all: bool) -> Self {
        self.all_channels = all;
        self
    }
    pub fn with_context_offsets_s(mut self, offsets: Vec<f64>) -> Self {
        self.context_offsets_s = offsets;
        self
    }
    pub fn with_context_size_px(mut self, size: Option<(u32, u32)>) -> Self {
        self.context_size_px = size;
        self
    }
}

/// How far back context frames are kept (by the assembler, and in the workers' cache of resized
/// frames): the largest offset and a margin of two seconds, so the frame nearest to `t - offset`
/// is still there when frames are irregular, and the workers, which finish frames out of order
/// within the frames in flight, still find it.
pub fn context_window_ns(context_offsets_s: &[f64]) -> u64 {
    const MARGIN_S: f64 = 2.0;
    let largest_s = context_offsets_s.iter().fold(0.0f64, |a, b| a.max(*b));
    ((largest_s + MARGIN_S) * 1e9) as u64
}

/// A context frame: an earlier image and its log time.
#[derive(Debug, Clone)]
pub struct ContextFrame {
    pub log_time_ns: u64,
    pub image: Arc<ImageMsg>,
    /// A video frame's decoded pixels (at `AssembleOptions::context_size_px` when set).
    pub pixels: Option<Arc<RgbImage>>,
}

/// Everything the workers need for one frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Position among the delivered frames.
    pub index: u64,
    pub file: usize,
    pub log_time_ns: u64,
    pub image: Arc<ImageMsg>,
    /// A video frame's decoded pixels (its sample, in `image`, has none of its own).
    pub pixels: Option<Arc<RgbImage>>,
    /// A video frame's picture at `AssembleOptions::context_size_px`, made by the decoding
    /// thread for the context of later frames (the trajectory model takes it for this frame
    /// too, instead of resizing the picture again).
    pub context_pixels: Option<Arc<RgbImage>>,
    /// Image size from its header (or raw fields, or the decoded video frame).
    pub width: u32,
    pub height: u32,
    /// One per context offset, oldest first; the earliest frame repeated at the start.
    pub context: Vec<ContextFrame>,
    pub joints_left: Option<Arc<JointStateMsg>>,
    pub joints_right: Option<Arc<JointStateMsg>>,
    pub tip_left: Option<TipPoseMsg>,
    pub tip_right: Option<TipPoseMsg>,
    pub camera: Option<Arc<CameraModelMsg>>,
    pub annotation: Option<Arc<DissectionAnnotation>>,
    /// What is wrong with the annotation (checked once, when it was read).
    pub annotation_problems: Arc<[AnnotationProblem]>,
    /// An imported ground-truth confidence map (mono8) recorded for this image.
    pub gt_confidence: Option<Arc<ImageMsg>>,
}

/// A video sample waiting for its picture: where it came from.
#[derive(Debug)]
struct VideoSample {
    file: usize,
    image: Arc<ImageMsg>,
    location: Location,
}

/// Messages read ahead of the video sample whose outcomes the decoding threads have not given
/// yet, at most (with the compressed and decoded bytes [`GroupDecoder`] caps).
const MESSAGES_AHEAD: usize = 1 << 16;

/// What was read ahead of the outcomes taken back from the decoding threads, in stream order.
enum Ahead {
    Message(Box<DecodedMessage>),
    /// A video sample given to its group's thread, at its log time.
    Sample(u64),
}

/// The image channel's video decoder.
enum VideoDecode {
    /// One decoder on the reader's thread.
    Reader(StreamDecoder<VideoSample>),
    /// Groups of pictures on decoding threads.
    Workers(GroupDecoder<VideoSample>),
}

impl VideoDecode {
    fn decoder_name(&self) -> Option<String> {
        match self {
            VideoDecode::Reader(d) => d.decoder_name(),
            VideoDecode::Workers(d) => d.decoder_name(),
        }
    }

    /// Whether pictures may come out later than their samples: a reordering stream's, and
    /// always from the decoding threads.
    fn reorders(&self) -> bool {
        match self {
            VideoDecode::Reader(d) => d.reorders(),
            VideoDecode::Workers(_) => true,
        }
    }
}

/// The kinematics and camera model a frame takes: the latest at or before it.
#[derive(Debug, Clone, Default)]
struct State {
    /// Left, right.
    joints: [Option<Arc<JointStateMsg>>; 2],
    tips: [Option<TipPoseMsg>; 2],
    camera: Option<Arc<CameraModelMsg>>,
}

/// The size of an image, or why it cannot be used.
pub fn image_size(image: &ImageMsg) -> Result<(u32, u32), PixelError> {
    let (w, h) = match &image.payload {
        ImagePayload::Compressed { format, data } => {
            let compressed = |e: std::io::Error| PixelError::Compressed {
                format: format.clone(),
                message: e.to_string(),
            };
            let reader = image::ImageReader::new(Cursor::new(data))
                .with_guessed_format()
                .map_err(compressed)?;
            if reader.format().is_none() {
                return Err(PixelError::UnknownFormat {
                    format: format.clone(),
                    len: data.len(),
                });
            }
            reader
                .into_dimensions()
                .map_err(|e| PixelError::Compressed {
                    format: format.clone(),
                    message: e.to_string(),
                })?
        }
        ImagePayload::Raw {
            width,
            height,
            encoding,
            step,
            data,
        } => {
            check_raw_layout(*width, *height, encoding, *step, data.len())?;
            (*width, *height)
        }
        ImagePayload::Video { format, .. } => {
            return Err(PixelError::VideoSample {
                format: format.clone(),
            });
        }
    };
    if w == 0 || h == 0 {
        return Err(PixelError::ZeroSized {
            width: w,
            height: h,
        });
    }
    Ok((w, h))
}

/// Whether the channel on `topic` carries video.
fn is_video_topic(channels: &[ChannelInfo], topic: &str) -> bool {
    channels
        .iter()
        .any(|c| c.topic == topic && c.kind == Some(crate::codec::MessageKind::CompressedVideo))
}

/// What was read in the first pass: channels, start time, and which image timestamps are annotated
/// (with the log time their annotation arrives at) — 16 bytes each, not the annotations.
struct Prepass {
    channels: Vec<ChannelInfo>,
    start_ns: u64,
    /// The last message's log time (0 when nothing was read).
    end_ns: u64,
    annotated: BTreeMap<u64, u64>,
    /// Messages per topic over all files, when every file's summary counts them.
    topic_counts: Option<BTreeMap<String, u64>>,
}

/// The frames of a recording, in log-time order.
pub struct Frames<'a> {
    /// The frames the summary promises (no time range), for progress bars.
    expected_frames: Option<u64>,
    stream: MessageStream<'a>,
    roles: BTreeMap<Role, String>,
    role_of_topic: HashMap<String, Role>,
    options: AssembleOptions,
    /// Every channel of the recordings, as `topic (schema, message encoding)`.
    channels_seen: Vec<String>,
    /// The recordings' first and last message log times.
    span_ns: (u64, u64),
    range: (u64, u64),
    /// Annotated image timestamp → the log time its annotation arrives at (from the first pass).
    annotated: BTreeMap<u64, u64>,
    matched: BTreeSet<u64>,
    /// Annotations read but not yet attached, by image timestamp.
    arrived: BTreeMap<u64, (Arc<DissectionAnnotation>, Arc<[AnnotationProblem]>)>,
    /// Frames waiting for their annotation to arrive (in order), with its image timestamp.
    waiting: VecDeque<(Frame, Option<u64>)>,
    /// The latest kinematics and camera model.
    latest: State,
    /// The state after each change, by log time, while video pictures may come out later than
    /// their samples (a reordering stream): a frame takes the state at its own time.
    recent: VecDeque<(u64, State)>,
    gt_maps: BTreeMap<u64, Arc<ImageMsg>>,
    history: VecDeque<ContextFrame>,
    /// The image channel's video decoder (when it carries video).
    video: VideoDecode,
    /// Read ahead of the decoding threads' outcomes.
    ahead: VecDeque<Ahead>,
    /// The message stream has ended (what was read ahead may still wait).
    stream_ended: bool,
    /// The newest image, held until the next one shows whether an annotation is nearer to it.
    pending: Option<Frame>,
    previous_image_ns: Option<u64>,
    ready: VecDeque<Frame>,
    in_range_seen: u64,
    delivered: u64,
    problems: ProblemLog,
    /// The image samples of the selection's time range that gave no frame, by cause.
    lost: FramesLost,
    finished: bool,
}

impl<'a> Frames<'a> {
    pub fn new(recording: &'a Recording, options: AssembleOptions) -> Frames<'a> {
        let pre = prepass(recording, &options);
        let roles = resolve_roles(&pre.channels, &options.topics);
        let mut problems = ProblemLog::default();
        for role in [
            Role::Image,
            Role::CameraInfo,
            Role::JointsLeft,
            Role::JointsRight,
            Role::TipLeft,
            Role::TipRight,
        ] {
            if !roles.contains_key(&role) {
                let detail = match options.topics.get(&role) {
                    Some(t) => format!(
                        "no channel of a fitting schema on {t:?} for the {} role",
                        role.name()
                    ),
                    None => format!("no channel for the {} role", role.name()),
                };
                problems.report(ProblemKind::MissingChannel, Location::default(), detail);
            }
        }
        let range = (
            options.start.map_or(0, |b| b.resolve(pre.start_ns)),
            options.end.map_or(u64::MAX, |b| b.resolve(pre.start_ns)),
        );
        let lead_ns = options
            .context_offsets_s
            .iter()
            .fold(0.0f64, |a, b| a.max(*b))
            .mul_add(1e9, 0.5e9) as u64;
        // Annotations of the selected frames may be logged before or after their images: read
        // far enough to meet them.
        // (An empty range, start after end, selects nothing: `range_is_empty`.)
        let annotation_times = pre
            .annotated
            .range(range.0..=range.1.max(range.0))
            .map(|(_, log)| *log);
        let (first_annotation, last_annotation) =
            annotation_times.fold((u64::MAX, 0), |(lo, hi), t| (lo.min(t), hi.max(t)));
        // Video decodes from the keyframe at or before the first frame it must give.
        let video_from_ns = match roles.get(&Role::Image) {
            Some(topic) if range.0 > 0 && is_video_topic(&pre.channels, topic) => {
                let want = range.0.saturating_sub(lead_ns);
                Some(
                    video::keyframe_at_or_before(&recording.files, topic, want, pre.start_ns)
                        .unwrap_or(pre.start_ns),
                )
            }
            _ => None,
        };
        let read = ReadOptions {
            start_ns: (range.0 > 0).then(|| {
                range
                    .0
                    .saturating_sub(lead_ns)
                    .min(first_annotation)
                    .min(video_from_ns.unwrap_or(u64::MAX))
            }),
            end_ns: (range.1 < u64::MAX).then_some(range.1.max(last_annotation)),
            topics: (!options.all_channels).then(|| roles.values().cloned().collect()),
        };
        let role_of_topic = roles.iter().map(|(r, t)| (t.clone(), *r)).collect();
        let expected_frames = match (&pre.topic_counts, roles.get(&Role::Image)) {
            (Some(counts), Some(topic)) if options.start.is_none() && options.end.is_none() => {
                counts
                    .get(topic)
                    .map(|n| n.div_ceil(u64::from(options.every.max(1))))
            }
            _ => None,
        };
        let video = match options.decode_workers {
            0 => VideoDecode::Reader(StreamDecoder::new(options.decoder)),
            n => VideoDecode::Workers(GroupDecoder::new(
                n,
                options.decoder,
                options.context_size_px,
            )),
        };
        Frames {
            expected_frames,
            stream: recording.stream(&read),
            roles,
            role_of_topic,
            options,
            channels_seen: pre
                .channels
                .iter()
                .map(|c| format!("{} ({}, {})", c.topic, c.schema, c.message_encoding))
                .collect(),
            span_ns: (pre.start_ns, pre.end_ns),
            range,
            annotated: pre.annotated,
            matched: BTreeSet::new(),
            arrived: BTreeMap::new(),
            waiting: VecDeque::new(),
            latest: State::default(),
            recent: VecDeque::new(),
            gt_maps: BTreeMap::new(),
            history: VecDeque::new(),
            video,
            ahead: VecDeque::new(),
            stream_ended: false,
            pending: None,
            previous_image_ns: None,
            ready: VecDeque::new(),
            in_range_seen: 0,
            delivered: 0,
            problems,
            lost: FramesLost::default(),
            finished: false,
        }
    }

    /// Which topic plays each role.
    pub fn roles(&self) -> &BTreeMap<Role, String> {
        &self.roles
    }

    /// Every channel of the recordings, as `topic (schema, message encoding)`: what a user needs
    /// to pick `--topic` overrides when a role is missed.
    pub fn channels_seen(&self) -> &[String] {
        &self.channels_seen
    }

    /// How many frames the recordings' summaries promise (indexed files, no time range); the
    /// frames delivered may be fewer (damage) — an estimate for progress.
    pub fn expected_frames(&self) -> Option<u64> {
        self.expected_frames
    }

    /// The recordings' first and last message log times (what `--start`/`--end` select from).
    pub fn span_ns(&self) -> (u64, u64) {
        self.span_ns
    }

    /// Refuses, before any frame is read, a selection that can yield no frame: a `--topics`
    /// override that matches no channel, no channel for the image role, a time range that is
    /// empty or lies outside the recordings. Bad arguments are [`Error::InvalidArgument`].
    pub fn check_selection(&self) -> Result<(), Error> {
        let channels = if self.channels_seen.is_empty() {
            "none".to_owned()
        } else {
            self.channels_seen.join(", ")
        };
        for (role, topic) in &self.options.topics {
            if self.roles.get(role) != Some(topic) {
                return Err(Error::invalid(format!(
                    "--topics {}={topic} matches no channel of a fitting schema; the channels: \
                     {channels}",
                    role.name()
                )));
            }
        }
        if !self.roles.contains_key(&Role::Image) {
            return Err(self.no_frames("no channel plays the image role"));
        }
        if self.range.0 > self.range.1 {
            return Err(Error::invalid(
                "the time range is empty: --start resolves after --end",
            ));
        }
        let (first, last) = self.span_ns;
        if self.range.0 > last || self.range.1 < first {
            return Err(Error::invalid(format!(
                "--start/--end select nothing: the recordings span {:.3} s (log times {first} to \
                 {last} ns); --start and --end take seconds from the start or absolute \
                 nanoseconds",
                last.saturating_sub(first) as f64 / 1e9
            )));
        }
        Ok(())
    }

    /// The error of a run that yielded no frame: `reason`, the channels seen, the roles missed.
    pub fn no_frames(&self, reason: &str) -> Error {
        Error::NoFrames {
            reason: format!("{reason} in {}", self.stream.file_names().join(", ")),
            channels_seen: self.channels_seen.clone(),
            roles_missed: Role::VARIANTS
                .iter()
                .filter(|r| !self.roles.contains_key(r))
                .map(|r| r.name().to_owned())
                .collect(),
        }
    }

    /// The decoder that decoded the image channel's video (`openh264`, `ffmpeg hevc (libavcodec
    /// 59.37.100)`), once its first sample chose it; `None` for images.
    pub fn video_decoder(&self) -> Option<String> {
        self.video.decoder_name()
    }

    /// The CPU time the decoding threads spent on the video so far, ns (0 when it is decoded on
    /// this thread, where it is the reader's time).
    pub fn decode_threads_cpu_ns(&self) -> u64 {
        match &self.video {
            VideoDecode::Reader(_) => 0,
            VideoDecode::Workers(d) => d.cpu_ns(),
        }
    }

    /// The groups of pictures the video was cut into so far, to decode apart on the decoding
    /// threads; `None` when it is decoded on this thread (or there is none).
    pub fn video_groups(&self) -> Option<u64> {
        match &self.video {
            VideoDecode::Reader(_) => None,
            VideoDecode::Workers(d) => Some(d.groups_started()),
        }
    }

    /// Annotations in the recording (whether or not their frames are selected).
    pub fn annotation_count(&self) -> usize {
        self.annotated.len()
    }

    /// Reading, decoding and assembly problems so far.
    pub fn problems(&self) -> ProblemLog {
        let mut all = self.stream.problems();
        all.merge(self.problems.clone());
        all
    }

    /// The frames of the selection's time range lost so far, by cause (`--every` not applied:
    /// a lost sample leaves no frame to count it by).
    pub fn frames_lost(&self) -> &FramesLost {
        &self.lost
    }

    /// Counts the image sample at `t_ns` that gave no frame, when it lies in the selection.
    fn lose(&mut self, t_ns: u64, cause: LossCause) {
        if (self.range.0..=self.range.1).contains(&t_ns) {
            self.lost.add(cause);
        }
    }

    pub fn channel_counts(&self) -> &BTreeMap<(usize, u16), ChannelCount> {
        &self.stream.counts
    }

    fn location(&self, file: usize, topic: &str, log_time_ns: u64, file_offset: u64) -> Location {
        Location {
            file: self.stream.file_name(file).to_owned(),
            topic: Some(topic.to_owned()),
            log_time_ns: Some(log_time_ns),
            file_offset: Some(file_offset),
        }
    }

    fn on_message(&mut self, m: DecodedMessage) {
        let Some(role) = self.role_of_topic.get(&m.channel.topic).copied() else {
            return;
        };
        // Messages at the pending frame's own time still count as "at or before" it.
        let same_time = self
            .pending
            .as_ref()
            .is_some_and(|p| p.log_time_ns == m.log_time_ns);
        let (file, channel, offset) = (m.file, m.channel, m.file_offset);
        let location = |s: &Self| s.location(file, &channel.topic, m.log_time_ns, offset);
        match (role, m.message) {
            (Role::JointsLeft | Role::JointsRight, Message::JointState(j)) => {
                let j = Arc::new(j);
                let left = role == Role::JointsLeft;
                if same_time && let Some(p) = self.pending.as_mut() {
                    *(if left {
                        &mut p.joints_left
                    } else {
                        &mut p.joints_right
                    }) = Some(j.clone());
                }
                self.latest.joints[usize::from(!left)] = Some(j);
                self.remember_state(m.log_time_ns);
            }
            (Role::TipLeft | Role::TipRight, Message::TipPose(t)) => {
                let left = role == Role::TipLeft;
                if same_time && let Some(p) = self.pending.as_mut() {
                    *(if left {
                        &mut p.tip_left
                    } else {
                        &mut p.tip_right
                    }) = Some(t.clone());
                }
                self.latest.tips[usize::from(!left)] = Some(t);
                self.remember_state(m.log_time_ns);
            }
            (Role::CameraInfo, Message::CameraModel(c)) => {
                let c = Arc::new(c);
                if same_time && let Some(p) = self.pending.as_mut() {
                    p.camera = Some(c.clone());
                }
                self.latest.camera = Some(c);
                self.remember_state(m.log_time_ns);
            }
            (Role::GtConfidence, Message::Image(img)) => {
                let img = Arc::new(img);
                if same_time && let Some(p) = self.pending.as_mut() {
                    p.gt_confidence = Some(img.clone());
                }
                self.gt_maps.insert(m.log_time_ns, img);
            }
            (Role::Image, Message::Image(img)) => {
                let location = location(self);
                let img = Arc::new(img);
                // Every video sample goes through the decoder, a duplicate too (the samples
                // after it need it); its picture may come out with a later sample's.
                if let ImagePayload::Video { format, data } = &img.payload {
                    let sample = VideoSample {
                        file,
                        image: Arc::clone(&img),
                        location,
                    };
                    let t = m.log_time_ns;
                    match &mut self.video {
                        VideoDecode::Reader(d) => {
                            let outcomes = d.push(sample, t, img.stamp_ns, format, data);
                            let decoded = Decoded::all(outcomes, self.options.context_size_px);
                            self.on_decoded(t, decoded);
                        }
                        VideoDecode::Workers(d) => {
                            d.push(sample, t, Arc::clone(&img));
                            self.ahead.push_back(Ahead::Sample(t));
                        }
                    }
                    return;
                }
                if self.previous_image_ns == Some(m.log_time_ns) {
                    self.problems.report(
                        ProblemKind::DuplicateFrame,
                        location,
                        "a second image at the same log time; dropped",
                    );
                    return;
                }
                match image_size(&img) {
                    Ok(size) => self.on_image(file, m.log_time_ns, img, None, size),
                    Err(why) => {
                        self.problems
                            .report(ProblemKind::BadImage, location, why.to_string());
                        self.lose(m.log_time_ns, LossCause::BadImage);
                    }
                }
            }
            (Role::Annotation, Message::Annotation(a)) => {
                let problems = validate(&a);
                for p in &problems {
                    self.problems
                        .report(ProblemKind::BadAnnotation, location(self), p.to_string());
                }
                self.arrived
                    .insert(a.image_timestamp_ns, (Arc::new(a), Arc::from(problems)));
                self.attach_arrived();
            }
            (role, _) => {
                let loc = location(self);
                self.problems.report(
                    ProblemKind::InvalidSchema,
                    loc,
                    format!("message does not fit the {} role", role.name()),
                );
            }
        }
    }

    /// What a video sample at `t_ns` and the samples before it whose pictures it completed
    /// became, in the order one decoder gives them.
    fn on_decoded(&mut self, t_ns: u64, decoded: Vec<Decoded<VideoSample>>) {
        self.remember_state(t_ns);
        for d in decoded {
            self.on_video_outcome(d);
        }
    }

    /// A message read while outcomes of the decoding threads are awaited waits behind them; a
    /// video sample is given to its group's thread at once.
    fn read(&mut self, m: DecodedMessage) {
        let video_sample = matches!(self.video, VideoDecode::Workers(_))
            && self.role_of_topic.get(&m.channel.topic) == Some(&Role::Image)
            && matches!(
                &m.message,
                Message::Image(ImageMsg {
                    payload: ImagePayload::Video { .. },
                    ..
                })
            );
        if self.ahead.is_empty() || video_sample {
            self.on_message(m);
        } else {
            self.ahead.push_back(Ahead::Message(Box::new(m)));
        }
    }

    /// Handles what was read ahead, in order, as far as the decoding threads have given the
    /// outcomes; waits for them when the stream ended or no more may be read ahead. False when
    /// nothing was handled.
    fn take_ahead(&mut self) -> bool {
        let sample_t = match self.ahead.front() {
            None => return false,
            Some(Ahead::Sample(t)) => *t,
            Some(Ahead::Message(_)) => {
                if let Some(Ahead::Message(m)) = self.ahead.pop_front() {
                    self.on_message(*m);
                }
                return true;
            }
        };
        let VideoDecode::Workers(d) = &mut self.video else {
            self.ahead.pop_front();
            return true;
        };
        let block = self.stream_ended || !d.may_read_ahead() || self.ahead.len() >= MESSAGES_AHEAD;
        match d.take(block) {
            Some(decoded) => {
                self.ahead.pop_front();
                self.on_decoded(sample_t, decoded);
                true
            }
            None if block => {
                self.ahead.pop_front();
                true
            }
            None => false,
        }
    }

    /// A video sample's picture (at the log time the decoder gives it), or why it has none.
    fn on_video_outcome(&mut self, outcome: Decoded<VideoSample>) {
        let Decoded {
            tag,
            log_time_ns,
            picture,
        } = outcome;
        match picture {
            Err(why) => {
                self.problems
                    .report(why.problem_kind(), tag.location, why.to_string());
                self.lose(log_time_ns, why.loss_cause());
            }
            Ok(_) if self.previous_image_ns == Some(log_time_ns) => {
                self.problems.report(
                    ProblemKind::DuplicateFrame,
                    tag.location,
                    "a second image at the same log time; dropped",
                );
            }
            Ok(picture) => {
                let size = picture.rgb.dimensions();
                self.on_image(tag.file, log_time_ns, tag.image, Some(picture), size);
            }
        }
    }

    /// Keeps the state after a change at `t_ns` while the video may deliver frames late.
    fn remember_state(&mut self, t_ns: u64) {
        if !self.video.reorders() {
            return;
        }
        self.recent.push_back((t_ns, self.latest.clone()));
        let keep_ns = context_window_ns(&self.options.context_offsets_s);
        while self.recent.len() > 1 && self.recent[1].0.saturating_add(keep_ns) < t_ns {
            self.recent.pop_front();
        }
    }

    /// The kinematics and camera model at or before `t_ns`.
    fn state_at(&self, t_ns: u64) -> State {
        match self.recent.back() {
            Some((newest, _)) if *newest > t_ns => self
                .recent
                .iter()
                .rev()
                .find(|(t, _)| *t <= t_ns)
                .or(self.recent.front())
                .map(|(_, s)| s.clone())
                .unwrap_or_default(),
            _ => self.latest.clone(),
        }
    }

    fn on_image(
        &mut self,
        file: usize,
        t: u64,
        image: Arc<ImageMsg>,
        picture: Option<Picture>,
        (width, height): (u32, u32),
    ) {
        let previous = self.previous_image_ns.replace(t);
        if let Some(p) = self.pending.take() {
            self.release(p, previous.map(|_| t));
        }
        let (pixels, context_pixels) = match picture {
            Some(p) => (Some(p.rgb), Some(p.context)),
            None => (None, None),
        };
        self.history.push_back(ContextFrame {
            log_time_ns: t,
            image: image.clone(),
            pixels: context_pixels.clone(),
        });
        let keep_ns = context_window_ns(&self.options.context_offsets_s);
        while self
            .history
            .front()
            .is_some_and(|f| f.log_time_ns + keep_ns < t)
        {
            self.history.pop_front();
        }
        let context = self
            .options
            .context_offsets_s
            .iter()
            .map(|o| {
                let target = t as i128 - (*o * 1e9) as i128;
                self.history
                    .iter()
                    .min_by_key(|f| (f.log_time_ns as i128 - target).abs())
                    .cloned()
                    .unwrap_or(ContextFrame {
                        log_time_ns: t,
                        image: image.clone(),
                        pixels: context_pixels.clone(),
                    })
            })
            .collect();
        while self.gt_maps.first_key_value().is_some_and(|(k, _)| *k < t) {
            self.gt_maps.pop_first();
        }
        let state = self.state_at(t);
        self.pending = Some(Frame {
            index: 0,
            file,
            log_time_ns: t,
            width,
            height,
            context,
            joints_left: state.joints[0].clone(),
            joints_right: state.joints[1].clone(),
            tip_left: state.tips[0].clone(),
            tip_right: state.tips[1].clone(),
            camera: state.camera,
            annotation: None,
            annotation_problems: Arc::from([]),
            gt_confidence: self.gt_maps.get(&t).cloned(),
            image,
            pixels,
            context_pixels,
        });
    }

    /// Attaches the annotation and queues the frame if it is selected. `next_ns` is the next
    /// image's time (None at the end).
    fn release(&mut self, frame: Frame, next_ns: Option<u64>) {
        let t = frame.log_time_ns;
        let key = if self.annotated.contains_key(&t) {
            Some(t)
        } else {
            // The nearest image within half a frame period takes an annotation with no exact match.
            let prev = self
                .history
                .iter()
                .rev()
                .map(|f| f.log_time_ns)
                .find(|x| *x < t);
            let half = [prev.map(|p| t - p), next_ns.map(|n| n - t)]
                .into_iter()
                .flatten()
                .min()
                .map_or(0, |d| d / 2);
            let candidate = self
                .annotated
                .range(t.saturating_sub(half)..=t.saturating_add(half))
                .map(|(k, _)| *k)
                .filter(|k| !self.matched.contains(k))
                .min_by_key(|k| k.abs_diff(t));
            if let Some(k) = candidate {
                self.problems.report(
                    ProblemKind::InexactAnnotation,
                    Location {
                        topic: self.roles.get(&Role::Annotation).cloned(),
                        log_time_ns: Some(t),
                        ..Location::default()
                    },
                    format!(
                        "annotation for {k} matched to the image at {t} ({} ns away)",
                        k.abs_diff(t)
                    ),
                );
            }
            candidate
        };
        if let Some(k) = key {
            self.matched.insert(k);
        }
        if t < self.range.0 || t > self.range.1 {
            self.arrived.remove(&t);
            return;
        }
        let selected_index = self.in_range_seen;
        self.in_range_seen += 1;
        if selected_index.is_multiple_of(u64::from(self.options.every)) {
            self.waiting.push_back((frame, key));
            self.attach_arrived();
        } else if let Some(k) = key {
            self.arrived.remove(&k);
        }
    }

    /// Gives waiting frames the annotations that have arrived, and passes on the frames at the
    /// front that have theirs.
    fn attach_arrived(&mut self) {
        for (frame, key) in self.waiting.iter_mut() {
            if let Some(k) = *key
                && let Some((a, problems)) = self.arrived.remove(&k)
            {
                frame.annotation = Some(a);
                frame.annotation_problems = problems;
                *key = None;
            }
        }
        // Annotations of frames already passed on (not selected, or late duplicates) are dropped.
        let waiting_keys: BTreeSet<u64> = self.waiting.iter().filter_map(|(_, k)| *k).collect();
        let matched = &self.matched;
        self.arrived
            .retain(|k, _| !matched.contains(k) || waiting_keys.contains(k));
        while self.waiting.front().is_some_and(|(_, k)| k.is_none()) {
            let (mut frame, _) = self.waiting.pop_front().expect("front exists");
            frame.index = self.delivered;
            self.delivered += 1;
            self.ready.push_back(frame);
        }
    }

    fn finish(&mut self) {
        let drained = match &mut self.video {
            VideoDecode::Reader(d) => Decoded::all(d.drain(), self.options.context_size_px),
            VideoDecode::Workers(d) => d.finish(),
        };
        for outcome in drained {
            self.on_video_outcome(outcome);
        }
        if let Some(p) = self.pending.take() {
            self.release(p, None);
        }
        // Annotations that never arrived in the main pass (they decoded in the first): none expected.
        for (_, key) in self.waiting.iter_mut() {
            *key = None;
        }
        self.attach_arrived();
        let topic = self.roles.get(&Role::Annotation).cloned();
        let unmatched: Vec<u64> = self
            .annotated
            .keys()
            .filter(|k| !self.matched.contains(k) && **k >= self.range.0 && **k <= self.range.1)
            .copied()
            .collect();
        for k in unmatched {
            self.problems.report(
                ProblemKind::UnmatchedAnnotation,
                Location {
                    topic: topic.clone(),
                    log_time_ns: Some(k),
                    ..Location::default()
                },
                "no image within half a frame period of the annotated timestamp",
            );
        }
        self.finished = true;
    }
}

impl Iterator for Frames<'_> {
    type Item = Frame;

    fn next(&mut self) -> Option<Frame> {
        loop {
            if let Some(f) = self.ready.pop_front() {
                return Some(f);
            }
            if self.finished {
                return None;
            }
            if self.take_ahead() {
                continue;
            }
            if self.stream_ended {
                self.finish();
                continue;
            }
            match self.stream.next() {
                Some(m) => self.read(m),
                None => self.stream_ended = true,
            }
        }
    }
}

fn prepass(recording: &Recording, options: &AssembleOptions) -> Prepass {
    let mut channels: Vec<ChannelInfo> = Vec::new();
    let mut by_topic: BTreeMap<String, BTreeMap<u64, u64>> = BTreeMap::new();
    let (mut start_ns, mut end_ns) = (u64::MAX, 0u64);
    let mut topic_counts: Option<BTreeMap<String, u64>> = Some(BTreeMap::new());
    for file in &recording.files {
        let mut registry = SchemaRegistry::default();
        let probe = Source::new(file, ReadOptions::default());
        match (probe.topic_counts(), topic_counts.as_mut()) {
            (Some(counts), Some(all)) => {
                for (t, n) in counts {
                    *all.entry(t.clone()).or_insert(0) += n;
                }
            }
            _ => topic_counts = None,
        }
        // Indexed files: channels and start time from the summary, and only the chunks that hold
        // annotations are read. Others are read through once.
        let annotation_topics: Option<BTreeSet<String>> =
            (probe.mode() == ReadMode::Indexed).then(|| {
                probe
                    .channels()
                    .iter()
                    .filter(|c| c.schema_name == esd_core::annotation::SCHEMA_NAME)
                    .map(|c| c.topic.clone())
                    .collect()
            });
        let mut seen: BTreeSet<u16> = BTreeSet::new();
        for c in probe.channels() {
            seen.insert(c.id);
            channels.push(ChannelInfo::of(&c));
        }
        if let Some(t) = probe.start_time_ns() {
            start_ns = start_ns.min(t);
        }
        if let Some(t) = probe.end_time_ns() {
            end_ns = end_ns.max(t);
        }
        let source = match annotation_topics {
            Some(topics) => Source::new(
                file,
                ReadOptions {
                    topics: Some(topics),
                    ..ReadOptions::default()
                },
            ),
            None => probe,
        };
        for raw in source {
            start_ns = start_ns.min(raw.log_time_ns);
            end_ns = end_ns.max(raw.log_time_ns);
            if seen.insert(raw.channel.id) {
                channels.push(ChannelInfo::of(&raw.channel));
            }
            if raw.channel.schema_name != esd_core::annotation::SCHEMA_NAME {
                continue;
            }
            // Decoding problems are reported by the main pass; here they are only skipped.
            if let Ok(d) = registry.decoder(&raw.channel)
                && let Ok(Message::Annotation(a)) = d.decode(&raw.data)
            {
                by_topic
                    .entry(raw.channel.topic.clone())
                    .or_default()
                    .insert(a.image_timestamp_ns, raw.log_time_ns);
            }
        }
    }
    let roles = resolve_roles(&channels, &options.topics);
    let annotated = roles
        .get(&Role::Annotation)
        .and_then(|t| by_topic.remove(t))
        .unwrap_or_default();
    Prepass {
        channels,
        start_ns: if start_ns == u64::MAX { 0 } else { start_ns },
        end_ns,
        annotated,
        topic_counts,
    }
}
