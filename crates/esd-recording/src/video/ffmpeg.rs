//! Every `CompressedVideo` format through FFmpeg's libavcodec (feature `ffmpeg`; bound at build
//! time to the system's FFmpeg, docs/design.md#video-decoders): one single-threaded decoder per
//! stream, its pictures converted to RGB by libswscale. FFmpeg shows pictures in presentation
//! order itself; each picture's `pts` (the sample's presentation time, given with its packet)
//! names its sample. Decoding starts at a keyframe; a sample FFmpeg refuses, or whose picture it
//! had to conceal, costs the frames up to the next keyframe (the decoder is drained, then flushed).

use std::collections::VecDeque;
use std::sync::Once;

use ff::ffi;
use ffmpeg_next as ff;
use image::RgbImage;

use super::{Outcome, VideoError, VideoFormat, Waiting, lose_all};

/// libavcodec's decoder for `format`, by name: the native ones, and dav1d for AV1 (FFmpeg 5.1's
/// native `av1` decoder needs a hardware accelerator), libaom's after it.
fn decoder_names(format: VideoFormat) -> &'static [&'static str] {
    match format {
        VideoFormat::H264 => &["h264"],
        VideoFormat::H265 => &["hevc"],
        VideoFormat::Vp9 => &["vp9", "libvpx-vp9"],
        VideoFormat::Av1 => &["libdav1d", "libaom-av1"],
    }
}

/// libavcodec's version, `major.minor.micro`.
pub fn libavcodec_version() -> String {
    let v = ff::codec::version();
    format!("{}.{}.{}", v >> 16, (v >> 8) & 0xff, v & 0xff)
}

/// The FFmpeg decoders of this build's libavcodec for the `CompressedVideo` formats, as
/// `h264 (h264)`, `av1 (libdav1d)`; a format without one is left out.
pub fn available() -> Vec<(VideoFormat, &'static str)> {
    init();
    <VideoFormat as strum::VariantArray>::VARIANTS
        .iter()
        .filter_map(|f| {
            decoder_names(*f)
                .iter()
                .find(|n| ff::codec::decoder::find_by_name(n).is_some())
                .map(|n| (*f, *n))
        })
        .collect()
}

fn init() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // FFmpeg's own messages (a damaged slice's) would interleave with the progress bar; the
        // samples' problems say what went wrong.
        ff::util::log::set_level(ff::util::log::Level::Fatal);
    });
}

/// libswscale's RGB conversion of one picture size and pixel format.
struct Scaler {
    context: *mut ffi::SwsContext,
    key: (i32, i32, i32),
}

impl Drop for Scaler {
    fn drop(&mut self) {
        // SAFETY: made by sws_getContext, freed once here.
        unsafe { ffi::sws_freeContext(self.context) }
    }
}

// SAFETY: the context is used by one thread at a time (its owner's).
unsafe impl Send for Scaler {}

/// One stream's FFmpeg decoder state.
pub struct FfmpegStream<T> {
    format: VideoFormat,
    /// Opened at the stream's first keyframe.
    decoder: Option<ff::decoder::Video>,
    name: &'static str,
    /// Decoding since the last keyframe (false before the first and after damage).
    running: bool,
    /// Whether a keyframe was decoded (later gaps are after damage).
    started: bool,
    /// The last parameter sets allow pictures out of coding order.
    reordering: bool,
    /// Samples given to the decoder whose pictures have not come out, in coding order.
    waiting: Vec<Waiting<T>>,
    /// Their log times, in order.
    log_times_ns: VecDeque<u64>,
    frame: ff::frame::Video,
    scaler: Option<Scaler>,
}

impl<T> FfmpegStream<T> {
    pub fn new(format: VideoFormat) -> FfmpegStream<T> {
        init();
        FfmpegStream {
            format,
            decoder: None,
            name: decoder_names(format)[0],
            running: false,
            started: false,
            reordering: false,
            waiting: Vec::new(),
            log_times_ns: VecDeque::new(),
            frame: ff::frame::Video::empty(),
            scaler: None,
        }
    }

    /// The libavcodec decoder's name (`hevc`, `libdav1d`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Whether pictures may come out later than their samples.
    pub fn reorders(&self) -> bool {
        self.reordering
    }

    /// Whether a picture came out.
    pub fn started(&self) -> bool {
        self.started
    }

