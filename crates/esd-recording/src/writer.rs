//! Writes profile messages into an MCAP file: one channel per topic, chunked and compressed.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use crate::codec::{self, MessageKind};
use crate::error::{Error, Result};
use crate::messages::Message;
use crate::profile::WireEncoding;

/// How the MCAP file is laid out.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    pub encoding: WireEncoding,
    pub compression: Option<mcap::Compression>,
    pub chunk_size_bytes: u64,
}

impl WriterOptions {
    pub fn new(encoding: WireEncoding) -> Self {
        WriterOptions {
            encoding,
            compression: Some(mcap::Compression::Zstd),
            chunk_size_bytes: mcap::WriteOptions::DEFAULT_CHUNK_SIZE,
        }
    }

    pub fn with_compression(mut self, compression: Option<mcap::Compression>) -> Self {
        self.compression = compression;
        self
    }

    pub fn with_chunk_size_bytes(mut self, bytes: u64) -> Self {
        self.chunk_size_bytes = bytes;
        self
    }
}

/// An MCAP writer for the recording profile.
pub struct RecordingWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    encoding: WireEncoding,
    /// (topic, kind) → (channel id, next sequence number).
    channels: BTreeMap<(String, MessageKind), (u16, u32)>,
}

impl<W: Write + Seek> RecordingWriter<W> {
    pub fn new(sink: W, options: &WriterOptions) -> Result<Self> {
        let profile = match options.encoding {
            WireEncoding::Ros2 => "ros2",
            WireEncoding::Ros1 => "ros1",
            WireEncoding::Protobuf | WireEncoding::Json => "",
        };
        let mcap = mcap::WriteOptions::new()
            .compression(options.compression)
            .chunk_size(Some(options.chunk_size_bytes))
            .profile(profile)
            .library(concat!("esd-replay ", env!("CARGO_PKG_VERSION")))
            .create(sink)?;
        Ok(RecordingWriter {
            mcap,
            encoding: options.encoding,
            channels: BTreeMap::new(),
        })
    }

    /// Writes `message` on `topic` at `log_time_ns` (the channel is declared on first use).
    pub fn write(&mut self, topic: &str, log_time_ns: u64, message: &Message) -> Result<()> {
        let kind = MessageKind::of(message);
        let key = (topic.to_owned(), kind);
        let (channel_id, sequence) = match self.channels.get_mut(&key) {
            Some(entry) => {
                entry.1 += 1;
                *entry
            }
            None => {
                let spec = codec::channel_spec(kind, self.encoding).map_err(|source| {
                    Error::EncodeMessage {
                        topic: topic.to_owned(),
                        source,
                    }
                })?;
                let schema_id = self.mcap.add_schema(
                    spec.schema_name,
                    spec.schema_encoding.as_ref(),
                    &spec.schema_data,
                )?;
                let id = self.mcap.add_channel(
                    schema_id,
                    topic,
                    spec.message_encoding.as_ref(),
                    &BTreeMap::new(),
                )?;
                self.channels.insert(key, (id, 1));
                (id, 1)
            }
        };
        let data =
            codec::encode(message, self.encoding).map_err(|source| Error::EncodeMessage {
                topic: topic.to_owned(),
                source,
            })?;
        write_message(&mut self.mcap, channel_id, sequence, log_time_ns, &data)
    }

    /// Writes the summary and index and returns the sink.
    pub fn finish(mut self) -> Result<W> {
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }
}

/// Writes one message on a declared channel, published when it was logged.
pub(crate) fn write_message<W: Write + Seek>(
    mcap: &mut mcap::Writer<W>,
    channel_id: u16,
    sequence: u32,
    log_time_ns: u64,
    data: &[u8],
) -> Result<()> {
    mcap.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        },
        data,
    )?;
    Ok(())
}
