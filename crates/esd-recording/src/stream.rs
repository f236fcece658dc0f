//! Decoded messages of one or more recordings (split recordings replay as one timeline), merged in
//! log-time order, with per-channel counts and every decoding problem recorded.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::path::Path;
use std::sync::Arc;

use serde::Serialize;

use crate::codec::Unsupported;
use crate::error::Result;
use crate::messages::Message;
use crate::source::problems::{Location, ProblemKind, ProblemLog};
use crate::source::{
    ChannelInfo, ChannelMeta, McapFile, RawMessage, ReadMode, ReadOptions, SchemaRegistry, Source,
};

/// The opened input files of a run.
pub struct Recording {
    pub files: Vec<McapFile>,
}

impl Recording {
    pub fn open<P: AsRef<Path>>(paths: &[P]) -> Result<Recording> {
        let files = paths
            .iter()
            .map(McapFile::open)
            .collect::<Result<Vec<_>>>()?;
        Ok(Recording { files })
    }

    pub fn stream(&self, options: &ReadOptions) -> MessageStream<'_> {
        MessageStream::new(self, options)
    }
}

/// One decoded message.
#[derive(Debug, Clone)]
pub struct DecodedMessage {
    pub file: usize,
    pub channel: Arc<ChannelMeta>,
    pub log_time_ns: u64,
    pub file_offset: u64,
    pub message: Message,
}

/// What one channel held.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelCount {
    pub file: usize,
    #[serde(flatten)]
    pub channel: ChannelInfo,
    pub messages: u64,
    pub decode_errors: u64,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
    /// `ok`, `unknown schema (skipped)`, or why it cannot be decoded.
    pub decoder: String,
}

/// The merged, decoded stream.
pub struct MessageStream<'a> {
    sources: Vec<Source<'a>>,
    registries: Vec<SchemaRegistry>,
    heads: BinaryHeap<Reverse<(u64, usize)>>,
    waiting: Vec<Option<RawMessage>>,
    names: Vec<String>,
    pub counts: BTreeMap<(usize, u16), ChannelCount>,
    problems: ProblemLog,
}

impl<'a> MessageStream<'a> {
    fn new(recording: &'a Recording, options: &ReadOptions) -> MessageStream<'a> {
        let mut sources: Vec<Source<'a>> = recording
            .files
            .iter()
            .map(|f| Source::new(f, options.clone()))
            .collect();
        let mut heads = BinaryHeap::new();
        let mut waiting = Vec::new();
        for (i, s) in sources.iter_mut().enumerate() {
            let first = s.next();
            if let Some(m) = &first {
                heads.push(Reverse((m.log_time_ns, i)));
            }
            waiting.push(first);
        }
        MessageStream {
            registries: (0..sources.len())
                .map(|_| SchemaRegistry::default())
                .collect(),
            names: recording
                .files
                .iter()
                .map(|f| f.path().display().to_string())
                .collect(),
            sources,
            heads,
            waiting,
            counts: BTreeMap::new(),
            problems: ProblemLog::default(),
        }
    }

    pub fn file_name(&self, file: usize) -> &str {
        &self.names[file]
    }

    /// The names of the files read, in order.
    pub fn file_names(&self) -> &[String] {
        &self.names
    }

    pub fn modes(&self) -> Vec<ReadMode> {
        self.sources.iter().map(Source::mode).collect()
    }

    /// Every problem so far: reading (per file) and decoding.
    pub fn problems(&self) -> ProblemLog {
        let mut all = ProblemLog::default();
        for s in &self.sources {
            all.merge(s.problems().clone());
        }
        all.merge(self.problems.clone());
        all
    }

    fn next_raw(&mut self) -> Option<(usize, RawMessage)> {
        let Reverse((_, i)) = self.heads.pop()?;
        let message = self.waiting[i].take()?;
        let next = self.sources[i].next();
        if let Some(m) = &next {
            self.heads.push(Reverse((m.log_time_ns, i)));
        }
        self.waiting[i] = next;
        Some((i, message))
    }
}

impl Iterator for MessageStream<'_> {
    type Item = DecodedMessage;

    fn next(&mut self) -> Option<DecodedMessage> {
        loop {
            let (file, raw) = self.next_raw()?;
            let decoder = self.registries[file].decoder(&raw.channel);
            let count = self
                .counts
                .entry((file, raw.channel.id))
                .or_insert_with(|| ChannelCount {
                    file,
                    channel: ChannelInfo::of(&raw.channel),
                    messages: 0,
                    decode_errors: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                    decoder: match decoder {
                        Ok(_) => "ok".into(),
                        Err(why) => why.to_string(),
                    },
                });
            count.messages += 1;
            count.first_log_time_ns = Some(
                count
                    .first_log_time_ns
                    .map_or(raw.log_time_ns, |t| t.min(raw.log_time_ns)),
            );
            count.last_log_time_ns = Some(
                count
                    .last_log_time_ns
                    .map_or(raw.log_time_ns, |t| t.max(raw.log_time_ns)),
            );
            let location = || Location {
                file: self.names[file].clone(),
                topic: Some(raw.channel.topic.clone()),
                log_time_ns: Some(raw.log_time_ns),
                file_offset: Some(raw.file_offset),
            };
            let decoded = match decoder {
                Ok(d) => d.decode(&raw.data),
                Err(Unsupported::UnknownSchema) => {
                    let detail = format!(
                        "schema {:?} is not part of the profile; skipped",
                        raw.channel.schema_name
                    );
                    self.problems
                        .report(ProblemKind::UnknownSchema, location(), detail);
                    continue;
                }
                Err(Unsupported::Invalid(why)) => {
                    let detail = why.to_string();
                    self.problems
                        .report(ProblemKind::InvalidSchema, location(), detail);
                    continue;
                }
            };
            match decoded {
                Ok(message) => {
                    return Some(DecodedMessage {
                        file,
                        log_time_ns: raw.log_time_ns,
                        file_offset: raw.file_offset,
                        channel: raw.channel,
                        message,
                    });
                }
                Err(e) => {
                    count.decode_errors += 1;
                    let loc = location();
                    self.problems
                        .report(ProblemKind::DecodeFailed, loc, e.to_string());
                }
            }
        }
    }
}
