//! What the decoder needs to know of an H.264 Annex B sample before decoding it: its NAL units,
//! whether it is a keyframe (an IDR picture), its parameter sets, whether it holds B slices, and
//! whether its sequence may show pictures in another order than it codes them, and whether it
//! codes fields (interlaced video).

use h264_reader::nal::sps::{FrameMbsFlags, SeqParameterSet};
use h264_reader::rbsp::{BitRead, BitReader, ByteReader};

/// NAL unit types (ITU-T H.264 Table 7-1).
const NON_IDR_SLICE: u8 = 1;
const IDR_SLICE: u8 = 5;
pub const SPS: u8 = 7;
pub const PPS: u8 = 8;

/// The NAL units of an Annex B sample, each without its start code.
pub fn nal_units(sample: &[u8]) -> impl Iterator<Item = &[u8]> {
    openh264::nal_units(sample).filter_map(|unit| {
        let zeros = unit.iter().take_while(|b| **b == 0).count();
        (zeros >= 2 && unit.get(zeros) == Some(&1))
            .then(|| &unit[zeros + 1..])
            .filter(|nal| !nal.is_empty())
    })
}

fn nal_type(nal: &[u8]) -> u8 {
    nal[0] & 0x1f
}

/// What a sample holds, as far as keyframes and decodability go.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SampleInfo {
    /// An IDR picture: decoding can start here.
    pub keyframe: bool,
    /// Holds an SPS and a PPS.
    pub parameter_sets: bool,
    /// Holds a B slice (`slice_type` 1 or 6).
    pub b_slices: bool,
    /// Holds any slice (a picture).
    pub slices: bool,
    /// Holds an SPS that lets pictures be shown in another order than coded: not Baseline and
    /// not `max_num_reorder_frames` 0 (an SPS that does not say counts as reordering).
    pub reordering: bool,
    /// Holds an SPS of interlaced video: `frame_mbs_only_flag` 0 (field pictures, or MBAFF
    /// frames of field macroblock pairs), which openh264 does not decode.
    pub interlaced: bool,
}

/// Baseline (and Constrained Baseline): no B slices, pictures shown as coded.
const PROFILE_BASELINE: u8 = 66;

/// Whether the SPS NAL `nal` lets pictures be shown in another order than coded, and whether
/// it codes fields; an SPS that does not parse counts as reordering, not as interlaced.
fn sps_reorders_interlaced(nal: &[u8]) -> (bool, bool) {
    let Ok(sps) = SeqParameterSet::from_bits(BitReader::new(ByteReader::skipping_h264_header(nal)))
    else {
        return (true, false);
    };
    let declared = sps
        .vui_parameters
        .as_ref()
        .and_then(|v| v.bitstream_restrictions.as_ref())
        .map(|b| b.max_num_reorder_frames);
    (
        u8::from(sps.profile_idc) != PROFILE_BASELINE && declared != Some(0),
        !matches!(sps.frame_mbs_flags, FrameMbsFlags::Frames),
    )
}

/// The slice type of a slice NAL: `first_mb_in_slice` then `slice_type`, both ue(v).
fn slice_type(nal: &[u8]) -> Option<u32> {
    let mut bits = BitReader::new(ByteReader::skipping_h264_header(nal));
    bits.read_ue("first_mb_in_slice").ok()?;
    bits.read_ue("slice_type").ok()
}

pub fn inspect(sample: &[u8]) -> SampleInfo {
    let mut info = SampleInfo::default();
    let (mut sps, mut pps) = (false, false);
    for nal in nal_units(sample) {
        match nal_type(nal) {
            IDR_SLICE => {
                info.keyframe = true;
                info.slices = true;
            }
            NON_IDR_SLICE => {
                info.slices = true;
                if slice_type(nal).is_some_and(|t| t % 5 == 1) {
                    info.b_slices = true;
                }
            }
            SPS => {
                sps = true;
                let (reordering, interlaced) = sps_reorders_interlaced(nal);
                info.reordering |= reordering;
                info.interlaced |= interlaced;
            }
            PPS => pps = true,
            _ => {}
        }
    }
    info.parameter_sets = sps && pps;
    info
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches start codes left on the units, or a 3-byte start code missed.
    #[test]
    fn units_split_on_both_start_code_lengths() {
        let sample = [
            0, 0, 0, 1, 0x67, 1, 2, 0, 0, 1, 0x68, 3, 0, 0, 1, 0x65, 0x88,
        ];
        let units: Vec<&[u8]> = nal_units(&sample).collect();
        assert_eq!(
            units,
            vec![&[0x67, 1, 2][..], &[0x68, 3][..], &[0x65, 0x88][..]]
        );
        let info = inspect(&sample);
        assert!(info.keyframe && info.parameter_sets && !info.b_slices);
    }

    /// Catches a B slice taken for a P slice: slice_type is the second ue(v) of the header
    /// (first_mb 0 = `1`, slice_type 1 = `010`; slice_type 0 = `1`).
    #[test]
    fn b_slices_are_told_from_p_slices() {
        let b = [0, 0, 1, 0x01, 0b1010_0000];
        let p = [0, 0, 1, 0x01, 0b1100_0000];
        assert!(inspect(&b).b_slices);
        assert!(!inspect(&p).b_slices);
        assert!(!inspect(&p).keyframe && inspect(&p).slices);
    }
}
