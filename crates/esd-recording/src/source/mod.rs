//! The recording source: memory-mapped MCAP files streamed in log-time order — through the summary's
//! chunk index when there is one (the schemas and channels the summary lacks taken from the data
//! section first), linearly otherwise — with every problem counted, never fatal.

pub mod problems;
mod registry;
mod summary;
mod walk;

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{Error, NotMcap, Result};
use problems::{Location, ProblemKind, ProblemLog};
pub use registry::{ChannelInfo, SchemaRegistry, resolve_roles};
use summary::Summary;
use walk::{Catalog, Ctx, Step};

/// A memory-mapped MCAP file.
pub struct McapFile {
    path: PathBuf,
    map: memmap2::Mmap,
}

impl McapFile {
    pub fn open(path: impl AsRef<Path>) -> Result<McapFile> {
        let path = path.as_ref().to_path_buf();
        let not_mcap = |why| Error::NotMcap {
            path: path.clone(),
            why,
        };
        let input = |cause| Error::Input {
            path: path.clone(),
            cause,
        };
        let meta = std::fs::metadata(&path).map_err(input)?;
        if meta.is_dir() {
            return Err(not_mcap(NotMcap::Directory));
        }
        if meta.len() == 0 {
            return Err(not_mcap(NotMcap::Empty));
        }
        let file = std::fs::File::open(&path).map_err(input)?;
        // SAFETY: the map is read-only; a file truncated under us by another process is outside
        // what the tool guards against (as for every reader of memory-mapped recordings).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(input)?;
        if !map.starts_with(walk::MAGIC) {
            return Err(not_mcap(NotMcap::NoMagic));
        }
        Ok(McapFile { path, map })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// The file header's profile and library, if the header reads.
    pub fn header(&self) -> Option<(String, String)> {
        let bytes = self.bytes();
        if !bytes.starts_with(walk::MAGIC) {
            return None;
        }
        let len = u64::from_le_bytes(bytes.get(9..17)?.try_into().ok()?);
        let body = bytes.get(17..17usize.checked_add(len.try_into().ok()?)?)?;
        walk::strings_fit(mcap::records::op::HEADER, body).ok()?;
        match mcap::read::parse_record(mcap::records::op::HEADER, body) {
            Ok(mcap::records::Record::Header(h)) => Some((h.profile, h.library)),
            _ => None,
        }
    }
}

/// A channel with its schema, shared by its messages.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMeta {
    pub id: u16,
    pub topic: String,
    pub schema_id: u16,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Arc<[u8]>,
    pub message_encoding: String,
    /// The channel record's metadata (e.g. ROS 2's `offered_qos_profiles`).
    pub metadata: BTreeMap<String, String>,
}

/// One message as stored: its channel, log time, payload and where it was found.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub channel: Arc<ChannelMeta>,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
    /// Offset of the record (or of the chunk holding it) in the file.
    pub file_offset: u64,
}

/// Which messages to read.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Only messages with `start_ns <= log time`.
    pub start_ns: Option<u64>,
    /// Only messages with `log time <= end_ns`.
    pub end_ns: Option<u64>,
    /// Only these topics (all when `None`).
    pub topics: Option<BTreeSet<String>>,
}

impl ReadOptions {
    fn wants(&self, topic: &str, log_time_ns: u64) -> bool {
        self.start_ns.is_none_or(|s| log_time_ns >= s)
            && self.end_ns.is_none_or(|e| log_time_ns <= e)
            && self.topics.as_ref().is_none_or(|t| t.contains(topic))
    }
}

/// How a file is being read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadMode {
    /// Chunks visited through the summary's chunk index, merged in log-time order.
    Indexed,
    /// Records read from start to end (no usable summary, or a damaged one).
    Linear,
}

/// A log-time-ordered stream of one file's messages.
pub struct Source<'a> {
    bytes: &'a [u8],
    /// The file's map, when reading one: pages of records already read are handed back to the
    /// kernel, so resident memory stays flat however long the recording is.
    map: Option<&'a memmap2::Mmap>,
    /// Everything before this offset has been handed back (gaps between chunks included).
    released_until: usize,
    name: String,
    options: ReadOptions,
    mode: ReadMode,
    catalog: Catalog,
    problems: ProblemLog,
    /// Indexed: chunk indexes still to load, sorted by start time (reversed: pop from the end).
    chunks: Vec<mcap::records::ChunkIndex>,
    /// Linear: the next record offset, or `None` once the data section is over.
    next_offset: Option<usize>,
    /// Messages loaded but not yet yielded, by (log time, load order).
    heap: BinaryHeap<Reverse<(u64, u64, usize)>>,
    pending: Vec<Option<RawMessage>>,
    free: Vec<usize>,
    sequence: u64,
    last_time_per_channel: HashMap<u16, u64>,
    expected_messages: Option<u64>,
    /// Messages per topic from the summary's statistics (indexed files).
    topic_counts: Option<BTreeMap<String, u64>>,
    summary_start_ns: Option<u64>,
    summary_end_ns: Option<u64>,
    delivered: u64,
}

