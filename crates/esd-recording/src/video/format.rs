//! The `CompressedVideo` formats (`h264`, `h265`, `vp9`, `av1`) and what the replay must know of
//! a sample of each before decoding it: whether decoding can start there (a keyframe) and, for
//! H.264 and H.265, whether its sequence may show pictures out of coding order (B-frames). A
//! few header bits per format, read as the specifications lay them out (H.264/H.265 parameter
//! sets through `h264-reader`'s RBSP bit reader).

use std::collections::BTreeMap;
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

    /// Whether a decoder started afresh at `sample`, given first the parameter sets `seen` in the
    /// stream before it, decodes it and every later sample as one that decoded the stream from
    /// its start does, so that the stream may be cut there into groups decoded apart: a keyframe
    /// that no later picture refers behind, with its parameter sets in it or seen before. An
    /// H.264 IDR with an SPS and a PPS; an H.265 IDR or BLA picture with a VPS, an SPS and a PPS;
    /// an H.265 CRA likewise if no leading picture follows it ([`GroupStart::UnlessLeading`]:
    /// its RASL pictures refer to the pictures before it); a VP9 key frame; an AV1 key frame
    /// with its sequence header.
    pub fn group_start(self, sample: &[u8], seen: &ParameterSets) -> GroupStart {
        let has_sets = || seen.covers(self) || ParameterSets::of(self, sample).covers(self);
        match self {
            VideoFormat::H264 if h264::inspect(sample).keyframe && has_sets() => GroupStart::Here,
            VideoFormat::H265 => {
                let irap = h265_nals(sample)
                    .map(h265_type)
                    .find(|t| (16..=21).contains(t));
                match irap {
                    Some(H265_CRA) if has_sets() => GroupStart::UnlessLeading,
                    Some(_) if has_sets() => GroupStart::Here,
                    _ => GroupStart::No,
                }
            }
            VideoFormat::Vp9 | VideoFormat::Av1 if self.is_keyframe(sample) => GroupStart::Here,
            _ => GroupStart::No,
        }
    }

    /// Whether `sample`, the one after a CRA, shows that no leading picture follows the CRA:
    /// its picture is a trailing or an IRAP picture (leading pictures come right after their
    /// IRAP picture in coding order, H.265 7.4.3.1). An H.265 notion; the other formats have
    /// none (true).
    pub fn no_leading_picture_at(self, sample: &[u8]) -> bool {
        match self {
            VideoFormat::H265 => h265_nals(sample)
                .map(h265_type)
                .find(|t| *t <= 21)
                .is_none_or(|t| t <= 5 || t >= 16),
            _ => true,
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
/// A clean random access picture: an IRAP picture whose RASL pictures refer behind it.
const H265_CRA: u8 = 21;

/// Whether a stream may be cut into groups at a sample ([`VideoFormat::group_start`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroupStart {
    No,
    Here,
    /// Here if the next sample holds no leading picture ([`VideoFormat::no_leading_picture_at`]).
    UnlessLeading,
}

/// The parameter sets a stream carried so far, the latest of each kind and id (H.264 SPS and
/// PPS, H.265 VPS, SPS and PPS): what a decoder started afresh at a keyframe that lacks them
/// is given first, as the stream's decoder holds them there.
#[derive(Debug, Clone, Default)]
pub struct ParameterSets {
    /// (NAL unit type, parameter set id) -> the NAL unit without its start code; in NAL type
    /// order, which is the order a decoder needs them in (VPS, SPS, PPS).
    latest: BTreeMap<(u8, u32), Vec<u8>>,
}

impl ParameterSets {
    /// The parameter sets of one sample.
    pub fn of(format: VideoFormat, sample: &[u8]) -> ParameterSets {
        let mut sets = ParameterSets::default();
        sets.remember(format, sample);
        sets
    }

    /// Keeps the parameter sets `sample` holds, each replacing the one of its kind and id.
    pub fn remember(&mut self, format: VideoFormat, sample: &[u8]) {
        for nal in h264::nal_units(sample) {
            if let Some(key) = parameter_set_key(format, nal) {
                // the zero byte of the next start code, if left on (a set ends with its stop bit)
                let end = nal.iter().rposition(|b| *b != 0).map_or(0, |i| i + 1);
                self.latest.insert(key, nal[..end].to_vec());
            }
        }
    }

    /// Whether a set of each kind the format needs is there.
    pub fn covers(&self, format: VideoFormat) -> bool {
        let needed: &[u8] = match format {
            VideoFormat::H264 => &[h264::SPS, h264::PPS],
            VideoFormat::H265 => &[H265_VPS, H265_SPS, H265_PPS],
            VideoFormat::Vp9 | VideoFormat::Av1 => &[],
        };
        needed
            .iter()
            .all(|t| self.latest.keys().any(|(kind, _)| kind == t))
    }

    /// Every set, with Annex B start codes.
    pub fn annex_b(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for nal in self.latest.values() {
            out.extend_from_slice(&[0, 0, 0, 1]);
            out.extend_from_slice(nal);
        }
        out
    }
}

/// The kind and id of a parameter set NAL unit; `None` for any other unit. An id that does
/// not parse counts as one id of its kind (`u32::MAX`).
fn parameter_set_key(format: VideoFormat, nal: &[u8]) -> Option<(u8, u32)> {
    let (kind, header_bytes) = match format {
        VideoFormat::H264 => (nal[0] & 0x1f, 1),
        VideoFormat::H265 if nal.len() >= 2 => (h265_type(nal), 2),
        _ => return None,
    };
    let bytes = NonZeroUsize::new(header_bytes).expect("1 or 2");
    let mut r = BitReader::new(ByteReader::skipping_bytes(nal, bytes));
    let id = match (format, kind) {
        // profile_idc, constraint flags, level_idc, then seq_parameter_set_id (7.3.2.1.1)
        (VideoFormat::H264, h264::SPS) => {
            r.skip(24, "profile_level").and_then(|()| r.read_ue("id"))
        }
        (VideoFormat::H264, h264::PPS) | (VideoFormat::H265, H265_PPS) => r.read_ue("pps_id"),
        (VideoFormat::H265, H265_VPS) => r.read(4, "vps_video_parameter_set_id"),
        (VideoFormat::H265, H265_SPS) => {
            h265_sps_skip_to_id(&mut r).and_then(|_| r.read_ue("sps_seq_parameter_set_id"))
        }
        _ => return None,
    };
    Some((kind, id.unwrap_or(u32::MAX)))
}

fn h265_nals(sample: &[u8]) -> impl Iterator<Item = &[u8]> {
    h264::nal_units(sample).filter(|nal| nal.len() >= 2)
}

fn h265_type(nal: &[u8]) -> u8 {
    (nal[0] >> 1) & 0x3f
}

/// Reads an H.265 SPS up to `sps_seq_parameter_set_id` (H.265 7.3.2.2: the VPS id, the
/// sub-layers, `profile_tier_level`); gives `sps_max_sub_layers_minus1`.
fn h265_sps_skip_to_id<R: BitRead>(r: &mut R) -> Result<u32, h264_reader::rbsp::BitReaderError> {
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
    Ok(max_sub_layers_minus1)
}

/// Whether an H.265 SPS lets pictures be shown out of coding order: `sps_max_num_reorder_pics`
/// of its highest sub-layer above 0 (H.265 7.3.2.2); an SPS that does not parse counts as
/// reordering.
fn h265_sps_reorders(nal: &[u8]) -> bool {
    let two = NonZeroUsize::new(2).expect("2 is not 0");
    let mut r = BitReader::new(ByteReader::skipping_bytes(nal, two));
    let mut parse = || -> Result<bool, h264_reader::rbsp::BitReaderError> {
        let max_sub_layers_minus1 = h265_sps_skip_to_id(&mut r)?;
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
    /// start from as the stream's decoder would: an H.265 CRA followed by leading pictures
    /// (they refer to the pictures before it), a keyframe whose parameter sets the stream never
    /// gave; and a keyframe missed as a place to cut because its parameter sets came earlier.
    #[test]
    fn groups_start_at_closed_keyframes_with_their_parameter_sets_seen() {
        let none = ParameterSets::default();
        let h265 = |types: &[u8]| -> Vec<u8> {
            types
                .iter()
                .flat_map(|t| [0, 0, 0, 1, t << 1, 1, 0xAA])
                .collect()
        };
        let h265_sets = ParameterSets::of(VideoFormat::H265, &h265(&[32, 33, 34]));
        let start =
            |sample: &[u8], seen: &ParameterSets| VideoFormat::H265.group_start(sample, seen);
        assert_eq!(start(&h265(&[32, 33, 34, 19]), &none), GroupStart::Here);
        assert_eq!(
            start(&h265(&[19]), &none),
            GroupStart::No,
            "no parameter sets"
        );
        assert_eq!(
            start(&h265(&[19]), &h265_sets),
            GroupStart::Here,
            "sets seen"
        );
        assert_eq!(
            start(&h265(&[1]), &h265_sets),
            GroupStart::No,
            "a trailing picture"
        );
        assert!(VideoFormat::H265.is_keyframe(&h265(&[32, 33, 34, 21])));
        assert_eq!(
            start(&h265(&[32, 33, 34, 21]), &none),
            GroupStart::UnlessLeading,
            "a CRA"
        );
        let no_leading = |types: &[u8]| VideoFormat::H265.no_leading_picture_at(&h265(types));
        assert!(no_leading(&[1]) && no_leading(&[0]) && no_leading(&[21]) && no_leading(&[39, 1]));
        assert!(!no_leading(&[8]) && !no_leading(&[9]), "RASL");
        assert!(
            !no_leading(&[6]) && !no_leading(&[7]),
            "RADL (a RASL may follow)"
        );

        let idr = [0, 0, 0, 1, 0x65, 0x88];
        let sets = [0, 0, 0, 1, 0x67, 0x42, 0, 0, 0x88, 0, 0, 0, 1, 0x68, 0xCE];
        let with_sets = [&sets[..], &idr].concat();
        let h264_sets = ParameterSets::of(VideoFormat::H264, &sets);
        assert!(h264_sets.covers(VideoFormat::H264) && !h264_sets.covers(VideoFormat::H265));
        assert_eq!(h264_sets.annex_b(), sets, "SPS then PPS, start codes kept");
        let start =
            |sample: &[u8], seen: &ParameterSets| VideoFormat::H264.group_start(sample, seen);
        assert_eq!(start(&with_sets, &none), GroupStart::Here);
        assert!(VideoFormat::H264.is_keyframe(&idr));
        assert_eq!(start(&idr, &none), GroupStart::No, "no SPS and PPS");
        assert_eq!(
            start(&idr, &h264_sets),
            GroupStart::Here,
            "SPS and PPS seen"
        );
    }

    /// Catches parameter sets of another id overwritten (a decoder given the stream's sets
    /// would lack one) or a set resent with new contents kept twice.
    #[test]
    fn parameter_sets_are_kept_by_kind_and_id() {
        // H.264 SPS: profile 66, constraints 0, level 30 (0x1E), id ue(v) `1` = 0 / `010` = 1
        let sps = |id_bits: u8, tail: u8| vec![0, 0, 0, 1, 0x67, 66, 0, 0x1E, id_bits, tail];
        let mut sets = ParameterSets::default();
        sets.remember(VideoFormat::H264, &sps(0b1000_0000, 1));
        sets.remember(VideoFormat::H264, &sps(0b0100_0000, 2));
        sets.remember(VideoFormat::H264, &sps(0b1000_0000, 3));
        assert_eq!(
            sets.annex_b(),
            [sps(0b1000_0000, 3), sps(0b0100_0000, 2)].concat(),
            "id 0 replaced, id 1 kept"
        );
        assert!(!sets.covers(VideoFormat::H264), "no PPS yet");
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
