//! Opening MCAP files: memory-mapped bytes, the summary, message iteration, the schema registry.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::recording::codec::{Decoder, MessageKind, Unsupported};
use crate::recording::profile::Role;

/// A memory-mapped MCAP file.
pub struct McapFile {
    path: PathBuf,
    map: memmap2::Mmap,
}

impl McapFile {
    pub fn open(path: impl AsRef<Path>) -> Result<McapFile> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
        // SAFETY: the map is read-only; a file truncated under us by another process is outside
        // what the tool guards against (as for every reader of memory-mapped recordings).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(&path, e))?;
        Ok(McapFile { path, map })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// The summary section, if the file has a readable one.
    pub fn summary(&self) -> Result<Option<mcap::Summary>> {
        Ok(mcap::Summary::read(&self.map)?)
    }

    /// Every message in file order.
    pub fn messages(&self) -> Result<mcap::MessageStream<'_>> {
        Ok(mcap::MessageStream::new(&self.map)?)
    }
}

/// The schema registry of one file: one decoder per schema, shared by its channels.
#[derive(Default)]
pub struct SchemaRegistry {
    by_schema: HashMap<u16, std::result::Result<Decoder, Unsupported>>,
}

impl SchemaRegistry {
    /// The decoder for a channel (built on first use of its schema).
    pub fn decoder(
        &mut self,
        channel: &mcap::Channel<'_>,
    ) -> &std::result::Result<Decoder, Unsupported> {
        let schema_id = channel.schema.as_ref().map_or(0, |s| s.id);
        self.by_schema
            .entry(schema_id)
            .or_insert_with(|| match &channel.schema {
                Some(s) => {
                    Decoder::for_channel(&s.name, &s.encoding, &s.data, &channel.message_encoding)
                }
                None => Err(Unsupported::UnknownSchema),
            })
    }
}

/// A channel as the replay sees it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    /// The message kind its schema decodes to, if it is part of the profile.
    pub kind: Option<MessageKind>,
}

impl ChannelInfo {
    pub fn of(channel: &mcap::Channel<'_>) -> ChannelInfo {
        let (schema, schema_encoding) = channel
            .schema
            .as_ref()
            .map_or((String::new(), String::new()), |s| {
                (s.name.clone(), s.encoding.clone())
            });
        ChannelInfo {
            id: channel.id,
            topic: channel.topic.clone(),
            kind: MessageKind::from_schema_name(&schema),
            schema,
            schema_encoding,
            message_encoding: channel.message_encoding.clone(),
        }
    }
}

fn kind_fits(role: Role, kind: MessageKind) -> bool {
    match role {
        Role::Image | Role::GtConfidence => {
            matches!(kind, MessageKind::CompressedImage | MessageKind::RawImage)
        }
        Role::JointsLeft | Role::JointsRight => kind == MessageKind::JointState,
        Role::TipLeft | Role::TipRight => kind == MessageKind::TipPose,
        Role::CameraInfo => kind == MessageKind::CameraModel,
        Role::Annotation => kind == MessageKind::Annotation,
    }
}

/// Which topic plays each role: an override, else a default topic, else (for roles with one
/// obvious candidate) the only channel of a fitting schema.
pub fn resolve_roles(
    channels: &[ChannelInfo],
    overrides: &BTreeMap<Role, String>,
) -> BTreeMap<Role, String> {
    let mut roles = BTreeMap::new();
    for role in Role::ALL {
        let fits = |c: &&ChannelInfo| c.kind.is_some_and(|k| kind_fits(role, k));
        let chosen = if let Some(topic) = overrides.get(&role) {
            channels.iter().filter(fits).find(|c| &c.topic == topic)
        } else {
            role.default_topics()
                .iter()
                .find_map(|t| channels.iter().filter(fits).find(|c| c.topic == *t))
                .or_else(|| match role {
                    Role::Image | Role::CameraInfo | Role::Annotation => {
                        let taken: Vec<&str> = Role::ALL
                            .iter()
                            .filter(|r| **r != role)
                            .flat_map(|r| r.default_topics().iter().copied())
                            .collect();
                        let mut candidates = channels
                            .iter()
                            .filter(fits)
                            .filter(|c| !taken.contains(&c.topic.as_str()));
                        let first = candidates.next();
                        first.filter(|_| candidates.next().is_none())
                    }
                    _ => None,
                })
        };
        if let Some(c) = chosen {
            roles.insert(role, c.topic.clone());
        }
    }
    roles
}