impl<'a> Source<'a> {
    pub fn new(file: &'a McapFile, options: ReadOptions) -> Source<'a> {
        let mut source =
            Source::from_bytes(file.bytes(), file.path().display().to_string(), options);
        source.map = Some(&file.map);
        source
    }

    /// A source over MCAP bytes in memory; `name` is used in problem reports.
    pub fn from_bytes(bytes: &'a [u8], name: String, options: ReadOptions) -> Source<'a> {
        let mut problems = ProblemLog::default();
        let file_location = || Location {
            file: name.clone(),
            ..Location::default()
        };
        let summary = Summary::read(bytes).unwrap_or_else(|e| {
            problems.report(
                ProblemKind::NoSummary,
                file_location(),
                format!("summary unreadable ({e}); reading linearly"),
            );
            None
        });
        let mut source = Source {
            bytes,
            map: None,
            released_until: 0,
            name: name.clone(),
            options,
            mode: ReadMode::Linear,
            catalog: Catalog::default(),
            problems,
            chunks: Vec::new(),
            next_offset: None,
            heap: BinaryHeap::new(),
            pending: Vec::new(),
            free: Vec::new(),
            sequence: 0,
            last_time_per_channel: HashMap::new(),
            expected_messages: None,
            topic_counts: None,
            summary_start_ns: None,
            summary_end_ns: None,
            delivered: 0,
        };
        match summary {
            Some(summary)
                if !summary.chunk_indexes.is_empty() && summary.chunks_inside(bytes.len()) =>
            {
                source.read_indexed(summary)
            }
            summary => {
                if summary.is_some_and(|s| !s.chunks_inside(bytes.len())) {
                    source.problems.report(
                        ProblemKind::NoSummary,
                        file_location(),
                        "chunk index points past the end of the file; reading linearly",
                    );
                }
                if bytes.starts_with(walk::MAGIC) {
                    source.next_offset = Some(walk::MAGIC.len());
                } else {
                    source.problems.report(
                        ProblemKind::BadRecord,
                        Location {
                            file_offset: Some(0),
                            ..file_location()
                        },
                        "not an MCAP file (no magic bytes)",
                    );
                }
            }
        }
        source
    }

    /// Sets up reading through the chunk index: the channels (from the summary, completed from
    /// the data section), the chunks to visit, and what the statistics promise.
    fn read_indexed(&mut self, mut summary: Summary) {
        self.mode = ReadMode::Indexed;
        summary.complete(self.bytes);
        let catalog = std::mem::take(&mut summary.catalog);
        let wanted_channels: Option<BTreeSet<u16>> = self.options.topics.as_ref().map(|t| {
            catalog
                .channels
                .values()
                .filter(|c| t.contains(&c.topic))
                .map(|c| c.id)
                .collect()
        });
        let options = &self.options;
        let mut chunks: Vec<_> = summary
            .chunk_indexes
            .iter()
            .filter(|c| {
                options.start_ns.is_none_or(|s| c.message_end_time >= s)
                    && options.end_ns.is_none_or(|e| c.message_start_time <= e)
                    && wanted_channels.as_ref().is_none_or(|w| {
                        c.message_index_offsets.is_empty()
                            || c.message_index_offsets.keys().any(|id| w.contains(id))
                    })
            })
            .cloned()
            .collect();
        chunks.sort_by_key(|c| Reverse((c.message_start_time, c.chunk_start_offset)));
        self.chunks = chunks;
        let unfiltered =
            options.start_ns.is_none() && options.end_ns.is_none() && options.topics.is_none();
        self.summary_start_ns = summary.start_time_ns();
        self.summary_end_ns = summary.end_time_ns();
        self.topic_counts = summary.stats.as_ref().map(|s| {
            let mut counts = BTreeMap::new();
            for (id, n) in &s.channel_message_counts {
                if let Some(c) = catalog.channels.get(id) {
                    *counts.entry(c.topic.clone()).or_insert(0) += n;
                }
            }
            counts
        });
        self.expected_messages = summary
            .stats
            .as_ref()
            .filter(|_| unfiltered)
            .map(|s| s.message_count);
        self.catalog = catalog;
    }

    pub fn mode(&self) -> ReadMode {
        self.mode
    }

    /// The channels known so far (all of them in indexed mode).
    pub fn channels(&self) -> Vec<Arc<ChannelMeta>> {
        let mut c: Vec<_> = self.catalog.channels.values().cloned().collect();
        c.sort_by_key(|c| c.id);
        c
    }

    /// Messages per topic according to the summary's statistics (indexed files with statistics).
    pub fn topic_counts(&self) -> Option<&BTreeMap<String, u64>> {
        self.topic_counts.as_ref()
    }

    /// The first message's log time according to the summary (indexed files: its statistics, else
    /// its chunk index).
    pub fn start_time_ns(&self) -> Option<u64> {
        self.summary_start_ns
    }

    /// The last message's log time, from the summary (indexed files).
    pub fn end_time_ns(&self) -> Option<u64> {
        self.summary_end_ns
    }

    pub fn problems(&self) -> &ProblemLog {
        &self.problems
    }

    fn push(&mut self, message: RawMessage) {
        if !self
            .options
            .wants(&message.channel.topic, message.log_time_ns)
        {
            return;
        }
        let slot = match self.free.pop() {
            Some(i) => {
                self.pending[i] = Some(message);
                i
            }
            None => {
                self.pending.push(Some(message));
                self.pending.len() - 1
            }
        };
        let t = self.pending[slot].as_ref().map_or(0, |m| m.log_time_ns);
        self.heap.push(Reverse((t, self.sequence, slot)));
        self.sequence += 1;
    }

    /// Loads more messages; false when nothing is left to load.
    fn load(&mut self) -> bool {
        let bytes = self.bytes;
        let mut loaded = Vec::new();
        let mut ctx = Ctx {
            file: &self.name,
            problems: &mut self.problems,
        };
        let read = match self.mode {
            ReadMode::Indexed => {
                let Some(chunk) = self.chunks.pop() else {
                    return false;
                };
                let start = chunk.chunk_start_offset as usize;
                let end = start + chunk.chunk_length as usize;
                let record = &bytes[start..end];
                if record.first() != Some(&mcap::records::op::CHUNK) || record.len() < 9 {
                    ctx.report(
                        ProblemKind::BadRecord,
                        start,
                        "chunk index does not point at a chunk",
                    );
                } else {
                    walk::read_chunk(
                        &record[9..],
                        start,
                        true,
                        &mut self.catalog,
                        Some(&mut loaded),
                        &mut ctx,
                    );
                }
                start..end
            }
            ReadMode::Linear => {
                let Some(offset) = self.next_offset else {
                    return false;
                };
                self.next_offset = match walk::read_record(
                    bytes,
                    offset,
                    &mut self.catalog,
                    Some(&mut loaded),
                    &mut ctx,
                ) {
                    Step::Next(next) => Some(next),
                    Step::End => None,
                };
                // File order within a chunk is not always log-time order.
                loaded.sort_by_key(|m| m.log_time_ns);
                offset..self.next_offset.unwrap_or(bytes.len())
            }
        };
        self.release(read.start, read.end);
        for m in loaded {
            self.push(m);
        }
        true
    }

    /// Hands the pages of `start..end` (already copied out) back to the kernel, with the gap since
    /// the last release (message indexes and pages the kernel mapped around earlier reads).
    fn release(&mut self, start: usize, end: usize) {
        let start = start.min(self.released_until);
        self.released_until = self.released_until.max(end);
        if let Some(map) = self.map
            && end > start
            && end <= map.len()
        {
            // SAFETY: the map is private and read-only: dropped pages are read again from the
            // file if touched, so no data can be lost or changed.
            let _ = unsafe {
                map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start)
            };
        }
    }

    /// The log time before which every message is already loaded.
    fn safe_until(&self) -> Option<u64> {
        match self.mode {
            ReadMode::Indexed => self.chunks.last().map(|c| c.message_start_time),
            // Linear reading yields in file order: one record (chunk) at a time.
            ReadMode::Linear => None,
        }
    }

    fn finish(&mut self) {
        if let Some(expected) = self.expected_messages.take()
            && self.delivered < expected
        {
            self.problems.report(
                ProblemKind::BadRecord,
                Location {
                    file: self.name.clone(),
                    ..Location::default()
                },
                format!(
                    "the summary counts {expected} messages, {} could be read",
                    self.delivered
                ),
            );
        }
    }
}

impl Iterator for Source<'_> {
    type Item = RawMessage;

