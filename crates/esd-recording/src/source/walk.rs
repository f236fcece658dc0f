//! The MCAP byte walker: top-level records by offset, chunks (also cut-short ones), resynchronisation
//! after damage. Everything it cannot read becomes a problem; everything it can is kept.

use std::borrow::Cow;
use std::collections::HashMap;
use std::sync::Arc;

use mcap::records::{self, ChunkHeader, Record, op};

use super::problems::{Location, ProblemKind, ProblemLog};
use super::{ChannelMeta, RawMessage};

pub const MAGIC: &[u8] = mcap::MAGIC;

/// Schemas and channels seen so far (from the summary or as records are met).
#[derive(Default)]
pub struct Catalog {
    schemas: HashMap<u16, (String, String, Arc<[u8]>)>,
    pub channels: HashMap<u16, Arc<ChannelMeta>>,
}

impl Catalog {
    /// Adds a schema not seen before, and gives it to the channels already declared with it (a
    /// summary may repeat the channels and not their schemas).
    pub fn add_schema(&mut self, header: &records::SchemaHeader, data: &[u8]) {
        if self.schemas.contains_key(&header.id) {
            return;
        }
        let schema = (
            header.name.clone(),
            header.encoding.clone(),
            Arc::<[u8]>::from(data),
        );
        for channel in self.channels.values_mut() {
            if channel.schema_id == header.id {
                let mut c = (**channel).clone();
                (c.schema_name, c.schema_encoding, c.schema_data) = schema.clone();
                *channel = Arc::new(c);
            }
        }
        self.schemas.insert(header.id, schema);
    }

    pub fn add_channel(&mut self, c: &records::Channel) {
        if self.channels.contains_key(&c.id) {
            return;
        }
        let (schema_name, schema_encoding, schema_data) = self
            .schemas
            .get(&c.schema_id)
            .cloned()
            .unwrap_or_else(|| (String::new(), String::new(), Arc::from(&[][..])));
        self.channels.insert(
            c.id,
            Arc::new(ChannelMeta {
                id: c.id,
                topic: c.topic.clone(),
                schema_id: c.schema_id,
                schema_name,
                schema_encoding,
                schema_data,
                message_encoding: c.message_encoding.clone(),
                metadata: c.metadata.clone(),
            }),
        );
    }

    /// Whether every channel's schema is known (schema id 0: a channel without one).
    pub fn schemas_complete(&self) -> bool {
        self.channels
            .values()
            .all(|c| c.schema_id == 0 || self.schemas.contains_key(&c.schema_id))
    }
}

/// What reading one record found.
pub enum Step {
    /// Read on at this offset.
    Next(usize),
    /// The data section ended (data end, footer, or a summary record).
    End,
}

pub(super) fn read_u64(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

fn read_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// A record's fields up to its last string, as far as finding the strings goes.
#[derive(Debug, Clone, Copy)]
enum Field {
    Fixed(usize),
    /// A u32 length, then that many bytes.
    Str,
    /// A u32 byte length, then string pairs.
    StrMap,
    /// A u32 byte length, then entries of this size.
    IntMap(usize),
}

fn string_fields(opcode: u8) -> &'static [Field] {
    use Field::*;
    match opcode {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str],
        op::CHANNEL => &[Fixed(4), Str, Str, StrMap],
        op::CHUNK => &[Fixed(28), Str],
        op::CHUNK_INDEX => &[Fixed(32), IntMap(10), Fixed(8), Str],
        op::ATTACHMENT => &[Fixed(16), Str, Str],
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        _ => &[],
    }
}

/// Checks that every string of a record fits in its body, before `mcap::parse_record`: mcap
/// (through binrw) reserves a string's declared length, up to 4 GiB, before reading it. `Err`
/// holds the first declared length that runs past the end; other damage is left to mcap.
pub fn strings_fit(opcode: u8, body: &[u8]) -> Result<(), u64> {
    let mut pos = 0usize;
    let u32_at = |pos: &mut usize| -> Option<u64> {
        let v = read_u32(body, *pos)?;
        *pos += 4;
        Some(u64::from(v))
    };
    let string = |pos: &mut usize| -> Result<bool, u64> {
        let Some(len) = u32_at(pos) else {
            return Ok(false);
        };
        if len > (body.len() - *pos) as u64 {
            return Err(len);
        }
        *pos += len as usize;
        Ok(true)
    };
    for field in string_fields(opcode) {
        let more = match *field {
            Field::Fixed(n) => {
                pos += n;
                pos <= body.len()
            }
            Field::Str => string(&mut pos)?,
            Field::StrMap => match read_u32(body, pos) {
                Some(byte_len) => {
                    pos += 4;
                    let start = pos;
                    let mut more = true;
                    while more && pos - start < byte_len as usize {
                        more = string(&mut pos)? && string(&mut pos)?;
                    }
                    more
                }
                None => false,
            },
            Field::IntMap(entry) => match read_u32(body, pos) {
                Some(byte_len) => {
                    pos += 4 + (byte_len as usize).div_ceil(entry) * entry;
                    pos <= body.len()
                }
                None => false,
            },
        };
        if !more {
            break;
        }
    }
    Ok(())
}

