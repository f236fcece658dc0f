//! The `CompressedVideo` formats (`h264`, `h265`, `vp9`, `av1`) and what the replay must know of
//! a sample of each before decoding it: whether decoding can start there (a keyframe) and, for
//! H.264 and H.265, whether its sequence may show pictures out of coding order (B-frames). A
//! few header bits per format, read as the specifications lay them out (H.264/H.265 parameter
//! sets through `h264-reader`'s RBSP bit reader).

use std::num::NonZeroUsize;

use h264_reader::rbsp::{BitRead, BitReader, ByteReader};

use super::h264;

/// A video format `foxglove.CompressedVideo` (and the ROS message of the same name) names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, strum::IntoStaticStr, strum::VariantArray)]
#[strum(serialize_all = "lowercase")]
pub enum VideoFormat {
    H264,
    H265,
    Vp9,
    Av1,
}

impl VideoFormat {
    /// The format a `CompressedVideo.format` string names (case-insensitive; `hevc` is H.265).
    pub fn parse(format: &str) -> Option<VideoFormat> {
        match format.to_ascii_lowercase().as_str() {
            "h264" | "avc" => Some(VideoFormat::H264),
            "h265" | "hevc" => Some(VideoFormat::H265),
            "vp9" => Some(VideoFormat::Vp9),
            "av1" => Some(VideoFormat::Av1),
            _ => None,
        }
    }

    /// Its `CompressedVideo.format` name.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// Whether decoding can start at `sample`: an H.264 IDR picture, an H.265 IRAP picture, a VP9
    /// key frame, an AV1 key frame with its sequence header.
    pub fn is_keyframe(self, sample: &[u8]) -> bool {
        match self {
            VideoFormat::H264 => h264::inspect(sample).keyframe,
            VideoFormat::H265 => h265_nals(sample).any(|nal| (16..=23).contains(&h265_type(nal))),
            VideoFormat::Vp9 => vp9_keyframe(sample),
            VideoFormat::Av1 => av1_keyframe(sample),
        }
    }

    /// Whether a decoder started afresh at `sample` decodes it and every later sample as one that
    /// decoded the stream from its start does, so that the stream may be cut there into groups
    /// decoded apart: a keyframe that carries its parameter sets and that no later picture
    /// refers behind. An H.264 IDR with its SPS and PPS; an H.265 IDR or BLA picture with its
    /// VPS, SPS and PPS (not a CRA: its leading pictures refer to the pictures before it); a VP9
    /// key frame; an AV1 key frame with its sequence header.
    pub fn starts_group(self, sample: &[u8]) -> bool {
        match self {
            VideoFormat::H264 => {
                let info = h264::inspect(sample);
                info.keyframe && info.parameter_sets
            }
            VideoFormat::H265 => {
                let types: Vec<u8> = h265_nals(sample).map(h265_type).collect();
                types.iter().any(|t| (16..=20).contains(t))
                    && [H265_VPS, H265_SPS, H265_PPS]
                        .iter()
                        .all(|p| types.contains(p))
            }
            VideoFormat::Vp9 | VideoFormat::Av1 => self.is_keyframe(sample),
        }
    }

    /// Whether the sequence whose parameter sets `sample` holds may show pictures in another
    /// order than it codes them; `None` when the sample holds none (VP9 and AV1 never do:
    /// their hidden frames are shown in coding order).
    pub fn reordering(self, sample: &[u8]) -> Option<bool> {
        match self {
            VideoFormat::H264 => {
                let info = h264::inspect(sample);
                info.parameter_sets.then_some(info.reordering)
            }
            VideoFormat::H265 => h265_nals(sample)
                .filter(|nal| h265_type(nal) == H265_SPS)
                .map(h265_sps_reorders)
                .reduce(|a, b| a || b),
            VideoFormat::Vp9 | VideoFormat::Av1 => Some(false),
        }
    }
}

/// H.265 NAL unit types of the video, sequence and picture parameter sets (ITU-T H.265 Table 7-1).
const H265_VPS: u8 = 32;
const H265_SPS: u8 = 33;
const H265_PPS: u8 = 34;

fn h265_nals(sample: &[u8]) -> impl Iterator<Item = &[u8]> {
    h264::nal_units(sample).filter(|nal| nal.len() >= 2)
}

