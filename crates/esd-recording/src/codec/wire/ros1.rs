//! ROS 1 serialisation as serde (de)serializers: little-endian, no alignment, a u32 length before
//! each `string`, `uint8[]` and variable-length array, fixed arrays without one; `time` is two
//! u32s. A declared length longer than what is left of the message is an error before anything of
//! that length is allocated. No maintained crate does this, hence this module.

use serde::de::{self, DeserializeOwned, DeserializeSeed, SeqAccess, Visitor};
use serde::ser::{self, Impossible};
use serde::{Deserialize, Serialize};

use crate::codec::{DecodeError, EncodeError};
use crate::messages::Message;

use super::MessageForm;
use super::ros::RosHeader;
use super::{ns_from_sec_nsec, sec_nsec_from_ns};

/// A message kind's ROS 1 form: a serde struct in field order and its `ros1msg` definition.
pub trait Ros1Form: MessageForm + Serialize + DeserializeOwned {
    /// The `ros1msg` schema text with its dependencies, as rosbag stores a connection's
    /// `message_definition` (and `mcap convert` the schema data).
    fn definition() -> String;
}

/// Decodes a ROS 1 payload as form `T`.
pub fn decode<T: Ros1Form>(data: &[u8]) -> Result<Message, DecodeError> {
    from_bytes::<T>(data)?.into_message()
}

/// Encodes a message as ROS 1 form `T`.
pub fn encode<T: Ros1Form>(message: &Message) -> Result<Vec<u8>, EncodeError> {
    let form =
        T::from_message(message).ok_or_else(|| EncodeError::kind_mismatch(T::KIND, message))?;
    Ok(to_bytes(&form)?)
}

/// ROS 1 `time`: seconds and nanoseconds, both unsigned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Ros1Time {
    secs: u32,
    nsecs: u32,
}

/// ROS 1 `std_msgs/Header`: seq, stamp, frame_id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ros1Header {
    seq: u32,
    stamp: Ros1Time,
    frame_id: String,
}

impl RosHeader for Ros1Header {
    fn new(stamp_ns: u64, frame_id: &str) -> Self {
        let (secs, nsecs) = sec_nsec_from_ns(stamp_ns);
        Ros1Header {
            seq: 0,
            stamp: Ros1Time {
                secs: u32::try_from(secs).unwrap_or(u32::MAX),
                nsecs,
            },
            frame_id: frame_id.to_owned(),
        }
    }
    fn into_parts(self) -> (u64, String) {
        let stamp_ns = ns_from_sec_nsec(i64::from(self.stamp.secs), self.stamp.nsecs);
        (stamp_ns, self.frame_id)
    }
}

/// Why bytes are not a ROS 1 message of the expected type, or a value has no ROS 1 form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("{needed} bytes needed at offset {offset} of a {message_bytes}-byte message")]
    UnexpectedEnd {
        needed: usize,
        offset: usize,
        message_bytes: usize,
    },
    #[error(
        "a length of {declared} at offset {offset} runs past the end of the {message_bytes}-byte message"
    )]
    LengthPastEnd {
        declared: u32,
        offset: usize,
        message_bytes: usize,
    },
    #[error("invalid UTF-8 in the string at offset {offset}")]
    InvalidUtf8 { offset: usize },
    #[error("{count} bytes left after the message")]
    TrailingBytes { count: usize },
    #[error("a length of {0} does not fit in a u32")]
    TooLong(usize),
    #[error("ROS 1 has no {0}")]
    Unsupported(&'static str),
    #[error("{0}")]
    Custom(String),
}

impl de::Error for Error {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Error::Custom(msg.to_string())
    }
}

impl ser::Error for Error {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Error::Custom(msg.to_string())
    }
}

