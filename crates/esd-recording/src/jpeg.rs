//! JPEG frames decoded at a reduced DCT scale (libjpeg-turbo's scaled IDCT, through `mozjpeg`):
//! the models' inputs from a 1300x1024 frame without computing its 1.3 million pixels.
//!
//! libjpeg reports fatal errors by unwinding (`error_exit`, caught here) and damaged data it can
//! decode past as warnings; the first warning is handed back, so a damaged frame is an event
//! rather than silently different pixels.
//!
//! Also a JPEG's quantisation tables and chroma sampling read from its markers ([`JpegLayout`]),
//! the IJG quality they were made at, and a frame encoded again with the same tables and sampling
//! (`jpeg-encoder`): a de-identified clip's frames keep their recorded quality.

use std::cell::RefCell;
use std::os::raw::c_int;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};

use image::RgbImage;
use mozjpeg_sys::{J_COLOR_SPACE, jpeg_common_struct, jpeg_error_mgr, jpeg_std_error};

/// A JPEG decoded at 1/`reduction` of its size (each side rounded up, as libjpeg does).
#[derive(Debug)]
pub struct Reduced {
    pub rgb: RgbImage,
    pub reduction: u32,
    /// libjpeg's first warning (damaged data decoded past), when it gave one.
    pub warning: Option<String>,
}

/// The largest reduction 1/1, 1/2, 1/4 or 1/8 at which a `width` x `height` JPEG still decodes to
/// at least `min_width` x `min_height` (1 when even the full size is smaller).
pub fn reduction_covering(width: u32, height: u32, min_width: u32, min_height: u32) -> u32 {
    [8, 4, 2]
        .into_iter()
        .find(|&r| width.div_ceil(r) >= min_width && height.div_ceil(r) >= min_height)
        .unwrap_or(1)
}

/// Decodes `data` at the largest power-of-two reduction whose pixels still cover `min_width` x
/// `min_height`. `Ok(None)`: a colour space libjpeg does not convert to RGB (CMYK, YCCK), for a
/// full decoder to handle.
pub fn decode_covering(
    data: &[u8],
    min_width: u32,
    min_height: u32,
) -> Result<Option<Reduced>, String> {
    let decoded = catch_unwind(AssertUnwindSafe(|| decode(data, min_width, min_height)));
    let warning = WARNING.with(|w| w.borrow_mut().take());
    match decoded {
        Ok(Ok(Some((rgb, reduction)))) => Ok(Some(Reduced {
            rgb,
            reduction,
            warning,
        })),
        Ok(Ok(None)) => Ok(None),
        Ok(Err(e)) => Err(e.to_string()),
        Err(payload) => match payload.downcast::<String>() {
            Ok(message) => Err(*message),
            // Not libjpeg's error: a real panic, not ours to hide.
            Err(other) => resume_unwind(other),
        },
    }
}

fn decode(
    data: &[u8],
    min_width: u32,
    min_height: u32,
) -> std::io::Result<Option<(RgbImage, u32)>> {
    let mut err: jpeg_error_mgr = unsafe { std::mem::zeroed() };
    unsafe { jpeg_std_error(&mut err) };
    err.error_exit = Some(error_exit);
    err.emit_message = Some(emit_message);
    let mut d = mozjpeg::Decompress::with_err(err).from_mem(data)?;
    if matches!(
        d.color_space(),
        J_COLOR_SPACE::JCS_CMYK | J_COLOR_SPACE::JCS_YCCK
    ) {
        return Ok(None);
    }
    let (w, h) = d.size();
    let reduction = reduction_covering(w as u32, h as u32, min_width, min_height);
    d.scale((8 / reduction) as u8);
    let mut started = d.rgb()?;
    let (ow, oh) = (started.width() as u32, started.height() as u32);
    let pixels: Vec<u8> = started.read_scanlines()?;
    started.finish()?;
    let rgb = RgbImage::from_raw(ow, oh, pixels)
        .ok_or_else(|| std::io::Error::other(format!("libjpeg gave fewer rows than {ow}x{oh}")))?;
    Ok(Some((rgb, reduction)))
}

