//! JSON (serde_json): times as foxglove writes them, ROS headers as ROS-shaped JSON writes them,
//! base64 bytes, JSON Schema helpers.

use base64::engine::general_purpose::STANDARD as BASE64;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::codec::{DecodeError, EncodeError};
use crate::messages::Message;

use super::ros::RosHeader;
use super::{MessageForm, ns_from_sec_nsec, sec_nsec_from_ns};

/// A message kind's JSON form: a serde struct and its JSON Schema.
pub trait JsonForm: MessageForm + Serialize + DeserializeOwned {
    fn json_schema() -> String;
}

/// Decodes a JSON payload as form `T`.
pub fn decode<T: JsonForm>(data: &[u8]) -> Result<Message, DecodeError> {
    serde_json::from_slice::<T>(data)?.into_message()
}

/// Encodes a message as JSON form `T`.
pub fn encode<T: JsonForm>(message: &Message) -> Result<Vec<u8>, EncodeError> {
    let form =
        T::from_message(message).ok_or_else(|| EncodeError::kind_mismatch(T::KIND, message))?;
    Ok(serde_json::to_vec(&form)?)
}

/// `{sec, nsec}` as foxglove's JSON schemas write time (`nanosec` accepted too, as ROS names it).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Time {
    sec: i64,
    #[serde(alias = "nanosec")]
    nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        let (sec, nsec) = sec_nsec_from_ns(ns);
        Time { sec, nsec }
    }
    pub fn ns(self) -> u64 {
        ns_from_sec_nsec(self.sec, self.nsec)
    }
}

/// `{sec, nanosec}` as ROS names it (`nsec` accepted too), for ROS-shaped JSON.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct RosTime {
    sec: i64,
    #[serde(alias = "nsec")]
    nanosec: u32,
}

/// `std_msgs/Header` in ROS-shaped JSON: `{stamp: {sec, nanosec}, frame_id}` (frame_id optional).
#[derive(Debug, Serialize, Deserialize)]
pub struct RosJsonHeader {
    stamp: RosTime,
    #[serde(default)]
    frame_id: String,
}

impl RosHeader for RosJsonHeader {
    fn new(stamp_ns: u64, frame_id: &str) -> Self {
        let (sec, nanosec) = sec_nsec_from_ns(stamp_ns);
        RosJsonHeader {
            stamp: RosTime { sec, nanosec },
            frame_id: frame_id.to_owned(),
        }
    }
    fn into_parts(self) -> (u64, String) {
        (
            ns_from_sec_nsec(self.stamp.sec, self.stamp.nanosec),
            self.frame_id,
        )
    }
}

/// Bytes as a base64 string (`#[serde(with = "base64_bytes")]`).
pub mod base64_bytes {
    use super::BASE64;
    use base64::Engine as _;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&BASE64.encode(bytes))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        BASE64
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

/// A JSON Schema (draft 2020-12) of an object, pretty-printed.
pub fn object_schema(title: &str, properties: Value, required: &[&str]) -> String {
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required
    });
    serde_json::to_string_pretty(&schema).expect("a json! value serialises")
}

/// The schema of a time with nanoseconds named `nanos_name` (`nsec` foxglove, `nanosec` ROS).
pub fn time_schema(nanos_name: &str) -> Value {
    json!({
        "type": "object",
        "properties": {"sec": {"type": "integer", "minimum": 0}, nanos_name: {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
        "required": ["sec", nanos_name]
    })
}

/// The schema of a number array, of exactly `len` items if given.
pub fn number_array(len: Option<usize>) -> Value {
    match len {
        Some(n) => {
            json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
        }
        None => json!({"type": "array", "items": {"type": "number"}}),
    }
}

/// The schema of base64 bytes.
pub fn bytes_schema() -> Value {
    json!({"type": "string", "contentEncoding": "base64"})
}
