//! The summary section as the file declares it (schemas, channels, chunk indexes, statistics: each
//! optional), and the schemas and channels it lacks, found in the data section before reading.

use std::collections::BTreeSet;

use mcap::records::{ChunkIndex, Record, Statistics, op};

use super::walk::{self, Catalog, MAGIC, read_u64, strings_fit};

/// Footer record (opcode, length, 20-byte body) and end magic.
const FOOTER_AND_MAGIC: usize = 9 + 20 + MAGIC.len();

/// What a file's summary section holds.
#[derive(Default)]
pub struct Summary {
    /// The schemas and channels it repeats (completed from the data section by `complete`).
    pub catalog: Catalog,
    pub chunk_indexes: Vec<ChunkIndex>,
    pub stats: Option<Statistics>,
}

impl Summary {
    /// Reads the summary section (from the footer's summary start to the footer): `None` when the
    /// footer says there is none, `Err` when the footer or a summary record is unreadable.
    ///
    /// Records are parsed one by one rather than by `mcap::Summary::read`, which refuses a valid
    /// summary that repeats channels but not their schemas (`repeat_schemas=False` in the
    /// official writers). Each record's strings are checked first (mcap reserves a string's
    /// declared length before reading it), and a record of a kind a summary never holds is
    /// refused unparsed (mcap's parser panics on some damaged ones, such as an attachment too
    /// short for its CRC).
    pub fn read(bytes: &[u8]) -> Result<Option<Summary>, String> {
        let Some(footer_at) = bytes.len().checked_sub(FOOTER_AND_MAGIC) else {
            return Err(format!("{} bytes: too short for a footer", bytes.len()));
        };
        if footer_at < MAGIC.len() || !bytes.ends_with(MAGIC) {
            return Err("no end magic (the file is cut short or was not closed)".into());
        }
        if bytes[footer_at] != op::FOOTER {
            return Err(format!("no footer record at offset {footer_at}"));
        }
        let summary_start = read_u64(bytes, footer_at + 9).unwrap_or(0);
        if summary_start == 0 {
            return Ok(None);
        }
        let mut at = usize::try_from(summary_start)
            .ok()
            .filter(|s| (MAGIC.len()..=footer_at).contains(s))
            .ok_or_else(|| format!("summary start {summary_start} is outside the file"))?;
        let mut summary = Summary::default();
        while at < footer_at {
            let (opcode, len) = (bytes[at], read_u64(bytes, at + 1));
            let Some(body) = len
                .and_then(|len| usize::try_from(len).ok())
                .and_then(|len| bytes.get(at + 9..(at + 9).checked_add(len)?))
                .filter(|body| at + 9 + body.len() <= footer_at)
            else {
                return Err(format!(
                    "summary record at offset {at} runs past the footer"
                ));
            };
            // As mcap's summary reader does: a footer ends the section.
            if opcode == op::FOOTER {
                break;
            }
            if matches!(
                opcode,
                op::HEADER
                    | op::MESSAGE
                    | op::CHUNK
                    | op::MESSAGE_INDEX
                    | op::ATTACHMENT
                    | op::METADATA
                    | op::DATA_END
            ) {
                return Err(format!(
                    "record {opcode:#04x} at offset {at} does not belong in the summary section"
                ));
            }
            if let Err(len) = strings_fit(opcode, body) {
                return Err(format!(
                    "record {opcode:#04x} at offset {at}: a string of {len} bytes runs past its end"
                ));
            }
            // Attachment and metadata indexes and summary offsets are not used.
            if matches!(
                opcode,
                op::SCHEMA | op::CHANNEL | op::CHUNK_INDEX | op::STATISTICS
            ) {
                let record = mcap::parse_record(opcode, body)
                    .map_err(|e| format!("record {opcode:#04x} at offset {at}: {e}"))?;
                match record {
                    Record::Schema { header, data } if header.id != 0 => {
                        summary.catalog.add_schema(&header, &data)
                    }
                    Record::Schema { .. } => {
                        return Err(format!("schema at offset {at} has the reserved id 0"));
                    }
                    Record::Channel(c) => summary.catalog.add_channel(&c),
                    Record::ChunkIndex(c) => summary.chunk_indexes.push(c),
                    Record::Statistics(s) => summary.stats = Some(s),
                    _ => {}
                }
            }
            at += 9 + body.len();
        }
        Ok(Some(summary))
    }

