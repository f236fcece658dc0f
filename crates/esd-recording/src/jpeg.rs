//! JPEG frames decoded at a reduced DCT scale (libjpeg-turbo's scaled IDCT, through `mozjpeg`):
//! the models' inputs from a 1300x1024 frame without computing its 1.3 million pixels.
//!
//! libjpeg reports fatal errors by unwinding (`error_exit`, caught here) and damaged data it can
//! decode past as warnings; the first warning is handed back, so a damaged frame is an event
//! rather than silently different pixels.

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
}