/// Parses a chunk's header by hand, so that a chunk cut short still yields its leading records.
fn chunk_header(body: &[u8]) -> Option<(ChunkHeader, usize)> {
    let start = read_u64(body, 0)?;
    let end = read_u64(body, 8)?;
    let uncompressed_size = read_u64(body, 16)?;
    let crc = read_u32(body, 24)?;
    let name_len = read_u32(body, 28)? as usize;
    let name = std::str::from_utf8(body.get(32..32usize.checked_add(name_len)?)?).ok()?;
    let compressed_size = read_u64(body, 32 + name_len)?;
    Some((
        ChunkHeader {
            message_start_time: start,
            message_end_time: end,
            uncompressed_size,
            uncompressed_crc: crc,
            compression: name.to_owned(),
            compressed_size,
        },
        40 + name_len,
    ))
}

/// The context a walk reports problems in.
pub struct Ctx<'a> {
    pub file: &'a str,
    pub problems: &'a mut ProblemLog,
}

impl Ctx<'_> {
    pub fn report(&mut self, kind: ProblemKind, offset: usize, detail: impl Into<String>) {
        self.problems.report(
            kind,
            Location {
                file: self.file.to_owned(),
                file_offset: Some(offset as u64),
                ..Location::default()
            },
            detail,
        );
    }
}

/// Where the messages read go: `None` reads only the schemas and channels (the pre-scan of a
/// summary that lacks them).
pub type Out<'a> = Option<&'a mut Vec<RawMessage>>;

fn push_message(
    catalog: &Catalog,
    header: &records::MessageHeader,
    data: Cow<'_, [u8]>,
    offset: usize,
    out: Out<'_>,
    ctx: &mut Ctx<'_>,
) {
    let Some(out) = out else {
        return;
    };
    match catalog.channels.get(&header.channel_id) {
        Some(channel) => out.push(RawMessage {
            channel: channel.clone(),
            log_time_ns: header.log_time,
            data: data.into_owned(),
            file_offset: offset as u64,
        }),
        None => ctx.report(
            ProblemKind::UnknownChannel,
            offset,
            format!("message on undeclared channel {}", header.channel_id),
        ),
    }
}

/// A record inside a chunk longer than this is damage (the profile's largest messages, raw frames,
/// are tens of MB).
const MAX_RECORD_IN_CHUNK: u64 = 256 << 20;

/// The records of one chunk, like `mcap::read::ChunkReader` but with the length of each record
/// bounded by the chunk's sizes and `MAX_RECORD_IN_CHUNK`: mcap reserves a compressed chunk's next
/// record at its declared length before decompressing it, and `ChunkReader` sets no limit, so one
/// damaged length asked for up to 2^64 bytes.
struct ChunkRecords<'a> {
    reader: mcap::sans_io::LinearReader,
    /// Opcode and length of the chunk record, fed to the reader before `body`.
    prefix: [u8; 9],
    /// The chunk's header and (compressed) data.
    body: &'a [u8],
    fed: usize,
    /// False: message records are skipped unparsed.
    messages: bool,
}

impl<'a> ChunkRecords<'a> {
    fn new(header: &ChunkHeader, body: &'a [u8], messages: bool) -> Self {
        let header_len = 40 + header.compression.len() as u64;
        let mut prefix = [op::CHUNK; 9];
        prefix[1..].copy_from_slice(
            &header_len
                .saturating_add(header.compressed_size)
                .to_le_bytes(),
        );
        let limit = header
            .uncompressed_size
            .max(body.len() as u64)
            .min(MAX_RECORD_IN_CHUNK);
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit as usize);
        ChunkRecords {
            reader: mcap::sans_io::LinearReader::new_with_options(options),
            prefix,
            body,
            fed: 0,
            messages,
        }
    }
}

impl Iterator for ChunkRecords<'_> {
    type Item = mcap::McapResult<Record<'static>>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let rest = match self.fed.checked_sub(self.prefix.len()) {
                        None => &self.prefix[self.fed..],
                        Some(at) => &self.body[at..],
                    };
                    let n = need.min(rest.len());
                    self.reader.insert(n).copy_from_slice(&rest[..n]);
                    self.reader.notify_read(n);
                    self.fed += n;
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                    // A chunk holds schemas, channels and messages: anything else is skipped
                    // unparsed (mcap's parser panics on some damaged records, such as an
                    // attachment too short for its CRC).
                    if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE)
                        || (opcode == op::MESSAGE && !self.messages)
                    {
                        continue;
                    }
                    if let Err(len) = strings_fit(opcode, data) {
                        return Some(Err(mcap::McapError::RecordTooLarge { opcode, len }));
                    }
                    return Some(mcap::parse_record(opcode, data).map(Record::into_owned));
                }
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }
}