    fn open(&mut self) -> Result<(), VideoError> {
        let failed = |message: String| VideoError::Decoder { message };
        let (name, codec) = decoder_names(self.format)
            .iter()
            .find_map(|n| ff::codec::decoder::find_by_name(n).map(|c| (*n, c)))
            .ok_or_else(|| {
                failed(format!(
                    "this FFmpeg (libavcodec {}) has no {} decoder (any of {})",
                    libavcodec_version(),
                    self.format.name(),
                    decoder_names(self.format).join(", ")
                ))
            })?;
        let mut context = ff::codec::Context::new_with_codec(codec);
        // One thread per decoder: the workers give the parallelism (docs/design.md#video-decoders).
        context.set_threading(ff::codec::threading::Config {
            kind: ff::codec::threading::Type::Frame,
            count: 1,
            ..Default::default()
        });
        // SAFETY: a field of the context before it is opened.
        unsafe {
            (*context.as_mut_ptr()).err_recognition |= ffi::AV_EF_EXPLODE;
        }
        let decoder = context
            .decoder()
            .video()
            .map_err(|e| failed(format!("FFmpeg's {name} decoder did not open: {e}")))?;
        self.decoder = Some(decoder);
        self.name = name;
        Ok(())
    }

    /// Decodes the stream's next sample; gives what became of it and of the samples before it
    /// whose pictures came out, in presentation order.
    pub fn push(
        &mut self,
        tag: T,
        log_time_ns: u64,
        stamp_ns: u64,
        sample: &[u8],
    ) -> Vec<Outcome<T>> {
        let lost = |tag, why| Outcome {
            tag,
            log_time_ns,
            picture: Err(why),
        };
        if let Some(reordering) = self.format.reordering(sample) {
            self.reordering = reordering;
        }
        let mut out = Vec::new();
        if !self.running {
            if !self.format.is_keyframe(sample) {
                let why = if self.started {
                    VideoError::AwaitingKeyframe
                } else {
                    VideoError::BeforeKeyframe
                };
                return vec![lost(tag, why)];
            }
            match self.decoder.as_mut() {
                Some(decoder) => decoder.flush(),
                None => {
                    if let Err(why) = self.open() {
                        return vec![lost(tag, why)];
                    }
                }
            }
            self.running = true;
        }
        let Some(decoder) = self.decoder.as_mut() else {
            return vec![lost(tag, VideoError::AwaitingKeyframe)];
        };
        let mut packet = ff::Packet::copy(sample);
        packet.set_pts(i64::try_from(stamp_ns).ok());
        match decoder.send_packet(&packet) {
            Ok(()) => {
                self.waiting.push(Waiting { stamp_ns, tag });
                self.log_times_ns.push_back(log_time_ns);
                out.extend(self.receive());
            }
            Err(e) => {
                out.extend(self.stop());
                out.push(lost(
                    tag,
                    VideoError::Damaged {
                        message: format!("FFmpeg: {e}"),
                    },
                ));
            }
        }
        out
    }

    /// The pictures FFmpeg has ready. A concealed picture (FFmpeg found errors in it) is its
    /// sample lost as damaged, and decoding waits for the next keyframe.
    fn receive(&mut self) -> Vec<Outcome<T>> {
        let mut out = Vec::new();
        while let Some(decoder) = self.decoder.as_mut() {
            match decoder.receive_frame(&mut self.frame) {
                Ok(()) => {
                    let (pts, picture) = self.frame_picture();
                    let damaged = picture.is_err();
                    out.extend(self.picture_out(pts, picture));
                    if damaged {
                        out.extend(self.stop());
                        break;
                    }
                }
                Err(ff::Error::Other {
                    errno: ff::util::error::EAGAIN,
                })
                | Err(ff::Error::Eof) => break,
                Err(e) => {
                    // A sample refused only now: the ones waiting are lost with it.
                    out.extend(self.stop());
                    let message = format!("FFmpeg: {e}");
                    out.extend(self.lose_waiting(|| VideoError::Damaged {
                        message: message.clone(),
                    }));
                    break;
                }
            }
        }
        out
    }

    /// The picture FFmpeg just gave and its `pts`: RGB, or damaged where FFmpeg flagged it
    /// corrupt or concealed errors in it.
    fn frame_picture(&mut self) -> (Option<i64>, Result<RgbImage, VideoError>) {
        let pts = self.frame.pts().or(self.frame.timestamp());
        if self.frame.is_corrupt() || self.frame.has_decode_errors() {
            let why = VideoError::Damaged {
                message: "FFmpeg concealed errors in its picture".into(),
            };
            return (pts, Err(why));
        }
        (pts, self.rgb())
    }