    fn next(&mut self) -> Option<RawMessage> {
        loop {
            if let Some(Reverse((t, _, slot))) = self.heap.peek().copied() {
                let ready = match self.mode {
                    ReadMode::Indexed => self.safe_until().is_none_or(|s| t <= s),
                    ReadMode::Linear => true,
                };
                if ready {
                    self.heap.pop();
                    let message = self.pending[slot].take()?;
                    self.free.push(slot);
                    self.delivered += 1;
                    let last = self
                        .last_time_per_channel
                        .entry(message.channel.id)
                        .or_insert(0);
                    if message.log_time_ns < *last {
                        self.problems.report(
                            ProblemKind::NonMonotonicTime,
                            Location {
                                file: self.name.clone(),
                                topic: Some(message.channel.topic.clone()),
                                log_time_ns: Some(message.log_time_ns),
                                file_offset: Some(message.file_offset),
                            },
                            format!("log time goes back {} ns", *last - message.log_time_ns),
                        );
                    }
                    *last = (*last).max(message.log_time_ns);
                    return Some(message);
                }
            }
            if !self.load() {
                if self.heap.is_empty() {
                    self.finish();
                    return None;
                }
                // Nothing left to load: drain in order.
                self.chunks.clear();
                if self.mode == ReadMode::Linear {
                    continue;
                }
            }
        }
    }
}
