//! Decoding on worker threads: the reader cuts a stream into groups of pictures at keyframes that
//! a fresh decoder can start from ([`VideoFormat::group_start`]; given first the parameter sets
//! seen before when the keyframe lacks them) and hands each group to the
//! next free decoding thread, which decodes it with a decoder of its own (a new
//! [`StreamDecoder`] per group, drained at the group's end) and makes each picture's small
//! context image there. The reader takes the outcomes back in stream order, sample by sample,
//! as the one decoder of [`StreamDecoder`] would give them. Compressed samples ahead of the
//! reader and decoded pictures ahead of it are capped (docs/design.md#memory-bounds).

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TryRecvError, unbounded};

use super::format::{GroupStart, ParameterSets};
use super::{DecoderChoice, Picture, StreamDecoder, VideoError, VideoFormat};
use crate::messages::{ImageMsg, ImagePayload};
use esd_core::cpu_clock::ThreadCpu;

/// Compressed bytes read ahead of the samples whose outcomes the reader has taken.
pub const COMPRESSED_AHEAD_BYTES: usize = 32 << 20;
/// Decoded bytes (RGB and context images) ahead of the reader, per decoding thread: 10 frames
/// of 1920x1080, 2.5 of 3840x2160. A second thread keeps pace only while the group ahead may
/// hold half a group (15 frames of a 30-frame group); with less it waits for room.
pub const DECODED_AHEAD_BYTES_PER_WORKER: usize = 64 << 20;
/// Groups given out and not yet taken back, per decoding thread.
const GROUPS_PER_WORKER: usize = 2;
/// The fewest samples of a group: a stream of keyframes only (intra) is not cut at every one.
const MIN_GROUP_SAMPLES: usize = 8;

/// What became of one sample: its picture and context image (or why it has none), at a log time.
#[derive(Debug)]
pub struct Decoded<T> {
    pub tag: T,
    /// As [`super::Outcome::log_time_ns`].
    pub log_time_ns: u64,
    pub picture: Result<Picture, VideoError>,
}

impl<T> Decoded<T> {
    /// One decoder's outcomes, with their pictures' context images at `context_px`.
    pub fn all(outcomes: Vec<super::Outcome<T>>, context_px: Option<(u32, u32)>) -> Vec<Self> {
        outcomes
            .into_iter()
            .map(|o| Decoded {
                tag: o.tag,
                log_time_ns: o.log_time_ns,
                picture: o.picture.map(|rgb| Picture::new(rgb, context_px)),
            })
            .collect()
    }
}

/// A sample given to a group's decoder.
struct Input<T> {
    tag: T,
    log_time_ns: u64,
    image: Arc<ImageMsg>,
    /// The stream's parameter sets to give the decoder first (Annex B), when a group starts at
    /// this sample and it lacks them.
    prefix: Option<Vec<u8>>,
}

/// What a decoding thread sends back for its group, in order.
enum Output<T> {
    /// The outcomes of one sample's push.
    Sample(Vec<Decoded<T>>, usize),
    /// The group's end: the pictures drained from its decoder, whether a picture came out of
    /// the group, and the decoder's name.
    End(Vec<Decoded<T>>, usize, bool, Option<String>),
}

/// A group given out: its samples go in through `input` until it ends.
struct Group<T> {
    index: u64,
    input: Option<Sender<Input<T>>>,
    output: Receiver<Output<T>>,
    /// Samples sent, and those whose outcomes were taken.
    sent: usize,
    taken: usize,
    /// The compressed bytes of the samples sent and not taken, in order.
    bytes: VecDeque<usize>,
}

/// A group's work for a decoding thread.
struct Job<T> {
    index: u64,
    input: Receiver<Input<T>>,
    output: Sender<Output<T>>,
}

/// The cap on decoded bytes ahead of the reader. The group the reader takes from (the front)
/// may always hold one batch, so the reader never waits on a thread that waits on the cap.
struct Budget {
    state: Mutex<BudgetState>,
    changed: Condvar,
    cap_bytes: usize,
}

#[derive(Default)]
struct BudgetState {
    used_bytes: usize,
    /// Decoded bytes waiting per group.
    by_group: BTreeMap<u64, usize>,
    front: u64,
    closed: bool,
}