    /// Drains the decoder (the pictures it still holds come out) and waits for a keyframe.
    fn stop(&mut self) -> Vec<Outcome<T>> {
        let mut out = Vec::new();
        if self.running {
            self.running = false;
            if let Some(decoder) = self.decoder.as_mut()
                && decoder.send_eof().is_ok()
            {
                while let Some(decoder) = self.decoder.as_mut()
                    && decoder.receive_frame(&mut self.frame).is_ok()
                {
                    let (pts, picture) = self.frame_picture();
                    out.extend(self.picture_out(pts, picture));
                }
            }
        }
        out.extend(self.lose_waiting(|| VideoError::AwaitingKeyframe));
        out
    }

    /// The pictures still in the decoder at the end of the stream, in presentation order;
    /// samples left without one are lost.
    pub fn drain(&mut self) -> Vec<Outcome<T>> {
        self.stop()
    }

    /// The picture shown at `pts`, given to the waiting sample of that presentation time (the
    /// earliest when FFmpeg gives none); the samples shown before it that FFmpeg gave no picture
    /// are lost. A picture of no waiting sample (the rest of a refused one) is dropped.
    fn picture_out(
        &mut self,
        pts: Option<i64>,
        picture: Result<RgbImage, VideoError>,
    ) -> Vec<Outcome<T>> {
        let mut out = Vec::new();
        let index = match pts.and_then(|p| u64::try_from(p).ok()) {
            Some(pts) => match self.waiting.iter().position(|w| w.stamp_ns == pts) {
                Some(i) => i,
                None => return out,
            },
            None => match (0..self.waiting.len()).min_by_key(|i| self.waiting[*i].stamp_ns) {
                Some(i) => i,
                None => return out,
            },
        };
        let shown_ns = self.waiting[index].stamp_ns;
        while let Some(skipped) = self.waiting.iter().position(|w| w.stamp_ns < shown_ns) {
            let sample = self.waiting.remove(skipped);
            if let Some(log_time_ns) = self.log_times_ns.pop_front() {
                out.push(Outcome {
                    tag: sample.tag,
                    log_time_ns,
                    picture: Err(VideoError::Damaged {
                        message: "FFmpeg gave no picture for it".into(),
                    }),
                });
            }
        }
        let index = self
            .waiting
            .iter()
            .position(|w| w.stamp_ns == shown_ns)
            .unwrap_or(0);
        let sample = self.waiting.remove(index);
        let Some(log_time_ns) = self.log_times_ns.pop_front() else {
            return out;
        };
        self.started = true;
        out.push(Outcome {
            tag: sample.tag,
            log_time_ns,
            picture,
        });
        out
    }

    /// Every waiting sample, lost for `why`.
    fn lose_waiting(&mut self, why: impl Fn() -> VideoError) -> Vec<Outcome<T>> {
        lose_all(&mut self.waiting, &mut self.log_times_ns, why)
    }

    /// The decoded picture as 8-bit RGB: planar 4:2:0, 4:2:2 and 4:4:4 of 8 bits and 4:2:0 and 4:2:2 of 10 bits by
    /// `yuvutils-rs` (as the openh264 path; the matrix and range the stream signals, BT.601
    /// limited where it says none, as FFmpeg takes it), anything else by libswscale. FFmpeg 5.1's
    /// libswscale leaves the last columns of a width not a multiple of 8 wrong in its fast
    /// 4:2:0 path (83 levels off at 1302 wide, against FFmpeg 8's).
    fn rgb(&mut self) -> Result<RgbImage, VideoError> {
        use ff::format::Pixel;
        use yuvutils_rs::{YuvPlanarImage, YuvRange, YuvStandardMatrix};
        let frame = &self.frame;
        let (w, h) = (frame.width(), frame.height());
        if w == 0 || h == 0 {
            return Err(VideoError::Damaged {
                message: "FFmpeg gave an empty picture".into(),
            });
        }
        let format = frame.format();
        let full = matches!(format, Pixel::YUVJ420P | Pixel::YUVJ422P | Pixel::YUVJ444P)
            || frame.color_range() == ff::color::Range::JPEG;
        let range = if full {
            YuvRange::Full
        } else {
            YuvRange::Limited
        };
        let matrix = match frame.color_space() {
            ff::color::Space::BT709 => YuvStandardMatrix::Bt709,
            ff::color::Space::BT2020NCL | ff::color::Space::BT2020CL => YuvStandardMatrix::Bt2020,
            ff::color::Space::SMPTE240M => YuvStandardMatrix::Smpte240,
            _ => YuvStandardMatrix::Bt601,
        };
        let stride = |i: usize| frame.stride(i) as u32;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        let eight = || YuvPlanarImage {
            y_plane: frame.data(0),
            y_stride: stride(0),
            u_plane: frame.data(1),
            u_stride: stride(1),
            v_plane: frame.data(2),
            v_stride: stride(2),
            width: w,
            height: h,
        };
        let words = |i: usize| -> Option<&[u16]> {
            // SAFETY: libavcodec's planes are 64-byte aligned; align_to checks it.
            let (before, words, _) = unsafe { frame.data(i).align_to::<u16>() };
            before.is_empty().then_some(words)
        };
        let result = match format {
            Pixel::YUV420P | Pixel::YUVJ420P => {
                yuvutils_rs::yuv420_to_rgb(&eight(), &mut rgb, w * 3, range, matrix)
            }
            Pixel::YUV422P | Pixel::YUVJ422P => {
                yuvutils_rs::yuv422_to_rgb(&eight(), &mut rgb, w * 3, range, matrix)
            }
            Pixel::YUV444P | Pixel::YUVJ444P => {
                yuvutils_rs::yuv444_to_rgb(&eight(), &mut rgb, w * 3, range, matrix)
            }
            Pixel::YUV420P10LE | Pixel::YUV422P10LE => {
                let (Some(y), Some(u), Some(v)) = (words(0), words(1), words(2)) else {
                    return self.rgb_by_swscale();
                };
                let planar = YuvPlanarImage {
                    y_plane: y,
                    y_stride: stride(0) / 2,
                    u_plane: u,
                    u_stride: stride(1) / 2,
                    v_plane: v,
                    v_stride: stride(2) / 2,
                    width: w,
                    height: h,
                };
                let convert = if format == Pixel::YUV420P10LE {
                    yuvutils_rs::i010_to_rgb
                } else {
                    yuvutils_rs::i210_to_rgb
                };
                convert(&planar, &mut rgb, w * 3, range, matrix)
            }
            _ => return self.rgb_by_swscale(),
        };
        result.map_err(|e| VideoError::Damaged {
            message: format!("the decoded picture did not convert to RGB: {e}"),
        })?;
        RgbImage::from_raw(w, h, rgb).ok_or_else(|| VideoError::Damaged {
            message: "the picture's RGB buffer has the wrong size".into(),
        })
    }

