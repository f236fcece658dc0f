//! Wire machinery shared by the message kinds: protobuf reflection, CDR, ROS 1, JSON, ROS
//! definitions.

pub mod cdr;
pub mod json;
pub mod protobuf;
pub mod ros;
pub mod ros1;

use crate::messages::Message;

use super::{DecodeError, MessageKind};

/// A serde struct that is one wire form of a message kind (CDR, ROS 1, JSON).
pub trait MessageForm: Sized {
    const KIND: MessageKind;

    fn into_message(self) -> Result<Message, DecodeError>;

    /// The form of `message`; `None` if it is of another kind.
    fn from_message(message: &Message) -> Option<Self>;
}

/// Splits nanoseconds since the epoch into (seconds, nanoseconds).
pub fn sec_nsec_from_ns(ns: u64) -> (i64, u32) {
    ((ns / 1_000_000_000) as i64, (ns % 1_000_000_000) as u32)
}

/// Joins (seconds, nanoseconds); negative times clamp to 0.
pub fn ns_from_sec_nsec(sec: i64, nsec: u32) -> u64 {
    (sec.max(0) as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(u64::from(nsec))
}