impl From<Error> for DecodeError {
    fn from(e: Error) -> Self {
        match e {
            Error::LengthPastEnd {
                declared,
                offset,
                message_bytes,
            } => DecodeError::LengthPastEnd {
                declared,
                offset,
                message_bytes,
            },
            other => DecodeError::Ros1(other),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Deserializer

/// Reads a whole message as `T`: every byte must be used.
pub fn from_bytes<T: DeserializeOwned>(data: &[u8]) -> Result<T, Error> {
    let mut d = Deserializer { data, pos: 0 };
    let value = T::deserialize(&mut d)?;
    match data.len() - d.pos {
        0 => Ok(value),
        count => Err(Error::TrailingBytes { count }),
    }
}

struct Deserializer<'de> {
    data: &'de [u8],
    pos: usize,
}

impl<'de> Deserializer<'de> {
    fn take(&mut self, n: usize) -> Result<&'de [u8], Error> {
        let left = self.data.len() - self.pos;
        if n > left {
            return Err(Error::UnexpectedEnd {
                needed: n,
                offset: self.pos,
                message_bytes: self.data.len(),
            });
        }
        let bytes = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], Error> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    /// A u32 length prefix, checked against what is left (every byte or element takes a byte at
    /// least).
    fn length(&mut self) -> Result<usize, Error> {
        let offset = self.pos;
        let declared = u32::from_le_bytes(self.array()?);
        if declared as usize > self.data.len() - self.pos {
            return Err(Error::LengthPastEnd {
                declared,
                offset,
                message_bytes: self.data.len(),
            });
        }
        Ok(declared as usize)
    }

    fn bytes(&mut self) -> Result<&'de [u8], Error> {
        let len = self.length()?;
        self.take(len)
    }

    fn str(&mut self) -> Result<&'de str, Error> {
        let offset = self.pos;
        std::str::from_utf8(self.bytes()?).map_err(|_| Error::InvalidUtf8 { offset })
    }
}

macro_rules! number {
    ($method:ident, $visit:ident, $ty:ty) => {
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
            visitor.$visit(<$ty>::from_le_bytes(self.array()?))
        }
    };
}

macro_rules! unsupported {
    ($($method:ident: $what:literal),* $(,)?) => {
        $(fn $method<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, Error> {
            Err(Error::Unsupported($what))
        })*
    };
}

impl<'de> de::Deserializer<'de> for &mut Deserializer<'de> {
    type Error = Error;

    number!(deserialize_i8, visit_i8, i8);
    number!(deserialize_i16, visit_i16, i16);
    number!(deserialize_i32, visit_i32, i32);
    number!(deserialize_i64, visit_i64, i64);
    number!(deserialize_u8, visit_u8, u8);
    number!(deserialize_u16, visit_u16, u16);
    number!(deserialize_u32, visit_u32, u32);
    number!(deserialize_u64, visit_u64, u64);
    number!(deserialize_f32, visit_f32, f32);
    number!(deserialize_f64, visit_f64, f64);

    unsupported!(
        deserialize_any: "self-describing values",
        deserialize_char: "char",
        deserialize_option: "optional fields",
        deserialize_map: "maps",
        deserialize_identifier: "field names",
        deserialize_ignored_any: "ignored fields",
    );

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_bool(self.array::<1>()?[0] != 0)
    }

    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_borrowed_str(self.str()?)
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.deserialize_str(visitor)
    }

    fn deserialize_bytes<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_borrowed_bytes(self.bytes()?)
    }

    fn deserialize_byte_buf<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.deserialize_bytes(visitor)
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_unit()
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_unit()
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_newtype_struct(self)
    }

    /// A variable-length array: its u32 count first. Every element takes at least one byte, so a
    /// count above the bytes left is an error before any element is read.
    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        let left = self.length()?;
        visitor.visit_seq(Elements { de: self, left })
    }

    /// A fixed-size array (`float64[9]`): no count on the wire.
    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_seq(Elements {
            de: self,
            left: len,
        })
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_tuple(len, visitor)
    }

    /// A message: its fields in order.
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_tuple(fields.len(), visitor)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, Error> {
        Err(Error::Unsupported("enums"))
    }

    fn is_human_readable(&self) -> bool {
        false
    }
}