thread_local! {
    /// The first warning of the decode running on this thread.
    static WARNING: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// libjpeg's text of its last message.
fn message(cinfo: &mut jpeg_common_struct) -> String {
    // JMSG_LENGTH_MAX (mozjpeg-sys types the buffer as 80 bytes; libjpeg writes up to 200).
    let mut buffer = [0u8; 200];
    let err = unsafe { &*cinfo.err };
    let Some(format) = err.format_message else {
        return format!("libjpeg message {}", err.msg_code);
    };
    // The same function with the buffer as the pointer it is in C.
    let format: unsafe extern "C-unwind" fn(&mut jpeg_common_struct, *mut u8) =
        unsafe { std::mem::transmute(format) };
    unsafe { format(cinfo, buffer.as_mut_ptr()) };
    let text = buffer.split(|&c| c == 0).next().unwrap_or_default();
    String::from_utf8_lossy(text).into_owned()
}

extern "C-unwind" fn error_exit(cinfo: &mut jpeg_common_struct) {
    // `resume_unwind`: no panic hook runs (nothing printed); caught in `decode_covering`.
    resume_unwind(Box::new(message(cinfo)));
}

extern "C-unwind" fn emit_message(cinfo: &mut jpeg_common_struct, level: c_int) {
    if level < 0 {
        let text = message(cinfo);
        WARNING.with(|w| {
            w.borrow_mut().get_or_insert(text);
        });
        unsafe { (*cinfo.err).num_warnings += 1 };
    }
}

/// The coefficient order of a DQT segment: the `k`-th value written is the coefficient at
/// `ZIGZAG[k]` of the row-major 8x8 block (ITU T.81 figure A.6).
const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// ITU T.81 Annex K's example tables (row-major), which libjpeg (and `jpeg-encoder`) scale by the
/// quality.
const ANNEX_K: [[u16; 64]; 2] = [
    [
        16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55, 14, 13, 16, 24, 40, 57, 69,
        56, 14, 17, 22, 29, 51, 87, 80, 62, 18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81,
        104, 113, 92, 49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99,
    ],
    [
        17, 18, 24, 47, 99, 99, 99, 99, 18, 21, 26, 66, 99, 99, 99, 99, 24, 26, 56, 99, 99, 99, 99,
        99, 47, 66, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99,
        99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99,
    ],
];

/// One component of a frame (SOF): its id, sampling factors and quantisation table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component {
    pub id: u8,
    pub h: u8,
    pub v: u8,
    pub table: u8,
}

/// What a JPEG was encoded with: its quantisation tables (row-major, by table id) and its
/// components.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JpegLayout {
    pub tables: [Option<[u16; 64]>; 4],
    pub components: Vec<Component>,
}

impl JpegLayout {
    /// Reads the DQT and SOF segments before the first scan.
    pub fn read(data: &[u8]) -> Result<JpegLayout, String> {
        if !data.starts_with(&[0xFF, 0xD8]) {
            return Err("no JPEG start of image".into());
        }
        let mut layout = JpegLayout {
            tables: [None; 4],
            components: Vec::new(),
        };
        let mut i = 2;
        loop {
            while data.get(i) == Some(&0xFF) && data.get(i + 1) == Some(&0xFF) {
                i += 1; // (fill bytes)
            }
            let (Some(0xFF), Some(&marker)) = (data.get(i), data.get(i + 1)) else {
                return Err(format!("no marker at byte {i}"));
            };
            if marker == 0xDA {
                break;
            }
            if marker == 0x01 || (0xD0..=0xD7).contains(&marker) {
                i += 2;
                continue;
            }
            let len = data
                .get(i + 2..i + 4)
                .map(|b| usize::from(u16::from_be_bytes([b[0], b[1]])))
                .filter(|len| *len >= 2)
                .ok_or_else(|| format!("a marker 0x{marker:02X} without its length"))?;
            let segment = data
                .get(i + 4..i + 2 + len)
                .ok_or_else(|| format!("a marker 0x{marker:02X} past the end of the data"))?;
            match marker {
                0xDB => layout.read_dqt(segment)?,
                0xC0..=0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF => {
                    layout.read_sof(segment)?
                }
                _ => {}
            }
            i += 2 + len;
        }
        if layout.components.is_empty() {
            return Err("no frame header (SOF) before the scan".into());
        }
        for c in &layout.components {
            if layout.table(c).is_none() {
                return Err(format!(
                    "component {} uses quantisation table {}, which is not defined",
                    c.id, c.table
                ));
            }
        }
        Ok(layout)
    }

    fn read_dqt(&mut self, mut s: &[u8]) -> Result<(), String> {
        while let Some((&pq_tq, rest)) = s.split_first() {
            let (wide, id) = (pq_tq >> 4 == 1, usize::from(pq_tq & 0x0F));
            let n = if wide { 128 } else { 64 };
            if id > 3 || rest.len() < n {
                return Err("a damaged quantisation table (DQT)".into());
            }
            let mut table = [0u16; 64];
            for (k, at) in ZIGZAG.iter().enumerate() {
                table[*at] = if wide {
                    u16::from_be_bytes([rest[2 * k], rest[2 * k + 1]])
                } else {
                    u16::from(rest[k])
                };
            }
            self.tables[id] = Some(table);
            s = &rest[n..];
        }
        Ok(())
    }