/// Reads a chunk record's body at `offset` (possibly cut short: `complete` false) into `out`.
pub fn read_chunk(
    body: &[u8],
    offset: usize,
    complete: bool,
    catalog: &mut Catalog,
    mut out: Out<'_>,
    ctx: &mut Ctx<'_>,
) {
    let Some((header, data_start)) = chunk_header(body) else {
        ctx.report(ProblemKind::BadRecord, offset, "unreadable chunk header");
        return;
    };
    let available = &body[data_start.min(body.len())..];
    let data = &available[..available.len().min(header.compressed_size as usize)];
    if complete && (data.len() as u64) < header.compressed_size {
        ctx.report(
            ProblemKind::BadRecord,
            offset,
            "chunk shorter than its header says",
        );
    }
    if !matches!(header.compression.as_str(), "" | "zstd" | "lz4") {
        let e = mcap::McapError::UnsupportedCompression(header.compression.clone());
        ctx.report(ProblemKind::BadRecord, offset, format!("chunk: {e}"));
        return;
    }
    let records = ChunkRecords::new(
        &header,
        &body[..data_start.min(body.len()) + data.len()],
        out.is_some(),
    );
    for record in records {
        match record {
            Ok(Record::Schema { header, data }) => catalog.add_schema(&header, &data),
            Ok(Record::Channel(c)) => catalog.add_channel(&c),
            Ok(Record::Message { header, data }) => {
                push_message(catalog, &header, data, offset, out.as_deref_mut(), ctx)
            }
            Ok(_) => {}
            Err(mcap::McapError::BadChunkCrc { saved, calculated }) => {
                ctx.report(
                    ProblemKind::BadChunkCrc,
                    offset,
                    format!("chunk CRC {saved:#010x}, data gives {calculated:#010x}; its messages were kept"),
                );
                return;
            }
            Err(e) => {
                if complete {
                    ctx.report(ProblemKind::BadRecord, offset, format!("inside chunk: {e}"));
                }
                return;
            }
        }
    }
}

/// Reads the record at `offset` of the data section, appending any messages to `out`.
pub fn read_record(
    bytes: &[u8],
    offset: usize,
    catalog: &mut Catalog,
    out: Out<'_>,
    ctx: &mut Ctx<'_>,
) -> Step {
    let rest = bytes.len() - offset.min(bytes.len());
    if rest == 0 {
        ctx.report(
            ProblemKind::Truncated,
            offset,
            "file ends without a data-end record or footer",
        );
        return Step::End;
    }
    // A trailing magic right after the last record (files without a summary) is a clean end.
    if rest == MAGIC.len() && &bytes[offset..] == MAGIC {
        return Step::End;
    }
    if rest < 9 {
        ctx.report(
            ProblemKind::Truncated,
            offset,
            format!("{rest} bytes of a record header"),
        );
        return Step::End;
    }
    let opcode = bytes[offset];
    let len = read_u64(bytes, offset + 1).unwrap_or(u64::MAX);
    let body_start = offset + 9;
    let fits = len <= (bytes.len() - body_start) as u64;
    if !fits {
        if opcode == op::CHUNK {
            let available = &bytes[body_start..];
            // A wrong length field in front of an intact chunk: its header knows the real length.
            if let Some((h, header_len)) = chunk_header(available)
                && let Some(real) = (header_len as u64).checked_add(h.compressed_size)
                && real <= available.len() as u64
            {
                ctx.report(
                    ProblemKind::BadRecord,
                    offset,
                    format!(
                        "chunk record length {len}, its header gives {real}; read by the header"
                    ),
                );
                read_chunk(&available[..real as usize], offset, true, catalog, out, ctx);
                return Step::Next(body_start + real as usize);
            }
            // Cut short: keep what the chunk's leading part holds.
            read_chunk(available, offset, false, catalog, out, ctx);
            ctx.report(
                ProblemKind::Truncated,
                offset,
                format!("chunk of {len} bytes cut after {} bytes", available.len()),
            );
            return Step::End;
        }
        return resync(
            bytes,
            offset,
            ctx,
            "record length runs past the end of the file",
        );
    }
    let body = &bytes[body_start..body_start + len as usize];
    let next = body_start + len as usize;
    match opcode {
        op::CHUNK => {
            read_chunk(body, offset, true, catalog, out, ctx);
            Step::Next(next)
        }
        op::DATA_END | op::FOOTER => Step::End,
        op::MESSAGE if out.is_none() => Step::Next(next),
        op::SCHEMA | op::CHANNEL | op::MESSAGE | op::HEADER => {
            if let Err(len) = strings_fit(opcode, body) {
                ctx.report(
                    ProblemKind::BadRecord,
                    offset,
                    format!("opcode {opcode:#04x}: a string of {len} bytes runs past its end"),
                );
                return Step::Next(next);
            }
            match mcap::read::parse_record(opcode, body) {
                Ok(Record::Schema { header, data }) => {
                    catalog.add_schema(&header, &data);
                    Step::Next(next)
                }
                Ok(Record::Channel(c)) => {
                    catalog.add_channel(&c);
                    Step::Next(next)
                }
                Ok(Record::Message { header, data }) => {
                    push_message(catalog, &header, data, offset, out, ctx);
                    Step::Next(next)
                }
                Ok(_) => Step::Next(next),
                Err(e) => {
                    ctx.report(
                        ProblemKind::BadRecord,
                        offset,
                        format!("opcode {opcode:#04x}: {e}"),
                    );
                    Step::Next(next)
                }
            }
        }
        op::MESSAGE_INDEX | op::ATTACHMENT | op::METADATA => Step::Next(next),
        // Summary records: the data section is over.
        op::SCHEMA..=op::DATA_END => Step::End,
        // Unknown opcodes are allowed by the spec and skipped; opcode 0 is garbage.
        0 => resync(bytes, offset, ctx, "opcode 0 is not a record"),
        _ => Step::Next(next),
    }
}