struct Elements<'a, 'de> {
    de: &'a mut Deserializer<'de>,
    left: usize,
}

impl<'de> SeqAccess<'de> for Elements<'_, 'de> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.de).map(Some)
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.left)
    }
}

// ---------------------------------------------------------------------------------------------
// Serializer

/// Writes `value` as a ROS 1 message.
pub fn to_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>, Error> {
    let mut s = Serializer { out: Vec::new() };
    value.serialize(&mut s)?;
    Ok(s.out)
}

struct Serializer {
    out: Vec<u8>,
}

impl Serializer {
    fn length(&mut self, len: usize) -> Result<(), Error> {
        let len = u32::try_from(len).map_err(|_| Error::TooLong(len))?;
        self.out.extend_from_slice(&len.to_le_bytes());
        Ok(())
    }
}

macro_rules! put_number {
    ($($method:ident: $ty:ty),* $(,)?) => {
        $(fn $method(self, v: $ty) -> Result<(), Error> {
            self.out.extend_from_slice(&v.to_le_bytes());
            Ok(())
        })*
    };
}

impl ser::Serializer for &mut Serializer {
    type Ok = ();
    type Error = Error;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeStruct = Self;
    type SerializeTupleVariant = Impossible<(), Error>;
    type SerializeMap = Impossible<(), Error>;
    type SerializeStructVariant = Impossible<(), Error>;

    put_number!(
        serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64,
        serialize_f32: f32, serialize_f64: f64,
    );

    fn serialize_bool(self, v: bool) -> Result<(), Error> {
        self.out.push(u8::from(v));
        Ok(())
    }

    fn serialize_char(self, _v: char) -> Result<(), Error> {
        Err(Error::Unsupported("char"))
    }

    fn serialize_str(self, v: &str) -> Result<(), Error> {
        self.serialize_bytes(v.as_bytes())
    }

    fn serialize_bytes(self, v: &[u8]) -> Result<(), Error> {
        self.length(v.len())?;
        self.out.extend_from_slice(v);
        Ok(())
    }

    fn serialize_none(self) -> Result<(), Error> {
        Err(Error::Unsupported("optional fields"))
    }

    fn serialize_some<T: ?Sized + Serialize>(self, _value: &T) -> Result<(), Error> {
        Err(Error::Unsupported("optional fields"))
    }

    fn serialize_unit(self) -> Result<(), Error> {
        Ok(())
    }

    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), Error> {
        Ok(())
    }

    fn serialize_unit_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
    ) -> Result<(), Error> {
        Err(Error::Unsupported("enums"))
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        value: &T,
    ) -> Result<(), Error> {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _value: &T,
    ) -> Result<(), Error> {
        Err(Error::Unsupported("enums"))
    }

    fn serialize_seq(self, len: Option<usize>) -> Result<Self, Error> {
        self.length(len.ok_or(Error::Unsupported("arrays of unknown length"))?)?;
        Ok(self)
    }

    fn serialize_tuple(self, _len: usize) -> Result<Self, Error> {
        Ok(self)
    }

    fn serialize_tuple_struct(self, _name: &'static str, _len: usize) -> Result<Self, Error> {
        Ok(self)
    }

    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(Error::Unsupported("enums"))
    }

    fn serialize_map(self, _len: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(Error::Unsupported("maps"))
    }

    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Self, Error> {
        Ok(self)
    }

    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(Error::Unsupported("enums"))
    }

    fn is_human_readable(&self) -> bool {
        false
    }
}