    fn read_sof(&mut self, s: &[u8]) -> Result<(), String> {
        let n = usize::from(*s.get(5).ok_or("a damaged frame header (SOF)")?);
        let comps = s.get(6..6 + 3 * n).ok_or("a damaged frame header (SOF)")?;
        self.components = comps
            .chunks_exact(3)
            .map(|c| Component {
                id: c[0],
                h: c[1] >> 4,
                v: c[1] & 0x0F,
                table: c[2],
            })
            .collect();
        Ok(())
    }

    fn table(&self, c: &Component) -> Option<&[u16; 64]> {
        self.tables.get(usize::from(c.table))?.as_ref()
    }

    /// The IJG quality (1-100) whose scaled Annex K tables are nearest to this JPEG's (the
    /// summed difference over the luma and, in colour, the chroma table) and whether they are
    /// exactly its tables; `None` without a luma table.
    pub fn ijg_quality(&self) -> Option<(u8, bool)> {
        let luma = self.table(self.components.first()?)?;
        let chroma = self.components.get(1).and_then(|c| self.table(c));
        (1..=100u8)
            .map(|q| {
                let scale = if q < 50 {
                    5000 / u32::from(q)
                } else {
                    200 - 2 * u32::from(q)
                };
                let scaled = |base: &[u16; 64], table: &[u16; 64]| -> u32 {
                    base.iter()
                        .zip(table)
                        .map(|(b, t)| {
                            let want = ((u32::from(*b) * scale + 50) / 100).clamp(1, 255);
                            want.abs_diff(u32::from(*t))
                        })
                        .sum()
                };
                let diff = scaled(&ANNEX_K[0], luma) + chroma.map_or(0, |c| scaled(&ANNEX_K[1], c));
                (diff, q)
            })
            .min()
            .map(|(diff, q)| (q, diff == 0))
    }

    /// The chroma subsampling of a three-component JPEG whose chroma components are sampled once
    /// per MCU, as `jpeg-encoder` names it; `None` for any other.
    fn sampling(&self) -> Option<jpeg_encoder::SamplingFactor> {
        use jpeg_encoder::SamplingFactor as F;
        let [y, cb, cr] = self.components.as_slice() else {
            return None;
        };
        if (cb.h, cb.v, cr.h, cr.v) != (1, 1, 1, 1) {
            return None;
        }
        Some(match (y.h, y.v) {
            (1, 1) => F::F_1_1,
            (2, 1) => F::F_2_1,
            (1, 2) => F::F_1_2,
            (2, 2) => F::F_2_2,
            (4, 1) => F::F_4_1,
            (4, 2) => F::F_4_2,
            (1, 4) => F::F_1_4,
            (2, 4) => F::F_2_4,
            _ => return None,
        })
    }