    /// The channels that hold messages, as far as the summary tells: those its statistics count,
    /// and those of the chunks' message indexes. `None` when it cannot tell (no per-channel
    /// counts, and a chunk without message indexes).
    fn channels_with_messages(&self) -> Option<BTreeSet<u16>> {
        let counted = self
            .stats
            .as_ref()
            // An empty map means "not available" unless the file holds no message.
            .filter(|s| !s.channel_message_counts.is_empty() || s.message_count == 0)
            .map(|s| s.channel_message_counts.keys().copied());
        let indexed = self
            .chunk_indexes
            .iter()
            .all(|c| !c.message_index_offsets.is_empty())
            .then(|| {
                self.chunk_indexes
                    .iter()
                    .flat_map(|c| c.message_index_offsets.keys().copied())
            });
        match (counted, indexed) {
            (None, None) => None,
            (counted, indexed) => Some(
                counted
                    .into_iter()
                    .flatten()
                    .chain(indexed.into_iter().flatten())
                    .collect(),
            ),
        }
    }

    /// Completes the catalog from the data section's schema and channel records when the summary
    /// lacks some: a channel that holds messages (per the statistics or the message indexes) or
    /// the schema of a channel it repeats — or every channel, when it repeats none and cannot
    /// tell which hold messages. The data section is read in file order (decompressing chunks),
    /// stopping as soon as nothing is missing, or at its end when that cannot be told.
    pub fn complete(&mut self, bytes: &[u8]) {
        let needed = self.channels_with_messages();
        let to_the_end = needed.is_none() && self.catalog.channels.is_empty();
        let enough = |catalog: &Catalog| {
            !to_the_end
                && catalog.schemas_complete()
                && needed
                    .iter()
                    .flatten()
                    .all(|id| catalog.channels.contains_key(id))
        };
        walk::read_declarations(bytes, &mut self.catalog, enough);
    }

    /// The first message's log time: from the statistics, else the earliest chunk's start.
    pub fn start_time_ns(&self) -> Option<u64> {
        self.stats
            .as_ref()
            .map(|s| s.message_start_time)
            .or_else(|| {
                self.chunk_indexes
                    .iter()
                    .map(|c| c.message_start_time)
                    .min()
            })
    }

    /// The last message's log time: from the statistics, else the latest chunk's end.
    pub fn end_time_ns(&self) -> Option<u64> {
        self.stats
            .as_ref()
            .map(|s| s.message_end_time)
            .or_else(|| self.chunk_indexes.iter().map(|c| c.message_end_time).max())
    }

    /// Whether every chunk the index points at lies inside the file.
    pub fn chunks_inside(&self, file_len: usize) -> bool {
        self.chunk_indexes
            .iter()
            .all(|c| c.chunk_start_offset.saturating_add(c.chunk_length) <= file_len as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::walk::tests::string;

    /// A file of `records` (opcode, body) as its summary section, after the magic.
    fn file_with_summary(records: &[(u8, Vec<u8>)]) -> Vec<u8> {
        let mut file = MAGIC.to_vec();
        for (opcode, body) in records {
            file.push(*opcode);
            file.extend((body.len() as u64).to_le_bytes());
            file.extend(body);
        }
        file.push(op::FOOTER);
        file.extend(20u64.to_le_bytes());
        file.extend((MAGIC.len() as u64).to_le_bytes()); // summary start
        file.extend([0; 12]);
        file.extend(MAGIC);
        file
    }

    #[test]
    fn a_summary_with_an_attachment_is_refused_before_mcap_parses_it() {
        // An attachment with no room for its CRC (mcap's parse_record slices past it).
        let mut body = vec![0; 16];
        body.extend(string("a"));
        body.extend(string("b"));
        body.extend(0u64.to_le_bytes());
        let err = Summary::read(&file_with_summary(&[(op::ATTACHMENT, body)]))
            .err()
            .unwrap();
        assert!(
            err.contains("does not belong in the summary section"),
            "{err}"
        );
    }

    /// Bug caught: `mcap::Summary::read` refuses a summary repeating a channel but not its
    /// schema (valid, `repeat_schemas=False`), so the file was read linearly with a problem.
    #[test]
    fn a_summary_repeating_a_channel_without_its_schema_reads() {
        // Channel 1 on schema 7, no schema record.
        let mut channel = vec![1, 0, 7, 0];
        channel.extend(string("/endoscope/image/compressed"));
        channel.extend(string("protobuf"));
        channel.extend(0u32.to_le_bytes());
        let file = file_with_summary(&[(op::CHANNEL, channel)]);
        assert!(mcap::Summary::read(&file).is_err(), "mcap refuses it");
        let summary = Summary::read(&file).unwrap().unwrap();
        let c = &summary.catalog.channels[&1];
        assert_eq!(
            (c.topic.as_str(), c.schema_id),
            ("/endoscope/image/compressed", 7)
        );
        assert!(!summary.catalog.schemas_complete());
    }
}