fn h265_type(nal: &[u8]) -> u8 {
    (nal[0] >> 1) & 0x3f
}

/// Whether an H.265 SPS lets pictures be shown out of coding order: `sps_max_num_reorder_pics`
/// of its highest sub-layer above 0 (H.265 7.3.2.2); an SPS that does not parse counts as
/// reordering.
fn h265_sps_reorders(nal: &[u8]) -> bool {
    let two = NonZeroUsize::new(2).expect("2 is not 0");
    let mut r = BitReader::new(ByteReader::skipping_bytes(nal, two));
    let mut parse = || -> Result<bool, h264_reader::rbsp::BitReaderError> {
        r.skip(4, "sps_video_parameter_set_id")?;
        let max_sub_layers_minus1: u32 = r.read(3, "sps_max_sub_layers_minus1")?;
        r.skip(1, "sps_temporal_id_nesting_flag")?;
        // profile_tier_level(1, sps_max_sub_layers_minus1): the general part is 96 bits.
        r.skip(96, "general_profile_tier_level")?;
        let mut present = Vec::new();
        for _ in 0..max_sub_layers_minus1 {
            let profile = r.read_bool("sub_layer_profile_present_flag")?;
            let level = r.read_bool("sub_layer_level_present_flag")?;
            present.push((profile, level));
        }
        if max_sub_layers_minus1 > 0 {
            r.skip(2 * (8 - max_sub_layers_minus1), "reserved_zero_2bits")?;
        }
        for (profile, level) in present {
            if profile {
                r.skip(88, "sub_layer_profile")?;
            }
            if level {
                r.skip(8, "sub_layer_level_idc")?;
            }
        }
        r.read_ue("sps_seq_parameter_set_id")?;
        if r.read_ue("chroma_format_idc")? == 3 {
            r.skip(1, "separate_colour_plane_flag")?;
        }
        r.read_ue("pic_width_in_luma_samples")?;
        r.read_ue("pic_height_in_luma_samples")?;
        if r.read_bool("conformance_window_flag")? {
            for _ in 0..4 {
                r.read_ue("conf_win_offset")?;
            }
        }
        r.read_ue("bit_depth_luma_minus8")?;
        r.read_ue("bit_depth_chroma_minus8")?;
        r.read_ue("log2_max_pic_order_cnt_lsb_minus4")?;
        let all = r.read_bool("sps_sub_layer_ordering_info_present_flag")?;
        let mut reorder = 0;
        for _ in (if all { 0 } else { max_sub_layers_minus1 })..=max_sub_layers_minus1 {
            r.read_ue("sps_max_dec_pic_buffering_minus1")?;
            reorder = r.read_ue("sps_max_num_reorder_pics")?;
            r.read_ue("sps_max_latency_increase_plus1")?;
        }
        Ok(reorder > 0)
    };
    parse().unwrap_or(true)
}

/// A VP9 frame's uncompressed header (VP9 bitstream 6.2): `frame_marker`, the profile bits,
/// `show_existing_frame`, then `frame_type` 0 for a key frame. A superframe starts with its
/// first frame.
fn vp9_keyframe(sample: &[u8]) -> bool {
    let Some(&b) = sample.first() else {
        return false;
    };
    let bit = |i: u32| (b >> (7 - i)) & 1;
    if b >> 6 != 2 {
        return false;
    }
    let profile = bit(2) | (bit(3) << 1);
    let next = if profile == 3 { 5 } else { 4 };
    bit(next) == 0 && bit(next + 1) == 0
}

/// AV1 OBU types (AV1 6.2.2).
const OBU_SEQUENCE_HEADER: u8 = 1;
const OBU_FRAME_HEADER: u8 = 3;
const OBU_FRAME: u8 = 6;