    /// `rgb` encoded as a baseline JPEG with this JPEG's quantisation tables and chroma sampling
    /// (a layout `jpeg-encoder` cannot write — chroma sampled unevenly — is written 4:4:4, which
    /// loses no chroma); one component: greyscale, from `rgb`'s red channel.
    pub fn encode_like(&self, rgb: &RgbImage) -> Result<Vec<u8>, String> {
        use jpeg_encoder::{ColorType, Encoder, QuantizationTableType as Q};
        let luma = self
            .components
            .first()
            .and_then(|c| self.table(c))
            .ok_or("no luma quantisation table")?;
        let chroma = self
            .components
            .get(1)
            .and_then(|c| self.table(c))
            .unwrap_or(luma);
        let (w, h) = rgb.dimensions();
        let side = |n: u32| u16::try_from(n).map_err(|_| format!("{w}x{h} is too large for JPEG"));
        let mut bytes = Vec::with_capacity(rgb.as_raw().len() / 8);
        let mut encoder = Encoder::new(&mut bytes, 100);
        encoder.set_quantization_tables(Q::Custom(Box::new(*luma)), Q::Custom(Box::new(*chroma)));
        let grey: Vec<u8>;
        let (data, colour) = if self.components.len() == 1 {
            grey = rgb.pixels().map(|p| p.0[0]).collect();
            (grey.as_slice(), ColorType::Luma)
        } else {
            encoder.set_sampling_factor(
                self.sampling()
                    .unwrap_or(jpeg_encoder::SamplingFactor::F_1_1),
            );
            (rgb.as_raw().as_slice(), ColorType::Rgb)
        };
        encoder
            .encode(data, side(w)?, side(h)?, colour)
            .map_err(|e| e.to_string())?;
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reduction_is_the_largest_whose_sides_both_cover_the_model() {
        // The bug: a reduction that meets the request in one axis only (1300x1024 at 1/8 is
        // 163x128: wide enough for 128 but not for 224), or one that rounds down.
        assert_eq!(reduction_covering(1300, 1024, 224, 224), 4);
        assert_eq!(reduction_covering(1300, 1024, 128, 128), 8);
        assert_eq!(reduction_covering(650, 512, 224, 224), 2);
        assert_eq!(reduction_covering(1300, 1024, 532, 532), 1);
        assert_eq!(reduction_covering(1800, 896, 224, 224), 4);
        assert_eq!(reduction_covering(1800, 892, 224, 224), 2);
        // libjpeg rounds up: 893 / 4 -> 224.
        assert_eq!(reduction_covering(900, 893, 224, 224), 4);
        assert_eq!(reduction_covering(100, 80, 224, 224), 1);
    }

    /// A 1300x1024 JPEG: red rising with x, green with y, blue constant.
    fn gradient_jpeg() -> Vec<u8> {
        let (w, h) = (1300u32, 1024u32);
        let img = RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([(x * 255 / w) as u8, (y * 255 / h) as u8, 90])
        });
        let mut bytes = std::io::Cursor::new(Vec::new());
        img.write_to(&mut bytes, image::ImageFormat::Jpeg).unwrap();
        bytes.into_inner()
    }

    #[test]
    fn a_reduced_frame_keeps_its_rows_and_channels() {
        // The bug: rows or channels mixed up in libjpeg's output, or the wrong reduction.
        let r = decode_covering(&gradient_jpeg(), 224, 224)
            .unwrap()
            .unwrap();
        assert_eq!((r.reduction, r.rgb.dimensions()), (4, (325, 256)));
        assert_eq!(r.warning, None);
        for (x, y) in [(10, 10), (300, 40), (160, 250), (320, 128)] {
            let px = r.rgb.get_pixel(x, y).0;
            // Each output pixel is about the mean of its 4x4 source block.
            let want = [
                (4.0 * x as f64 + 1.5) * 255.0 / 1300.0,
                (4.0 * y as f64 + 1.5) * 255.0 / 1024.0,
                90.0,
            ];
            for c in 0..3 {
                assert!(
                    (f64::from(px[c]) - want[c]).abs() <= 4.0,
                    "({x}, {y}) channel {c}: {px:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn damaged_data_is_a_warning_or_an_error_never_a_panic() {
        // The bug: libjpeg's error_exit unwinding out of the decoder (a panic in a worker), or
        // damaged data decoded past in silence (the models fed grey rows with no event).
        let jpeg = gradient_jpeg();
        let truncated = decode_covering(&jpeg[..jpeg.len() / 2], 224, 224)
            .unwrap()
            .unwrap();
        let warning = truncated.warning.expect("a warning for the missing half");
        assert!(warning.contains("Premature end"), "{warning}");
        // The next decode on this thread does not inherit the warning.
        assert_eq!(
            decode_covering(&jpeg, 224, 224).unwrap().unwrap().warning,
            None
        );
        let err = decode_covering(&jpeg[..100], 224, 224).unwrap_err();
        assert!(!err.is_empty());
        let err = decode_covering(b"\xFF\xD8\xFFnot a jpeg at all", 224, 224).unwrap_err();
        assert!(!err.is_empty(), "{err}");
    }

    #[test]
    fn a_frame_encoded_like_another_has_its_tables_sampling_and_quality() {
        // The bug: tables read or written in the wrong coefficient order (zigzag vs row-major),
        // the chroma table taken for the luma's, the sampling lost, or a quality estimate off
        // the IJG scaling.
        let img = RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([(x * 4) as u8, (y * 5) as u8, 90])
        });
        for (quality, sampling) in [
            (75u8, jpeg_encoder::SamplingFactor::F_2_2),
            (30, jpeg_encoder::SamplingFactor::F_1_1),
            (93, jpeg_encoder::SamplingFactor::F_2_1),
        ] {
            let mut bytes = Vec::new();
            let mut encoder = jpeg_encoder::Encoder::new(&mut bytes, quality);
            encoder.set_sampling_factor(sampling);
            encoder
                .encode(img.as_raw(), 64, 48, jpeg_encoder::ColorType::Rgb)
                .unwrap();
            let layout = JpegLayout::read(&bytes).unwrap();
            assert_eq!(layout.ijg_quality(), Some((quality, true)), "q{quality}");
            let again = layout.encode_like(&img).unwrap();
            assert_eq!(JpegLayout::read(&again).unwrap(), layout, "q{quality}");
            // the same tables as image's decoder reads them: a valid JPEG
            let decoded = image::load_from_memory(&again).unwrap().into_rgb8();
            assert_eq!(decoded.dimensions(), (64, 48));
        }
        assert!(JpegLayout::read(b"\xFF\xD8\xFF\xDB\x00").is_err());
        assert!(JpegLayout::read(b"not a jpeg").is_err());
    }
}