    /// A picture of another pixel format as 8-bit RGB through libswscale (bilinear), written
    /// straight into the image's buffer.
    fn rgb_by_swscale(&mut self) -> Result<RgbImage, VideoError> {
        // SAFETY: a frame libavcodec gave; its fields are read only.
        let frame = unsafe { self.frame.as_ptr() };
        let (w, h, format) = unsafe { ((*frame).width, (*frame).height, (*frame).format) };
        let damaged = |message: String| VideoError::Damaged { message };
        if w <= 0 || h <= 0 {
            return Err(damaged("FFmpeg gave an empty picture".into()));
        }
        if self.scaler.as_ref().map(|s| s.key) != Some((w, h, format)) {
            self.scaler = None;
            // SAFETY: sizes and formats from the frame; a null result is handled.
            let context = unsafe {
                ffi::sws_getContext(
                    w,
                    h,
                    std::mem::transmute::<i32, ffi::AVPixelFormat>(format),
                    w,
                    h,
                    ffi::AVPixelFormat::AV_PIX_FMT_RGB24,
                    ffi::SWS_BILINEAR,
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null(),
                )
            };
            if context.is_null() {
                return Err(damaged(format!(
                    "libswscale cannot convert pixel format {format} to RGB"
                )));
            }
            self.scaler = Some(Scaler {
                context,
                key: (w, h, format),
            });
        }
        let scaler = self.scaler.as_ref().expect("set above");
        let (wu, hu) = (w as usize, h as usize);
        let mut rgb = vec![0u8; wu * hu * 3];
        let dst = [
            rgb.as_mut_ptr(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
        ];
        let dst_stride = [w * 3, 0, 0, 0];
        // SAFETY: the source planes and strides are the frame's; the destination is one packed
        // plane of w*3 bytes a row, h rows, allocated above.
        let rows = unsafe {
            ffi::sws_scale(
                scaler.context,
                (*frame).data.as_ptr() as *const *const u8,
                (*frame).linesize.as_ptr(),
                0,
                h,
                dst.as_ptr(),
                dst_stride.as_ptr(),
            )
        };
        if rows != h {
            return Err(damaged(format!(
                "libswscale converted {rows} of the picture's {h} rows"
            )));
        }
        RgbImage::from_raw(w as u32, h as u32, rgb)
            .ok_or_else(|| damaged("the picture's RGB buffer has the wrong size".into()))
    }
}

impl<T> std::fmt::Debug for FfmpegStream<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FfmpegStream")
            .field("format", &self.format)
            .field("decoder", &self.name)
            .field("running", &self.running)
            .field("waiting", &self.waiting.len())
            .finish()
    }
}