impl Budget {
    /// Waits until group `index` may hand over `bytes`; false when the reader is gone.
    fn acquire(&self, index: u64, bytes: usize) -> bool {
        let Ok(mut s) = self.state.lock() else {
            return false;
        };
        loop {
            if s.closed {
                return false;
            }
            let own = s.by_group.get(&index).copied().unwrap_or(0);
            if s.used_bytes + bytes <= self.cap_bytes || (index == s.front && own == 0) {
                s.used_bytes += bytes;
                *s.by_group.entry(index).or_insert(0) += bytes;
                return true;
            }
            s = match self.changed.wait(s) {
                Ok(s) => s,
                Err(_) => return false,
            };
        }
    }

    fn release(&self, index: u64, bytes: usize) {
        if let Ok(mut s) = self.state.lock() {
            s.used_bytes -= bytes;
            if let Some(b) = s.by_group.get_mut(&index) {
                *b -= bytes;
            }
            self.changed.notify_all();
        }
    }

    fn set_front(&self, index: u64) {
        if let Ok(mut s) = self.state.lock() {
            s.by_group.retain(|g, _| *g >= index);
            s.front = index;
            self.changed.notify_all();
        }
    }

    fn close(&self) {
        if let Ok(mut s) = self.state.lock() {
            s.closed = true;
            self.changed.notify_all();
        }
    }
}

/// A stream decoded group by group on `workers` threads, its outcomes taken back in order.
pub struct GroupDecoder<T> {
    workers: usize,
    choice: DecoderChoice,
    context_px: Option<(u32, u32)>,
    /// Started at the first sample.
    jobs: Option<Sender<Job<T>>>,
    threads: Vec<JoinHandle<()>>,
    budget: Arc<Budget>,
    /// CPU time of the decoding threads (decoding, RGB and context images), ns.
    cpu_ns: Arc<AtomicU64>,
    groups: VecDeque<Group<T>>,
    next_index: u64,
    compressed_ahead_bytes: usize,
    /// The ended groups' outcomes not yet taken with a sample's.
    carried: Vec<Decoded<T>>,
    /// A picture came out of an earlier group: a sample before a keyframe is after damage.
    stream_started: bool,
    decoder_name: Option<String>,
    /// The parameter sets the stream carried so far.
    parameter_sets: ParameterSets,
    /// A CRA that may start a group, held until the next sample shows whether leading pictures
    /// (which refer behind it) follow.
    held: Option<Input<T>>,
}

impl<T> std::fmt::Debug for GroupDecoder<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroupDecoder")
            .field("workers", &self.workers)
            .field("groups", &self.groups.len())
            .field("compressed_ahead_bytes", &self.compressed_ahead_bytes)
            .finish()
    }
}

/// A video sample's format (one of those `CompressedVideo` names) and data.
fn video_of(image: &ImageMsg) -> Option<(VideoFormat, &[u8])> {
    match &image.payload {
        ImagePayload::Video { format, data } => Some((VideoFormat::parse(format)?, data)),
        _ => None,
    }
}

/// The bytes a batch of outcomes holds in pictures.
fn picture_bytes<T>(batch: &[Decoded<T>]) -> usize {
    batch
        .iter()
        .filter_map(|d| d.picture.as_ref().ok())
        .map(Picture::bytes)
        .sum()
}