/// The OBUs of an AV1 temporal unit in the low-overhead format: (type, payload).
fn av1_obus(mut data: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    std::iter::from_fn(move || {
        let header = *data.first()?;
        let kind = (header >> 3) & 0xf;
        let mut at = 1 + usize::from(header & 0x4 != 0);
        let size = if header & 0x2 != 0 {
            let mut value = 0usize;
            for i in 0..8 {
                let byte = *data.get(at)?;
                at += 1;
                value |= usize::from(byte & 0x7f) << (7 * i);
                if byte & 0x80 == 0 {
                    break;
                }
            }
            value
        } else {
            data.len().checked_sub(at)?
        };
        let payload = data.get(at..at.checked_add(size)?)?;
        data = &data[at + size..];
        Some((kind, payload))
    })
}

/// An AV1 temporal unit that holds a sequence header and a key frame's header
/// (`show_existing_frame` 0, `frame_type` KEY_FRAME; AV1 5.9.2), or a reduced still picture.
fn av1_keyframe(sample: &[u8]) -> bool {
    let mut reduced = None;
    for (kind, payload) in av1_obus(sample) {
        match kind {
            OBU_SEQUENCE_HEADER => {
                // seq_profile (3), still_picture (1), reduced_still_picture_header (1)
                reduced = payload.first().map(|b| b & 0x08 != 0);
            }
            OBU_FRAME_HEADER | OBU_FRAME => {
                let Some(reduced) = reduced else {
                    return false;
                };
                return reduced || payload.first().is_some_and(|b| b >> 5 == 0);
            }
            _ => {}
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a place to cut the stream into groups decoded apart that a fresh decoder cannot
    /// start from as the stream's decoder would: an H.265 CRA (its leading pictures refer to the
    /// pictures before it), a keyframe without its parameter sets (given once at the start).
    #[test]
    fn groups_start_at_closed_keyframes_with_their_parameter_sets_only() {
        let h265 = |types: &[u8]| -> Vec<u8> {
            types
                .iter()
                .flat_map(|t| [0, 0, 0, 1, t << 1, 1, 0xAA])
                .collect()
        };
        assert!(VideoFormat::H265.starts_group(&h265(&[32, 33, 34, 19])));
        assert!(VideoFormat::H265.is_keyframe(&h265(&[32, 33, 34, 21])));
        assert!(
            !VideoFormat::H265.starts_group(&h265(&[32, 33, 34, 21])),
            "a CRA"
        );
        assert!(
            !VideoFormat::H265.starts_group(&h265(&[19])),
            "no parameter sets"
        );
        let idr = [0, 0, 0, 1, 0x65, 0x88];
        let with_sets = [&[0, 0, 0, 1, 0x67, 0x42, 0, 0, 0, 1, 0x68, 0xCE][..], &idr].concat();
        assert!(VideoFormat::H264.starts_group(&with_sets));
        assert!(VideoFormat::H264.is_keyframe(&idr));
        assert!(!VideoFormat::H264.starts_group(&idr), "no SPS and PPS");
    }

    /// Catches a VP9 inter frame or a shown-existing frame taken for a key frame.
    #[test]
    fn vp9_key_frames_are_told_from_inter_frames() {
        // frame_marker 10, profile 0 (00), show_existing 0, frame_type 0
        assert!(vp9_keyframe(&[0b1000_0000]));
        // frame_type 1: an inter frame
        assert!(!vp9_keyframe(&[0b1000_0100]));
        // show_existing_frame 1
        assert!(!vp9_keyframe(&[0b1000_1000]));
        // profile 3 (11) has a reserved bit before show_existing_frame
        assert!(vp9_keyframe(&[0b1011_0000]));
        assert!(!vp9_keyframe(&[0b1011_0010]));
    }

    /// Catches an AV1 key frame missed behind a temporal delimiter, or an inter frame taken
    /// for one.
    #[test]
    fn av1_key_frames_need_a_sequence_header_and_key_frame_type() {
        // temporal delimiter (type 2, size 0), sequence header (type 1, size 1), frame (type 6)
        let key = [0x12, 0x00, 0x0a, 0x01, 0x00, 0x32, 0x01, 0b0001_0000];
        assert!(av1_keyframe(&key));
        let inter = [0x12, 0x00, 0x0a, 0x01, 0x00, 0x32, 0x01, 0b0011_0000];
        assert!(!av1_keyframe(&inter));
        let no_sequence_header = [0x12, 0x00, 0x32, 0x01, 0b0001_0000];
        assert!(!av1_keyframe(&no_sequence_header));
    }
}
