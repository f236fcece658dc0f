//! The schema registry (one decoder per schema of a file) and the roles channels play.

use std::collections::{BTreeMap, HashMap};
use strum::VariantArray as _;

use crate::codec::{Decoder, MessageKind, Unsupported};
use crate::profile::Role;

use super::ChannelMeta;

/// The schema registry of one file: one decoder per schema (and message encoding), shared by the
/// channels that use it.
#[derive(Default)]
pub struct SchemaRegistry {
    by_schema: HashMap<(u16, String), std::result::Result<Decoder, Unsupported>>,
}

impl SchemaRegistry {
    /// The decoder for a channel (built on first use of its schema).
    pub fn decoder(&mut self, channel: &ChannelMeta) -> &std::result::Result<Decoder, Unsupported> {
        let key = (channel.schema_id, channel.message_encoding.clone());
        self.by_schema.entry(key).or_insert_with(|| {
            if channel.schema_id == 0 || channel.schema_name.is_empty() {
                return Err(Unsupported::UnknownSchema);
            }
            Decoder::for_channel(
                &channel.schema_name,
                &channel.schema_encoding,
                &channel.schema_data,
                &channel.message_encoding,
            )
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
    pub fn of(channel: &ChannelMeta) -> ChannelInfo {
        ChannelInfo {
            id: channel.id,
            topic: channel.topic.clone(),
            kind: MessageKind::from_schema_name(&channel.schema_name),
            schema: channel.schema_name.clone(),
            schema_encoding: channel.schema_encoding.clone(),
            message_encoding: channel.message_encoding.clone(),
        }
    }
}

fn kind_fits(role: Role, kind: MessageKind) -> bool {
    match role {
        Role::Image => matches!(
            kind,
            MessageKind::CompressedImage | MessageKind::CompressedVideo | MessageKind::RawImage
        ),
        Role::GtConfidence => {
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
    for &role in Role::VARIANTS {
        let fits = |c: &&ChannelInfo| c.kind.is_some_and(|k| kind_fits(role, k));
        let chosen = if let Some(topic) = overrides.get(&role) {
            channels.iter().filter(fits).find(|c| &c.topic == topic)
        } else {
            role.default_topics()
                .iter()
                .find_map(|t| channels.iter().filter(fits).find(|c| c.topic == *t))
                .or_else(|| match role {
                    Role::Image | Role::CameraInfo | Role::Annotation => {
                        let taken: Vec<&str> = Role::VARIANTS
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