impl<T: Send + 'static> GroupDecoder<T> {
    /// `workers` decoding threads (at least one), each picture's context image at `context_px`.
    pub fn new(
        workers: usize,
        choice: DecoderChoice,
        context_px: Option<(u32, u32)>,
    ) -> GroupDecoder<T> {
        let workers = workers.max(1);
        GroupDecoder {
            workers,
            choice,
            context_px,
            jobs: None,
            threads: Vec::new(),
            budget: Arc::new(Budget {
                state: Mutex::new(BudgetState::default()),
                changed: Condvar::new(),
                cap_bytes: DECODED_AHEAD_BYTES_PER_WORKER * workers,
            }),
            cpu_ns: Arc::new(AtomicU64::new(0)),
            groups: VecDeque::new(),
            next_index: 0,
            compressed_ahead_bytes: 0,
            carried: Vec::new(),
            stream_started: false,
            decoder_name: None,
            parameter_sets: ParameterSets::default(),
            held: None,
        }
    }

    /// The groups the stream was cut into so far.
    pub fn groups_started(&self) -> u64 {
        self.next_index
    }

    /// The decoder that ran (the first group's, once it ended).
    pub fn decoder_name(&self) -> Option<String> {
        self.decoder_name.clone()
    }

    /// The CPU time the decoding threads spent so far (decoding, RGB and context images), ns.
    pub fn cpu_ns(&self) -> u64 {
        self.cpu_ns.load(Ordering::Relaxed)
    }

    /// Whether the reader may read further ahead: the compressed bytes and the groups ahead
    /// of it are under their caps.
    pub fn may_read_ahead(&self) -> bool {
        self.compressed_ahead_bytes < COMPRESSED_AHEAD_BYTES
            && self.groups.len() < GROUPS_PER_WORKER * self.workers
    }

    /// Hands the stream's next sample (its `image` a video sample) to its group's thread; a
    /// keyframe a fresh decoder can start from begins a new group.
    pub fn push(&mut self, tag: T, log_time_ns: u64, image: Arc<ImageMsg>) {
        let mut input = Input {
            tag,
            log_time_ns,
            image,
            prefix: None,
        };
        let image = Arc::clone(&input.image);
        let video = video_of(&image);
        if let Some(held) = self.held.take() {
            // the CRA starts a group if this sample shows no leading picture after it
            let cut = video.is_some_and(|(format, data)| format.no_leading_picture_at(data));
            self.send(held, cut);
        }
        let Some((format, data)) = video else {
            return self.send(input, false);
        };
        let start = format.group_start(data, &self.parameter_sets);
        if start != GroupStart::No && !ParameterSets::of(format, data).covers(format) {
            input.prefix = Some(self.parameter_sets.annex_b());
        }
        self.parameter_sets.remember(format, data);
        match start {
            GroupStart::No => self.send(input, false),
            GroupStart::Here => self.send(input, true),
            GroupStart::UnlessLeading => self.held = Some(input),
        }
    }

    /// Gives `input` to the group being filled, or to a new group when `cut` (and the group has
    /// its fewest samples) or when none is being filled.
    fn send(&mut self, mut input: Input<T>, cut: bool) {
        let current_open = self
            .groups
            .back()
            .is_some_and(|g| g.input.is_some() && !(cut && g.sent >= MIN_GROUP_SAMPLES));
        if !current_open {
            self.close_group();
            self.start_group();
        }
        let group = self.groups.back_mut().expect("a group was started");
        if group.sent > 0 {
            input.prefix = None;
        }
        let bytes = match &input.image.payload {
            ImagePayload::Video { data, .. } => data.len(),
            _ => 0,
        };
        if group.input.as_ref().is_some_and(|s| s.send(input).is_ok()) {
            group.sent += 1;
            group.bytes.push_back(bytes);
            self.compressed_ahead_bytes += bytes;
        }
    }

    /// Ends the group being filled (the stream ended); a held CRA goes into it.
    pub fn end_input(&mut self) {
        if let Some(held) = self.held.take() {
            self.send(held, false);
        }
        self.close_group();
    }

    fn close_group(&mut self) {
        if let Some(g) = self.groups.back_mut() {
            g.input = None;
        }
    }

    fn start_group(&mut self) {
        let jobs = match &self.jobs {
            Some(jobs) => jobs.clone(),
            None => self.start_threads(),
        };
        let (input_tx, input_rx) = unbounded();
        let (output_tx, output_rx) = unbounded();
        let index = self.next_index;
        self.next_index += 1;
        let job = Job {
            index,
            input: input_rx,
            output: output_tx,
        };
        if jobs.send(job).is_ok() {
            self.groups.push_back(Group {
                index,
                input: Some(input_tx),
                output: output_rx,
                sent: 0,
                taken: 0,
                bytes: VecDeque::new(),
            });
        }
    }

    fn start_threads(&mut self) -> Sender<Job<T>> {
        let (tx, rx) = unbounded::<Job<T>>();
        for i in 0..self.workers {
            let (rx, budget) = (rx.clone(), Arc::clone(&self.budget));
            let (choice, context_px, cpu_ns) =
                (self.choice, self.context_px, Arc::clone(&self.cpu_ns));
            let spawned = std::thread::Builder::new()
                .name(format!("decode-{i}"))
                .spawn(move || decode_groups(&rx, &budget, &cpu_ns, choice, context_px));
            match spawned {
                Ok(handle) => self.threads.push(handle),
                // No thread at all leaves the jobs undone: the reader would wait for ever.
                Err(e) if self.threads.is_empty() => panic!("no decoding thread started: {e}"),
                Err(_) => break,
            }
        }
        self.jobs = Some(tx.clone());
        tx
    }

    /// The outcomes of the oldest sample whose outcomes were not taken (with those the groups
    /// before it gave at their end), in the order one decoder would give them; `None` when
    /// they are not there yet and `block` is false, or when no sample waits.
    pub fn take(&mut self, block: bool) -> Option<Vec<Decoded<T>>> {
        loop {
            // the sample waited for may be a held CRA: it goes on in its group
            let waits_for_input = self
                .groups
                .front()
                .is_none_or(|g| g.input.is_some() && g.taken == g.sent);
            if block
                && waits_for_input
                && let Some(held) = self.held.take()
            {
                self.send(held, false);
            }
            let group = self.groups.front()?;
            let ended = group.input.is_none() && group.taken == group.sent;
            if !ended && group.taken == group.sent {
                return None;
            }
            let received = if block {
                group.output.recv().ok()
            } else {
                match group.output.try_recv() {
                    Ok(out) => Some(out),
                    Err(TryRecvError::Empty) => return None,
                    Err(TryRecvError::Disconnected) => None,
                }
            };
            let out = received.expect("a decoding thread ends its group before it stops");
            let index = group.index;
            match out {
                Output::Sample(batch, bytes) => {
                    self.budget.release(index, bytes);
                    let group = self.groups.front_mut().expect("front exists");
                    group.taken += 1;
                    self.compressed_ahead_bytes -= group.bytes.pop_front().unwrap_or(0);
                    let mut all = std::mem::take(&mut self.carried);
                    all.extend(batch.into_iter().map(|d| self.relabel(d)));
                    return Some(all);
                }
                Output::End(batch, bytes, started, name) => {
                    self.budget.release(index, bytes);
                    let relabelled: Vec<Decoded<T>> =
                        batch.into_iter().map(|d| self.relabel(d)).collect();
                    self.carried.extend(relabelled);
                    self.stream_started |= started;
                    if self.decoder_name.is_none() {
                        self.decoder_name = name;
                    }
                    self.groups.pop_front();
                    self.budget.set_front(index + 1);
                }
            }
        }
    }

    /// The outcomes the last groups gave at their end, once every sample's were taken (the
    /// end of the stream).
    pub fn finish(&mut self) -> Vec<Decoded<T>> {
        self.end_input();
        let mut out = Vec::new();
        while let Some(batch) = self.take(true) {
            out.extend(batch);
        }
        out.extend(std::mem::take(&mut self.carried));
        out
    }

    /// A sample before a keyframe in a group whose fresh decoder had not started counts as
    /// after damage once an earlier group gave a picture (as the one decoder would say).
    fn relabel(&self, mut d: Decoded<T>) -> Decoded<T> {
        if self.stream_started && matches!(d.picture, Err(VideoError::BeforeKeyframe)) {
            d.picture = Err(VideoError::AwaitingKeyframe);
        }
        d
    }
}