/// Reads the schema and channel records of the data section in file order (at the top level and
/// inside chunks, decompressing them; messages are skipped unparsed) until `enough` says the
/// catalog holds what is needed. Problems are not reported: the reading proper meets the same
/// records and reports them.
pub fn read_declarations(bytes: &[u8], catalog: &mut Catalog, enough: impl Fn(&Catalog) -> bool) {
    let mut unreported = ProblemLog::default();
    let mut ctx = Ctx {
        file: "",
        problems: &mut unreported,
    };
    let mut offset = MAGIC.len();
    while !enough(catalog) {
        match read_record(bytes, offset, catalog, None, &mut ctx) {
            Step::Next(next) => offset = next,
            Step::End => break,
        }
    }
}

/// After damage at `offset`: finds the next chunk (or data end) that parses, and reports the gap.
fn resync(bytes: &[u8], offset: usize, ctx: &mut Ctx<'_>, why: &str) -> Step {
    let mut at = offset + 1;
    while at + 9 <= bytes.len() {
        let Some(found) = bytes[at..]
            .iter()
            .position(|&b| b == op::CHUNK || b == op::DATA_END)
        else {
            break;
        };
        at += found;
        let Some(len) = read_u64(bytes, at + 1) else {
            break;
        };
        let body_start = at + 9;
        if len <= (bytes.len().saturating_sub(body_start)) as u64 {
            let body = &bytes[body_start..body_start + len as usize];
            let plausible = match bytes[at] {
                op::CHUNK => chunk_header(body).is_some_and(|(h, start)| {
                    (h.compression.is_empty() || h.compression == "zstd" || h.compression == "lz4")
                        && h.compressed_size.checked_add(start as u64) == Some(len)
                }),
                _ => len == 4,
            };
            if plausible {
                ctx.report(
                    ProblemKind::SkippedBytes,
                    offset,
                    format!(
                        "{why}; skipped {} bytes to the next readable record",
                        at - offset
                    ),
                );
                return Step::Next(at);
            }
        }
        at += 1;
    }
    ctx.report(
        ProblemKind::Truncated,
        offset,
        format!("{why}; nothing readable after it"),
    );
    Step::End
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A record string: u32 length, then the bytes.
    pub(in crate::source) fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend(s.as_bytes());
        b
    }

    #[test]
    fn a_string_longer_than_its_record_is_caught_before_mcap_reserves_it() {
        // Channel: id, schema id, topic, message encoding, metadata {"k": "v"}.
        let mut body = vec![1, 0, 1, 0];
        body.extend(string("/endoscope/image"));
        body.extend(string("cdr"));
        let map = [string("k"), string("v")].concat();
        body.extend((map.len() as u32).to_le_bytes());
        body.extend(map);
        assert_eq!(strings_fit(op::CHANNEL, &body), Ok(()));
        assert!(mcap::parse_record(op::CHANNEL, &body).is_ok());
        body[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(strings_fit(op::CHANNEL, &body), Err(u64::from(u32::MAX)));
        // Cut short, not overlong: left for mcap to report.
        assert_eq!(strings_fit(op::CHANNEL, &body[..6]), Ok(()));
    }
}
