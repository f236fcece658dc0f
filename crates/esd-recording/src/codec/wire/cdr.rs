//! ROS 2 CDR (the `cdr` crate, little-endian with the 4-byte encapsulation header) and the
//! length-prefix pre-check that keeps a garbage length from allocating gigabytes.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::codec::{DecodeError, EncodeError};
use crate::messages::Message;

use super::MessageForm;

/// A message kind's ROS 2 form: a serde struct in CDR field order, its length-prefixed fields and
/// its `ros2msg` definition.
pub trait CdrForm: MessageForm + Serialize + DeserializeOwned {
    /// The fields up to the last `string` / `uint8[]` / `string[]` (what follows holds none).
    const LENGTH_PREFIXES: &'static [Field];

    /// The `ros2msg` schema text, with its dependencies as rosbag2 writes them.
    fn definition() -> String;
}

/// A field of a CDR message, as far as finding its length prefixes goes.
#[derive(Debug, Clone, Copy)]
pub enum Field {
    U8,
    U32,
    /// `string` or `uint8[]`: a u32 length, then that many bytes.
    Bytes,
    /// `string[]`: a u32 count, then that many strings.
    Strings,
}

/// The fields of a ROS 2 `std_msgs/Header`: stamp.sec, stamp.nanosec, frame_id.
pub const HEADER: [Field; 3] = [Field::U32, Field::U32, Field::Bytes];

/// Decodes a CDR payload as form `T`.
pub fn decode<T: CdrForm>(data: &[u8]) -> Result<Message, DecodeError> {
    check_lengths(T::LENGTH_PREFIXES, data)?;
    cdr::deserialize::<T>(data)?.into_message()
}

/// Encodes a message as CDR form `T` (little-endian, with the encapsulation header).
pub fn encode<T: CdrForm>(message: &Message) -> Result<Vec<u8>, EncodeError> {
    let form =
        T::from_message(message).ok_or_else(|| EncodeError::kind_mismatch(T::KIND, message))?;
    Ok(cdr::serialize::<_, _, cdr::CdrLe>(&form, cdr::Infinite)?)
}

/// Walks a CDR body (after the encapsulation header) through its length prefixes.
struct Lengths<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl Lengths<'_> {
    /// Skips `size` bytes aligned to `align` (CDR aligns to the start of the body); `None` at the end.
    fn skip(&mut self, align: usize, size: usize) -> Option<usize> {
        let at = self.pos.next_multiple_of(align);
        self.pos = at.checked_add(size).filter(|end| *end <= self.body.len())?;
        Some(at)
    }

    fn u32(&mut self) -> Option<u32> {
        let at = self.skip(4, 4)?;
        let b: [u8; 4] = self.body[at..at + 4].try_into().ok()?;
        Some(if self.little_endian {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// A length and its bytes: false at the end of the body, an error if they do not fit in it.
    fn bytes(&mut self) -> Result<bool, DecodeError> {
        let Some(len) = self.u32() else {
            return Ok(false);
        };
        let left = self.body.len() - self.pos;
        if len as usize > left {
            return Err(DecodeError::LengthPastEnd {
                declared: len,
                // The prefix sits 4 bytes back in the body, after the 4-byte encapsulation header.
                offset: self.pos,
                message_bytes: self.body.len() + 4,
            });
        }
        self.pos += len as usize;
        Ok(true)
    }
}

/// Rejects a message with a `string` or `uint8[]` longer than the message itself: the cdr crate
/// allocates (and zeroes) a buffer of the declared length, up to 4 GiB, before it reads the bytes.
/// Everything else that is wrong is left for cdr to report.
fn check_lengths(fields: &[Field], data: &[u8]) -> Result<(), DecodeError> {
    let little_endian = match data.get(1) {
        Some(0 | 2) => false,
        Some(1 | 3) => true,
        _ => return Ok(()),
    };
    let Some(body) = data.get(4..) else {
        return Ok(());
    };
    let mut walk = Lengths {
        body,
        pos: 0,
        little_endian,
    };
    for field in fields {
        let more = match field {
            Field::U8 => walk.skip(1, 1).is_some(),
            Field::U32 => walk.skip(4, 4).is_some(),
            Field::Bytes => walk.bytes()?,
            Field::Strings => match walk.u32() {
                Some(count) => {
                    let mut more = true;
                    // Each string takes at least 4 bytes: this ends with the body.
                    for _ in 0..count {
                        more = walk.bytes()?;
                        if !more {
                            break;
                        }
                    }
                    more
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::image::RosImage;
    use crate::codec::wire::ros::Ros2Header;
    use crate::messages::{ImageMsg, ImagePayload};

    /// Catches the pre-check missing a length: cdr would zero-allocate the declared 4 GiB.
    #[test]
    fn lengths_longer_than_the_message_are_rejected_before_cdr_allocates() {
        let image = Message::Image(ImageMsg {
            stamp_ns: 1_735_689_600_000_000_000,
            frame_id: "endoscope_optical".into(),
            payload: ImagePayload::Raw {
                width: 4,
                height: 3,
                encoding: "rgb8".into(),
                step: 12,
                data: (0..36).collect(),
            },
        });
        type Form = RosImage<Ros2Header>;
        let mut data = encode::<Form>(&image).unwrap();
        assert_eq!(decode::<Form>(&data).unwrap(), image);
        // The `data` length prefix (36) sits right before the 36 pixel bytes.
        let at = data.len() - 36 - 4;
        assert_eq!(data[at..at + 4], 36u32.to_le_bytes());
        data[at..at + 4].copy_from_slice(&0xffff_0000u32.to_le_bytes());
        let err = decode::<Form>(&data).unwrap_err();
        assert!(
            matches!(
                err,
                DecodeError::LengthPastEnd { declared: 0xffff_0000, offset, message_bytes }
                    if offset == at && message_bytes == data.len()
            ),
            "{err}"
        );
    }
}