impl<T> Drop for GroupDecoder<T> {
    fn drop(&mut self) {
        self.budget.close();
        self.groups.clear();
        self.jobs = None;
        for handle in self.threads.drain(..) {
            let _ = handle.join();
        }
    }
}

/// A decoding thread: each group it takes decoded by a new decoder, drained at the group's end.
fn decode_groups<T>(
    jobs: &Receiver<Job<T>>,
    budget: &Budget,
    cpu_ns: &AtomicU64,
    choice: DecoderChoice,
    context_px: Option<(u32, u32)>,
) {
    let pictures = |outcomes| Decoded::all(outcomes, context_px);
    for job in jobs.iter() {
        let mut decoder = StreamDecoder::<T>::new(choice);
        for input in job.input.iter() {
            let t = ThreadCpu::start();
            let (format, data) = match &input.image.payload {
                ImagePayload::Video { format, data } => (format.as_str(), data.as_slice()),
                _ => ("", &[][..]),
            };
            let with_prefix;
            let data = match &input.prefix {
                Some(prefix) => {
                    with_prefix = [prefix.as_slice(), data].concat();
                    with_prefix.as_slice()
                }
                None => data,
            };
            let batch = pictures(decoder.push(
                input.tag,
                input.log_time_ns,
                input.image.stamp_ns,
                format,
                data,
            ));
            let bytes = picture_bytes(&batch);
            cpu_ns.fetch_add(t.elapsed_ns(), Ordering::Relaxed);
            if !budget.acquire(job.index, bytes)
                || job.output.send(Output::Sample(batch, bytes)).is_err()
            {
                return;
            }
        }
        let t = ThreadCpu::start();
        let batch = pictures(decoder.drain());
        let bytes = picture_bytes(&batch);
        cpu_ns.fetch_add(t.elapsed_ns(), Ordering::Relaxed);
        let end = Output::End(batch, bytes, decoder.started(), decoder.decoder_name());
        if !budget.acquire(job.index, bytes) || job.output.send(end).is_err() {
            return;
        }
    }
}