impl ser::SerializeSeq for &mut Serializer {
    type Ok = ();
    type Error = Error;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), Error> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeTuple for &mut Serializer {
    type Ok = ();
    type Error = Error;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), Error> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeTupleStruct for &mut Serializer {
    type Ok = ();
    type Error = Error;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), Error> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeStruct for &mut Serializer {
    type Ok = ();
    type Error = Error;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        _key: &'static str,
        value: &T,
    ) -> Result<(), Error> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Sample {
        header: Ros1Header,
        flag: bool,
        small: i16,
        names: Vec<String>,
        values: Vec<f64>,
        fixed: [f32; 2],
        #[serde(with = "serde_bytes")]
        data: Vec<u8>,
    }

    fn sample() -> Sample {
        Sample {
            header: Ros1Header {
                seq: 7,
                stamp: Ros1Time { secs: 1, nsecs: 2 },
                frame_id: "ab".into(),
            },
            flag: true,
            small: -2,
            names: vec!["x".into(), "".into()],
            values: vec![0.5],
            fixed: [1.0, -1.0],
            data: vec![9, 8, 7],
        }
    }

    /// The layout of the ROS 1 wiki's serialisation page, written out by hand: catches alignment,
    /// big-endian numbers, a count before fixed arrays or a missing one before variable ones.
    fn sample_bytes() -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(7u32.to_le_bytes()); // header.seq
        b.extend(1u32.to_le_bytes()); // header.stamp.secs
        b.extend(2u32.to_le_bytes()); // header.stamp.nsecs
        b.extend(2u32.to_le_bytes()); // header.frame_id
        b.extend(b"ab");
        b.push(1); // flag: no padding after it
        b.extend((-2i16).to_le_bytes());
        b.extend(2u32.to_le_bytes()); // names
        b.extend(1u32.to_le_bytes());
        b.extend(b"x");
        b.extend(0u32.to_le_bytes());
        b.extend(1u32.to_le_bytes()); // values
        b.extend(0.5f64.to_le_bytes());
        b.extend(1.0f32.to_le_bytes()); // fixed: no count
        b.extend((-1.0f32).to_le_bytes());
        b.extend(3u32.to_le_bytes()); // data
        b.extend([9, 8, 7]);
        b
    }

    #[test]
    fn the_wire_layout_is_ros1s() {
        assert_eq!(to_bytes(&sample()).unwrap(), sample_bytes());
        assert_eq!(from_bytes::<Sample>(&sample_bytes()).unwrap(), sample());
    }

    /// Catches the length guard going: a declared length of ~4 GiB would be allocated (or
    /// looped over) before the bytes run out.
    #[test]
    fn a_length_past_the_end_is_an_error_before_any_allocation() {
        let bytes = sample_bytes();
        // frame_id's length (at 12), the names count (at 21), the data length (at the end - 7).
        for at in [12, 21, bytes.len() - 7] {
            let mut bad = bytes.clone();
            bad[at..at + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
            assert_eq!(
                from_bytes::<Sample>(&bad).unwrap_err(),
                Error::LengthPastEnd {
                    declared: 0xffff_fff0,
                    offset: at,
                    message_bytes: bad.len()
                },
                "prefix at {at}"
            );
        }
    }

    /// Catches a panic (an out-of-bounds slice) on a message cut anywhere, and trailing bytes
    /// accepted silently (a message of another layout read as this one).
    #[test]
    fn a_message_cut_short_or_too_long_is_an_error() {
        let bytes = sample_bytes();
        for len in 0..bytes.len() {
            assert!(from_bytes::<Sample>(&bytes[..len]).is_err(), "cut at {len}");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert_eq!(
            from_bytes::<Sample>(&long).unwrap_err(),
            Error::TrailingBytes { count: 1 }
        );
    }

    #[test]
    fn invalid_utf8_in_a_string_is_an_error() {
        let mut bytes = sample_bytes();
        bytes[16] = 0xff; // frame_id "ab" -> "\xffb"
        assert_eq!(
            from_bytes::<Sample>(&bytes).unwrap_err(),
            Error::InvalidUtf8 { offset: 12 }
        );
    }
}
