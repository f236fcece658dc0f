//! Video in and out (#12): H.264 recordings written by an outside encoder (FFmpeg's libx264 and
//! libx265 through PyAV, `tests/python/make_video.py`) decoded to FFmpeg's own pictures, their
//! damage, mid-GOP starts, B-frames (in presentation order) and H.265 handled as the profile says,
//! frames lost failing the run, the groups of pictures decoded on 1, 2 and 4 threads giving the
//! serial decoder's frames; the replay's
//! `VideoStream` read back with rerun-sdk and its samples decoded by FFmpeg
//! (`tests/python/rrd_video.py`); synth's video recordings read by the official MCAP readers.

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use esd_recording::assemble::{AssembleOptions, Frame, Frames, TimeBound};
use esd_recording::messages::Message;
use esd_recording::source::problems::{ProblemKind, ProblemLog};
use esd_recording::stream::Recording;
#[cfg(feature = "ffmpeg")]
use esd_recording::video::DecoderChoice;
use image::RgbImage;
use serde_json::Value;

use common::{bin, decode_all, metrics_of, python_script, rrd_contents, run_ok, sha256_hex, synth};

/// A JPEG recording of `frames` frames at 10 fps, 160x128, annotated every second.
fn jpeg_recording(dir: &Path, frames: u32) -> PathBuf {
    let path = dir.join(format!("jpeg{frames}.mcap"));
    run_ok(bin().arg("synth").arg("-o").arg(&path).args([
        "--frames",
        &frames.to_string(),
        "--size",
        "160x128",
        "--seed",
        "3",
    ]));
    path
}

/// A video fixture made by FFmpeg from `src`'s frames, and FFmpeg's decode of its samples.
struct Fixture {
    path: PathBuf,
    info: Value,
    reference: Vec<RgbImage>,
}

impl Fixture {
    fn new(src: &Path, name: &str, args: &[&str]) -> Fixture {
        let path = src.with_file_name(format!("{name}.mcap"));
        let reference_path = src.with_file_name(format!("{name}.rgb"));
        let mut all: Vec<&std::ffi::OsStr> = vec![
            src.as_os_str(),
            path.as_os_str(),
            "--reference".as_ref(),
            reference_path.as_os_str(),
        ];
        all.extend(args.iter().map(std::ffi::OsStr::new));
        let info: Value = serde_json::from_str(&python_script("make_video.py", &all)).unwrap();
        let (w, h) = (
            info["width"].as_u64().unwrap() as u32,
            info["height"].as_u64().unwrap() as u32,
        );
        let reference = read_frames(&reference_path, w, h);
        Fixture {
            path,
            info,
            reference,
        }
    }

    fn sample_times(&self) -> Vec<u64> {
        self.info["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["log_time_ns"].as_u64().unwrap())
            .collect()
    }

    /// The samples' presentation times (`CompressedVideo.timestamp`), in coding order.
    fn sample_stamps(&self) -> Vec<u64> {
        self.info["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["stamp_ns"].as_u64().unwrap())
            .collect()
    }

    /// The presentation time of each of FFmpeg's pictures, in its output order.
    fn reference_pts(&self) -> Vec<u64> {
        self.info["reference_pts_ns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_u64().unwrap())
            .collect()
    }

    /// FFmpeg's pictures by presentation time.
    fn reference_by_pts(&self) -> BTreeMap<u64, &RgbImage> {
        self.reference_pts()
            .into_iter()
            .zip(&self.reference)
            .collect()
    }

    fn keyframes(&self) -> Vec<bool> {
        self.info["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["keyframe"].as_bool().unwrap())
            .collect()
    }

    /// FFmpeg's picture of the sample at `log_time_ns`.
    fn reference_at(&self, log_time_ns: u64) -> &RgbImage {
        let i = self.info["reference_log_time_ns"]
            .as_array()
            .unwrap()
            .iter()
            .position(|t| t.as_u64() == Some(log_time_ns))
            .expect("FFmpeg decoded that sample");
        &self.reference[i]
    }
}

fn read_frames(path: &Path, w: u32, h: u32) -> Vec<RgbImage> {
    let bytes = std::fs::read(path).unwrap();
    let size = (w * h * 3) as usize;
    assert_eq!(bytes.len() % size, 0);
    bytes
        .chunks_exact(size)
        .map(|c| RgbImage::from_raw(w, h, c.to_vec()).unwrap())
        .collect()
}

pub(crate) fn psnr_db(a: &RgbImage, b: &RgbImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let mse = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        / a.as_raw().len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

/// Every frame the library assembles from `path` (with `options`), and the problems found.
fn frames_of(path: &Path, options: AssembleOptions) -> (Vec<Frame>, ProblemLog) {
    let recording = Recording::open(&[path]).unwrap();
    let mut frames = Frames::new(&recording, options);
    let out: Vec<Frame> = frames.by_ref().collect();
    (out, frames.problems())
}

fn pixels(frame: &Frame) -> &RgbImage {
    frame.pixels.as_deref().expect("a video frame has pixels")
}

fn details(problems: &ProblemLog, kind: ProblemKind) -> Vec<String> {
    problems
        .first
        .iter()
        .filter(|p| p.kind == kind)
        .map(|p| p.detail.clone())
        .collect()
}

/// Catches a wrong colour conversion, a frame given another sample's picture, frames dropped
/// or duplicated: every sample of a libx264 High-profile stream is one frame at its time, within
/// 40 dB of FFmpeg's decode of the same sample.
#[test]
fn h264_written_by_ffmpeg_decodes_to_ffmpegs_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "h264", &["--gop", "10"]);
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    assert!(problems.is_empty(), "{problems:?}");
    let times: Vec<u64> = frames.iter().map(|f| f.log_time_ns).collect();
    assert_eq!(times, fx.sample_times());
    for f in &frames {
        assert_eq!((f.width, f.height), (160, 128));
        let db = psnr_db(pixels(f), fx.reference_at(f.log_time_ns));
        assert!(db >= 40.0, "frame {} at {:.1} dB", f.index, db);
        // the context frames are decoded pictures too (kept whole without a model size)
        for ctx in &f.context {
            assert!(ctx.pixels.is_some());
        }
    }
}

/// Catches a damaged sample that panics, is decoded into garbage, or leaves the decoder lost:
/// it is a BadImage problem, the samples up to the next keyframe are too, and from the keyframe
/// on the frames are FFmpeg's pictures again.
#[test]
fn a_damaged_sample_is_a_bad_image_and_decoding_resumes_at_the_next_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "damaged", &["--gop", "10", "--damage", "13"]);
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    let times = fx.sample_times();
    let got: Vec<u64> = frames.iter().map(|f| f.log_time_ns).collect();
    let want: Vec<u64> = times[..13].iter().chain(&times[20..]).copied().collect();
    assert_eq!(got, want, "{problems:?}");
    assert_eq!(problems.count(ProblemKind::BadImage), 7, "{problems:?}");
    let bad = details(&problems, ProblemKind::BadImage);
    assert!(bad[0].contains("damaged"), "{bad:?}");
    assert!(bad[1].contains("next keyframe"), "{bad:?}");
    for f in frames.iter().filter(|f| f.log_time_ns >= times[20]) {
        let db = psnr_db(pixels(f), fx.reference_at(f.log_time_ns));
        assert!(db >= 40.0, "frame at {} ns: {db:.1} dB", f.log_time_ns);
    }
}

/// Catches samples before the first keyframe fed to the decoder (garbage or a failed run):
/// they are counted as BeforeKeyframe, not fatal, and the frames start at the keyframe.
#[test]
fn a_recording_that_starts_mid_gop_starts_at_its_first_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "midgop", &["--gop", "10", "--start-at", "5"]);
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    let times = fx.sample_times();
    assert_eq!(times.len(), 25);
    assert_eq!(
        problems.count(ProblemKind::BeforeKeyframe),
        5,
        "{problems:?}"
    );
    // the only other problem: the annotation of the first frame, which the cut left out
    assert_eq!(
        problems.count(ProblemKind::UnmatchedAnnotation),
        1,
        "{problems:?}"
    );
    assert_eq!(problems.total(), 6, "{problems:?}");
    assert_eq!(frames.len(), 20);
    assert_eq!(frames[0].log_time_ns, times[5]);
    let db = psnr_db(pixels(&frames[0]), fx.reference_at(times[5]));
    assert!(db >= 40.0, "{db:.1} dB");
}

/// Catches `--start` that reads from `start - context` and so misses the keyframe: the frames
/// start exactly at `--start`, decoded from the keyframe before it (40 frames earlier here, more
/// than the trajectory model's context window of 2.5 s), with no frame lost to a missing keyframe.
#[test]
fn start_seeks_to_the_keyframe_before_and_delivers_from_start() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 60);
    let fx = Fixture::new(&src, "seek", &["--gop", "50"]);
    let times = fx.sample_times();
    let keyframes = fx.keyframes();
    assert!(keyframes[0] && keyframes[50] && !keyframes[1..50].contains(&true));
    let options =
        AssembleOptions::default().with_range(Some(TimeBound::AbsoluteNs(times[45])), None);
    let (frames, problems) = frames_of(&fx.path, options);
    assert_eq!(
        problems.count(ProblemKind::BeforeKeyframe),
        0,
        "{problems:?}"
    );
    assert_eq!(frames.len(), 15);
    assert_eq!(frames[0].log_time_ns, times[45]);
    let db = psnr_db(pixels(&frames[0]), fx.reference_at(times[45]));
    assert!(db >= 40.0, "{db:.1} dB");
    // its context (2 s and 1 s earlier) is there, decoded
    let ctx: Vec<u64> = frames[0].context.iter().map(|c| c.log_time_ns).collect();
    assert_eq!(ctx, vec![times[25], times[35]]);
}

/// Catches B-frames refused, pictures in coding order, a picture given to another sample (its
/// presentation time or pixels of a neighbour), frames lost in openh264's reorder buffer at the
/// end: every sample of a libx264 `bframes=2` stream (keyframes every 10) is one frame, in
/// presentation order, at the samples' log times in order, carrying the presentation time FFmpeg
/// gives the picture at that place, and its pixels are nearest to FFmpeg's picture there (a
/// frame one off fails).
#[test]
fn b_frames_decode_in_presentation_order_to_ffmpegs_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "bframes", &["--gop", "10", "--bframes", "2"]);
    let stamps = fx.sample_stamps();
    assert!(
        stamps.windows(2).any(|w| w[1] < w[0]),
        "the fixture codes pictures out of order: {stamps:?}"
    );
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    assert!(problems.is_empty(), "{problems:?}");
    let times: Vec<u64> = frames.iter().map(|f| f.log_time_ns).collect();
    assert_eq!(times, fx.sample_times(), "the log times, in order");
    let shown: Vec<u64> = frames.iter().map(|f| f.image.stamp_ns).collect();
    assert_eq!(shown, fx.reference_pts(), "FFmpeg's presentation order");
    for (i, f) in frames.iter().enumerate() {
        let db: Vec<f64> = fx.reference.iter().map(|r| psnr_db(pixels(f), r)).collect();
        let best = (0..db.len())
            .max_by(|a, b| db[*a].total_cmp(&db[*b]))
            .unwrap();
        assert_eq!(
            best, i,
            "frame {i} is nearest to FFmpeg's frame {best}: {db:.1?}"
        );
        assert!(db[i] >= 40.0, "frame {i}: {:.1} dB", db[i]);
    }
}

/// Catches damage in a B-frame stream that loses more than the frames up to the next keyframe
/// (pictures left in the reorder buffer), or feeds the rest to a lost decoder: the damaged
/// sample and the 6 after it are lost, every other sample is a frame with FFmpeg's picture at
/// its presentation time (the samples coded before the damage decode alike in both).
#[test]
fn a_damaged_b_frame_stream_loses_only_the_frames_up_to_the_next_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    damage_costs_the_frames_to_the_next_keyframe(dir.path(), "bdamaged", &["--bframes", "2"]);
}

/// A 30-frame stream of GOPs of 10 (encoded with `args`) whose sample 13 is damaged: checks
/// that the damaged sample and the 6 after it are lost as bad images and every other sample is
/// a frame with FFmpeg's picture at its presentation time; the fixture.
fn damage_costs_the_frames_to_the_next_keyframe(dir: &Path, name: &str, args: &[&str]) -> Fixture {
    let src = jpeg_recording(dir, 30);
    let mut all = vec!["--gop", "10", "--damage", "13"];
    all.extend(args);
    let fx = Fixture::new(&src, name, &all);
    assert!(fx.keyframes()[10] && fx.keyframes()[20]);
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    assert_eq!(problems.count(ProblemKind::BadImage), 7, "{problems:?}");
    let stamps = fx.sample_stamps();
    let kept = stamps[..13].iter().chain(&stamps[20..]).copied().collect();
    assert_ffmpegs_pictures_in_presentation_order(&fx, &frames, kept, &format!("{problems:?}"));
    fx
}

/// Catches a B-frame stream cut mid-GOP that is fed to the decoder before its first keyframe:
/// the 5 samples before it are counted apart, the frames start there with FFmpeg's pictures.
#[test]
fn a_b_frame_stream_starting_without_a_keyframe_starts_at_its_first_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(
        &src,
        "bcut",
        &["--gop", "10", "--bframes", "2", "--start-at", "5"],
    );
    assert_eq!(fx.keyframes().iter().position(|k| *k), Some(5));
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    assert_eq!(
        problems.count(ProblemKind::BeforeKeyframe),
        5,
        "{problems:?}"
    );
    assert_eq!(frames.len(), 20);
    let stamps = fx.sample_stamps();
    assert_ffmpegs_pictures_in_presentation_order(&fx, &frames, stamps[5..].to_vec(), "");
}

/// The frames are the pictures of the samples stamped `kept`, in presentation order (by stamp),
/// each nearest FFmpeg's picture of its presentation time (>= 40 dB).
fn assert_ffmpegs_pictures_in_presentation_order(
    fx: &Fixture,
    frames: &[Frame],
    mut kept: Vec<u64>,
    context: &str,
) {
    kept.sort_unstable();
    let shown: Vec<u64> = frames.iter().map(|f| f.image.stamp_ns).collect();
    assert_eq!(shown, kept, "{context}");
    let reference = fx.reference_by_pts();
    for f in frames {
        let db = psnr_db(pixels(f), reference[&f.image.stamp_ns]);
        assert!(
            db >= 40.0,
            "frame shown at {}: {db:.1} dB",
            f.image.stamp_ns
        );
    }
}

/// Catches a B-frame stream passed through to a `VideoStream` (which Rerun cannot play), the
/// switch to encoding unsaid or said per frame, or unrecorded: the replay exits 0, says once why
/// it encodes, the report records it, and the `.rrd` holds one freshly encoded H.264 sample per
/// frame, at the frames' times, that FFmpeg decodes.
#[test]
fn a_b_frame_replay_encodes_the_view_again_and_says_so_once() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "bview", &["--gop", "10", "--bframes", "2"]);
    let rrd = dir.path().join("bview.rrd");
    let report_path = rrd.with_extension("json");
    let out = run_ok(
        bin()
            .arg("replay")
            .arg(&fx.path)
            .args(["--backend", "mock", "-o"])
            .arg(&rrd)
            .arg("--report")
            .arg(&report_path),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        stderr.matches("note: the recorded H.264").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains("(B-frames)"), "{stderr}");
    let report: Value = serde_json::from_slice(&std::fs::read(&report_path).unwrap()).unwrap();
    assert!(
        report["video_note"]
            .as_str()
            .unwrap()
            .contains("encoded again"),
        "{}",
        report["video_note"]
    );
    assert_eq!(report["frames_total"], 30);
    let v = rrd_video(&rrd, None);
    assert_eq!(v["codec"], "H264");
    let rows = v["samples"].as_array().unwrap();
    assert_eq!(rows.len(), 30);
    let recorded: Vec<String> = video_samples(&fx.path)
        .iter()
        .map(|s| sha256_hex(s))
        .collect();
    let times = fx.sample_times();
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row["capture_time_ns"], times[i], "sample {i}");
        let sha = row["sha256"].as_str().unwrap();
        assert!(
            !recorded.iter().any(|r| r == sha),
            "sample {i} passed through"
        );
        let slices = row["slice_types"].as_array().unwrap();
        assert!(
            !slices.is_empty() && !slices.iter().any(|t| t == "B"),
            "sample {i}: slices {slices:?} (the view's samples hold no B-frame)"
        );
    }
    assert_eq!(rows[0]["keyframe"], true);
    assert_eq!(v["decoded"]["frames"], 30);
}

/// Catches H.265 fed to the H.264 decoder, a panic, a refusal that does not say what to install,
/// or said more than once: without FFmpeg every sample is a problem naming the format and the one
/// line that says how to build with FFmpeg; `eval` exits 1 saying it once with the frames lost
/// (10, unsupported video); `--decoder ffmpeg` is refused the same way (a usage error, 2);
/// `--version` names openh264 alone.
#[cfg(not(feature = "ffmpeg"))]
#[test]
fn without_ffmpeg_h265_is_refused_in_one_line_and_the_run_exits_1_with_the_lost_count() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 10);
    let fx = Fixture::new(&src, "h265", &["--codec", "h265"]);
    let (frames, problems) = frames_of(&fx.path, AssembleOptions::default());
    assert!(frames.is_empty());
    assert_eq!(problems.count(ProblemKind::UnsupportedVideo), 10);
    let unsupported = details(&problems, ProblemKind::UnsupportedVideo);
    assert!(unsupported[0].contains("\"h265\""), "{unsupported:?}");
    assert!(
        unsupported[0].contains("libavcodec-dev")
            && unsupported[0].contains("cargo build --release --features ffmpeg")
            && !unsupported[0].contains('\n'),
        "{unsupported:?}"
    );
    let out = eval_mock(&fx.path, &[]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("\"h265\" video is not decoded"), "{stderr}");
    assert!(
        stderr.contains("10 frames lost (unsupported_video 10)"),
        "{stderr}"
    );
    assert_eq!(
        stderr.matches("--features ffmpeg").count(),
        1,
        "the refusal, once: {stderr}"
    );
    let out = eval_mock(&fx.path, &["--decoder", "ffmpeg"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--features ffmpeg"), "{stderr}");
    let version = run_ok(bin().arg("--version"));
    let version = String::from_utf8_lossy(&version.stdout);
    assert!(
        version.contains("openh264") && version.contains("no FFmpeg"),
        "{version}"
    );
}

/// Catches interlaced H.264 refused or its fields woven otherwise than FFmpeg does: a libx264
/// MBAFF stream (top field first) at 1920x1080 decodes to PyAV's pictures
/// ([`assert_ffmpeg_decodes_to_pyavs_pictures`]; libx264 codes interlaced video only at heights
/// that are multiples of 4, so not at 1302x1022).
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_decodes_interlaced_h264_to_pyavs_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 12);
    let args = ["--gop", "6", "--size", "1920x1080", "--interlaced"];
    let fx = Fixture::new(&src, "interlaced1080", &args);
    let ran = assert_ffmpeg_decodes_to_pyavs_pictures(&fx, "interlaced H.264 at 1920x1080");
    assert!(ran.starts_with("ffmpeg h264"), "{ran}");
}

/// Catches interlaced H.264 given to openh264 (which takes its field-coded slices for damage:
/// the frames were lost as `damaged_sample` and `after_damage`, and the message blamed the file):
/// `eval --decoder openh264` of a libx264 MBAFF stream exits 1, saying once that interlaced
/// H.264 needs FFmpeg and how to build with it, with every frame lost as unsupported video.
#[test]
fn openh264_refuses_interlaced_h264_as_unsupported_video_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 10);
    let fx = Fixture::new(&src, "interlaced", &["--gop", "5", "--interlaced"]);
    let out = eval_mock(&fx.path, &["--decoder", "openh264"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(
        stderr
            .matches("interlaced H.264 (field or MBAFF coding) is not decoded by openh264")
            .count(),
        1,
        "{stderr}"
    );
    assert!(
        stderr.contains("--decoder ffmpeg") && stderr.contains("--features ffmpeg"),
        "{stderr}"
    );
    assert!(
        stderr.contains("10 frames lost (unsupported_video 10)"),
        "{stderr}"
    );
}

/// Mean and largest absolute difference of two pictures, in levels.
#[cfg(feature = "ffmpeg")]
fn level_diff(a: &RgbImage, b: &RgbImage) -> (f64, u8) {
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut sum, mut max) = (0u64, 0u8);
    for (x, y) in a.as_raw().iter().zip(b.as_raw()) {
        let d = x.abs_diff(*y);
        sum += u64::from(d);
        max = max.max(d);
    }
    (sum as f64 / a.as_raw().len() as f64, max)
}

/// Every sample of `fx` decoded through FFmpeg (the library, `--decoder auto`) is one frame, in
/// presentation order, at the samples' log times in order, carrying PyAV's `pts` at its place;
/// its pixels are within a few levels of PyAV's picture there (under 2 levels on average, none
/// more than 8 off: `yuvutils-rs` and PyAV's libswscale round and upsample chroma differently),
/// and farther from PyAV's
/// neighbouring pictures than from its own (a frame one off fails). Gives the decoder's name.
#[cfg(feature = "ffmpeg")]
fn assert_ffmpeg_decodes_to_pyavs_pictures(fx: &Fixture, label: &str) -> String {
    let recording = Recording::open(&[&fx.path]).unwrap();
    let mut assembled = Frames::new(&recording, AssembleOptions::default());
    let frames: Vec<Frame> = assembled.by_ref().collect();
    let problems = assembled.problems();
    assert!(problems.is_empty(), "{label}: {problems:?}");
    let times: Vec<u64> = frames.iter().map(|f| f.log_time_ns).collect();
    assert_eq!(times, fx.sample_times(), "{label}: the log times, in order");
    let shown: Vec<u64> = frames.iter().map(|f| f.image.stamp_ns).collect();
    assert_eq!(
        shown,
        fx.reference_pts(),
        "{label}: PyAV's presentation order"
    );
    assert_eq!(frames.len(), fx.reference.len(), "{label}");
    for (i, f) in frames.iter().enumerate() {
        let (mean, max) = level_diff(pixels(f), &fx.reference[i]);
        assert!(
            mean < 2.0 && max <= 8,
            "{label} frame {i}: {mean:.2} levels on average, {max} at most"
        );
        for j in [i.wrapping_sub(1), i + 1] {
            if let Some(neighbour) = fx.reference.get(j) {
                let (other, _) = level_diff(pixels(f), neighbour);
                assert!(
                    other > mean,
                    "{label} frame {i} is as near PyAV's frame {j} ({other:.2}) as its own \
                     ({mean:.2})"
                );
            }
        }
    }
    assembled.video_decoder().expect("a decoder ran")
}

/// The codecs FFmpeg decodes in the tests: (fixture name, make_video.py options, the libavcodec
/// decoder that must run).
#[cfg(feature = "ffmpeg")]
const FFMPEG_CODECS: [(&str, &[&str], &str); 5] = [
    (
        "h265",
        &["--codec", "h265", "--bframes", "2"],
        "ffmpeg hevc",
    ),
    ("h265main10", &["--codec", "h265-10"], "ffmpeg hevc"),
    ("vp9", &["--codec", "vp9"], "ffmpeg vp9"),
    ("av1", &["--codec", "av1"], "ffmpeg libdav1d"),
    (
        "h264b",
        &["--codec", "h264", "--bframes", "2"],
        "ffmpeg h264",
    ),
];

/// Catches a format FFmpeg cannot open, a 10-bit picture converted wrong, a size not a multiple
/// of 16 cropped or strided wrong, pictures given to the wrong sample or out of presentation
/// order, another decoder than FFmpeg's: H.265 Main (B-frames) and Main 10, VP9, AV1 and H.264
/// with B-frames at 1302x1022 and 1920x1080 decode to PyAV's pictures
/// ([`assert_ffmpeg_decodes_to_pyavs_pictures`]).
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_decodes_every_compressed_video_format_to_pyavs_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 12);
    for size in ["1302x1022", "1920x1080"] {
        for (name, args, decoder) in FFMPEG_CODECS {
            let mut all = vec!["--gop", "6", "--size", size];
            all.extend(args);
            let label = format!("{name} at {size}");
            let fx = Fixture::new(&src, &format!("{name}-{size}"), &all);
            assert_eq!(format!("{}x{}", fx.info["width"], fx.info["height"]), size);
            let ran = assert_ffmpeg_decodes_to_pyavs_pictures(&fx, &label);
            assert!(ran.starts_with(decoder), "{label}: {ran}");
        }
    }
}

/// Catches 4K pictures cropped, strided or converted wrong, or given to the wrong sample: H.264
/// with B-frames and H.265 at 3840x2160 decode to PyAV's pictures
/// ([`assert_ffmpeg_decodes_to_pyavs_pictures`]).
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_decodes_h264_and_h265_at_3840x2160_to_pyavs_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 6);
    for (name, args, decoder) in [FFMPEG_CODECS[0], FFMPEG_CODECS[4]] {
        let mut all = vec!["--gop", "3", "--size", "3840x2160"];
        all.extend(args);
        let label = format!("{name} at 3840x2160");
        let fx = Fixture::new(&src, &format!("{name}-4k"), &all);
        let ran = assert_ffmpeg_decodes_to_pyavs_pictures(&fx, &label);
        assert!(ran.starts_with(decoder), "{label}: {ran}");
    }
}

/// Catches damage in an FFmpeg-decoded H.265 stream that panics, is shown concealed, or loses
/// more than the frames up to the next keyframe: the damaged sample and the 6 after it are lost
/// (one damaged, 6 after damage), the others are PyAV's pictures; `eval` exits 1 with the count.
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_a_damaged_h265_sample_costs_the_frames_up_to_the_next_keyframe_only() {
    let dir = tempfile::tempdir().unwrap();
    let fx = damage_costs_the_frames_to_the_next_keyframe(
        dir.path(),
        "h265damaged",
        &["--codec", "h265"],
    );
    let (code, stderr, report) = eval_report(&fx.path, &dir.path().join("h265damaged.json"));
    assert_eq!(code, Some(1), "{stderr}");
    assert_eq!(
        report["frames_lost"],
        serde_json::json!({"by_cause": {"damaged_sample": 1, "after_damage": 6},
                           "before_first_keyframe": 0})
    );
}

/// Catches `--decoder` ignored, the report, `inspect` or `--version` not naming the decoders:
/// H.264 goes to FFmpeg by default and to openh264 with `--decoder openh264` (both give the
/// same frames within 40 dB); H.265 goes to FFmpeg either way; the report's `video_decoder`,
/// `inspect`'s and `--version` say so.
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_decoder_option_report_inspect_and_version_name_the_decoders() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 10);
    let h264 = Fixture::new(&src, "choice264", &["--gop", "5"]);
    let h265 = Fixture::new(&src, "choice265", &["--codec", "h265", "--gop", "5"]);
    let decoder_of = |fx: &Fixture, extra: &[&str]| -> String {
        let json = dir.path().join("choice.json");
        run_ok(
            bin()
                .arg("eval")
                .arg(&fx.path)
                .args(["--backend", "mock", "--json"])
                .arg(&json)
                .args(extra),
        );
        let report: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(report["frames_total"], 10);
        report["video_decoder"].as_str().unwrap().to_owned()
    };
    assert!(decoder_of(&h264, &[]).starts_with("ffmpeg h264 (libavcodec "));
    assert_eq!(decoder_of(&h264, &["--decoder", "openh264"]), "openh264");
    assert!(decoder_of(&h264, &["--decoder", "ffmpeg"]).starts_with("ffmpeg h264"));
    assert!(decoder_of(&h265, &["--decoder", "openh264"]).starts_with("ffmpeg hevc"));
    let options = |d| AssembleOptions::default().with_decoder(d);
    let (ff, _) = frames_of(&h264.path, options(DecoderChoice::Ffmpeg));
    let (oh, _) = frames_of(&h264.path, options(DecoderChoice::Openh264));
    assert_eq!(ff.len(), 10);
    assert_eq!(oh.len(), 10);
    for (a, b) in ff.iter().zip(&oh) {
        let db = psnr_db(pixels(a), pixels(b));
        assert!(db >= 40.0, "frame {}: {db:.1} dB", a.index);
    }
    let inspect = run_ok(bin().arg("inspect").arg(&h265.path).arg("--json"));
    let inspect: Value = serde_json::from_slice(&inspect.stdout).unwrap();
    assert!(
        inspect["image"]["video_decoder"]
            .as_str()
            .unwrap()
            .starts_with("ffmpeg hevc"),
        "{inspect}"
    );
    let built_in = inspect["video_decoders"].as_str().unwrap();
    for name in [
        "h264: h264",
        "h265: hevc",
        "vp9: vp9",
        "av1: libdav1d",
        "openh264",
    ] {
        assert!(built_in.contains(name), "{name} in {built_in}");
    }
    let version = run_ok(bin().arg("--version"));
    let version = String::from_utf8_lossy(&version.stdout);
    assert!(
        version.contains("FFmpeg libavcodec") && version.contains("openh264"),
        "{version}"
    );
}

/// Catches recorded H.265, VP9 or AV1 encoded again (or logged as images) for the native viewer,
/// which plays them, or logged under another codec: the replay to a file passes each one's
/// samples through as a `VideoStream` of its codec (rerun-sdk reads the recorded bytes, at the
/// frames' times, keyframes flagged) that FFmpeg decodes from the .rrd, and says nothing of it.
#[cfg(feature = "ffmpeg")]
#[test]
fn ffmpeg_h265_vp9_and_av1_pass_through_to_the_native_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 12);
    for (name, codec, rerun_codec) in [
        ("pass265", "h265", "H265"),
        ("passvp9", "vp9", "VP9"),
        ("passav1", "av1", "AV1"),
    ] {
        let fx = Fixture::new(&src, name, &["--codec", codec, "--gop", "6"]);
        let rrd = dir.path().join(format!("{name}.rrd"));
        let report = replay(&fx.path, &rrd, &["--backend", "mock"]);
        assert!(
            report["video_note"].is_null(),
            "{name}: {}",
            report["video_note"]
        );
        let v = rrd_video(&rrd, None);
        assert_eq!(v["codec"], rerun_codec, "{name}");
        let rows = v["samples"].as_array().unwrap();
        let recorded = video_samples(&fx.path);
        assert_eq!(rows.len(), recorded.len(), "{name}");
        let (times, keyframes) = (fx.sample_times(), fx.keyframes());
        for (i, row) in rows.iter().enumerate() {
            assert_eq!(row["capture_time_ns"], times[i], "{name} sample {i}");
            assert_eq!(row["keyframe"], keyframes[i], "{name} sample {i}");
            assert_eq!(row["sha256"], sha256_hex(&recorded[i]), "{name} sample {i}");
        }
        assert_eq!(v["decoded"]["frames"], 12, "{name}");
    }
}

/// Catches H.265 passed through to the web viewer (which Linux browsers cannot play), the
/// switch unsaid, said per frame or unrecorded: `replay --serve-web` of an H.265 recording says
/// once that it encodes the view again as H.264 for the web viewer, and the report keeps it.
#[cfg(all(feature = "ffmpeg", feature = "web"))]
#[test]
fn ffmpeg_h265_is_encoded_again_as_h264_for_the_web_viewer_and_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 12);
    let fx = Fixture::new(&src, "web265", &["--codec", "h265", "--gop", "6"]);
    let report_path = dir.path().join("web265.json");
    let server = common::serve_until(
        bin()
            .arg("replay")
            .arg(&fx.path)
            .args(["--backend", "mock", "--serve-web"])
            .args(["--port", &common::free_port().to_string()])
            .args(["--grpc-port", &common::free_port().to_string()])
            .arg("--report")
            .arg(&report_path),
        "serving until Ctrl-C",
    );
    assert_eq!(
        server
            .stderr
            .matches("note: the recorded H.265 is not played by the web viewer")
            .count(),
        1,
        "{}",
        server.stderr
    );
    let report: Value = serde_json::from_slice(&std::fs::read(&report_path).unwrap()).unwrap();
    assert_eq!(report["frames_total"], 12);
    assert!(
        report["video_note"]
            .as_str()
            .unwrap()
            .contains("encoded again as H.264"),
        "{}",
        report["video_note"]
    );
    drop(server);
}

/// Catches a view the web viewer cannot draw (B-frames or H.265 passed through: an empty view in
/// Linux Chromium, whose WebCodecs has no H.265 and Rerun's `VideoStream` no B-frames), or one
/// encoded again at the wrong frame: `replay --serve-web` of a libx264 `bframes=2` stream (and,
/// with FFmpeg, of a libx265 one without B-frames: encoded again only for being H.265) shows,
/// paused at a B-frame of the first, the picture FFmpeg decodes there (nearer to it than to
/// either neighbour) in headless Chromium, with no console errors beyond the known offline ones.
#[cfg(feature = "web")]
#[test]
fn chromium_draws_the_view_encoded_again_at_the_frame_ffmpeg_decodes() {
    if !common::chromium_available("the web viewer's video test") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 12);
    let mut codecs = vec![("h264", "webb264", "2")];
    if cfg!(feature = "ffmpeg") {
        codecs.push(("h265", "web265", "0"));
    }
    // a B-frame of the H.264 stream (frames 0 and 6 keyframes, each P with the two B before it)
    const FRAME: usize = 4;
    for (codec, name, bframes) in codecs {
        let fx = Fixture::new(
            &src,
            name,
            &["--codec", codec, "--gop", "6", "--bframes", bframes],
        );
        let server = common::serve_until(
            bin()
                .arg("replay")
                .arg(&fx.path)
                .args(["--backend", "mock", "--serve-web", "--opacity", "0"])
                .args(["--port", &common::free_port().to_string()])
                .args(["--grpc-port", &common::free_port().to_string()]),
            "serving until Ctrl-C",
        );
        let shots = common::browser_shots(dir.path(), name);
        let (w, h) = fx.reference[0].dimensions();
        let stats: Value = serde_json::from_str(&python_script(
            "web_video.py",
            &[
                shots.as_os_str(),
                src.with_file_name(format!("{name}.rgb")).as_os_str(),
                format!("{w}x{h}").as_ref(),
                "--frame".as_ref(),
                FRAME.to_string().as_ref(),
                "--timeout-s".as_ref(),
                "540".as_ref(),
                server.url.as_ref(),
            ],
        ))
        .unwrap();
        eprintln!("{name}: {stats}");
        let page = &stats["pages"][0];
        assert_eq!(page["ready"], true, "{name}: {}", page["note"]);
        assert_eq!(page["frame_shown"], FRAME, "{name}: {page}");
        let unexpected = page["unexpected_console_errors"].as_array().unwrap();
        assert!(
            unexpected.is_empty(),
            "{name}: console errors {unexpected:?}"
        );
        let view = &page["view"];
        assert_eq!(
            view["best_frame"], FRAME,
            "{name}: the view shows another frame: {view}"
        );
        let (at, next) = (
            view["frame_error"].as_f64().unwrap(),
            view["neighbour_error"].as_f64().unwrap(),
        );
        assert!(
            at < 12.0 && at < next,
            "{name}: {at} levels off, neighbours {next}: {view}"
        );
        drop(server);
    }
}

/// `eval REC EXTRA...` with the mock models.
fn eval_mock(rec: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("eval")
        .arg(rec)
        .args(["--backend", "mock"])
        .args(extra)
        .output()
        .unwrap()
}

/// `eval REC --json` with the mock models: the exit code, stderr and the report.
fn eval_report(rec: &Path, json: &Path) -> (Option<i32>, String, Value) {
    let out = eval_mock(rec, &["--json", json.to_str().unwrap()]);
    let report = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        report,
    )
}

/// Catches frames lost to a damaged stream that pass as a finished run (exit 0: a batch would
/// count the case as evaluated), counted under the wrong cause, or left out of `merge`'s
/// failures: a damaged sample costs it and the 6 samples up to the next keyframe, the run exits 1
/// saying so, the report counts them by cause, and `merge` lists the recording as failed.
#[test]
fn frames_lost_to_a_damaged_stream_fail_the_run_and_the_merge() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "lost", &["--gop", "10", "--damage", "13"]);
    let json = dir.path().join("lost.json");
    let (code, stderr, report) = eval_report(&fx.path, &json);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr
            .contains("7 frames lost to the recordings' damage (damaged_sample 1, after_damage 6"),
        "{stderr}"
    );
    assert_eq!(report["frames_total"], 23);
    assert_eq!(report["frames_failed"], 0);
    assert_eq!(
        report["frames_lost"],
        serde_json::json!({"by_cause": {"damaged_sample": 1, "after_damage": 6},
                           "before_first_keyframe": 0})
    );
    let merged = dir.path().join("dataset.json");
    let out = bin()
        .arg("merge")
        .arg(&json)
        .arg("--json")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let dataset: Value = serde_json::from_slice(&std::fs::read(&merged).unwrap()).unwrap();
    let failures = dataset["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1, "{failures:#?}");
    assert_eq!(failures[0]["source"], json.display().to_string());
    assert_eq!(
        failures[0]["error"],
        "7 frames lost to the recording's damage (damaged_sample 1, after_damage 6)"
    );
    assert_eq!(
        dataset["recordings"][0]["frames_lost"]["by_cause"]["after_damage"],
        6
    );
}

/// Catches the samples before a stream's first keyframe (a recording cut mid-GOP: they cannot
/// be decoded by any decoder) counted as a failure, or not counted: exit 0, counted apart.
#[test]
fn samples_before_the_first_keyframe_are_counted_apart_and_do_not_fail_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "cut", &["--gop", "10", "--start-at", "5"]);
    let (code, stderr, report) = eval_report(&fx.path, &dir.path().join("cut.json"));
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(report["frames_total"], 20);
    assert_eq!(
        report["frames_lost"],
        serde_json::json!({"by_cause": {}, "before_first_keyframe": 5})
    );
}

fn rrd_video(rrd: &Path, decoded: Option<&Path>) -> Value {
    let mut args: Vec<&std::ffi::OsStr> = vec![rrd.as_os_str()];
    if let Some(d) = decoded {
        args.extend(["--decoded".as_ref(), d.as_os_str()]);
    }
    serde_json::from_str(&python_script("rrd_video.py", &args)).unwrap()
}

fn replay(rec: &Path, rrd: &Path, args: &[&str]) -> Value {
    let report = rrd.with_extension("json");
    run_ok(
        bin()
            .arg("replay")
            .arg(rec)
            .arg("-o")
            .arg(rrd)
            .arg("--report")
            .arg(&report)
            .args(args),
    );
    serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap()
}

/// The NAL unit type of an H.265 sample's first slice (its picture's type: 21 a CRA, 8 and 9
/// RASL pictures).
fn h265_picture_type(sample: &[u8]) -> u8 {
    esd_recording::video::h264::nal_units(sample)
        .map(|nal| (nal[0] >> 1) & 0x3f)
        .find(|t| *t < 32)
        .unwrap_or(u8::MAX)
}

fn video_samples(path: &Path) -> Vec<Vec<u8>> {
    common::video_samples(path)
        .into_iter()
        .map(|(_, data)| data)
        .collect()
}

/// Catches samples re-encoded instead of passed through, a sample per frame missing, wrong
/// times or keyframe flags, a codec other than H.264: rerun-sdk reads one sample per frame, the
/// recorded bytes, at the frames' times, keyframes flagged as FFmpeg made them; FFmpeg decodes
/// every one of them from the .rrd.
#[test]
fn the_replay_passes_recorded_h264_through_as_a_video_stream() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "pass", &["--gop", "10"]);
    let rrd = dir.path().join("pass.rrd");
    replay(&fx.path, &rrd, &["--backend", "mock"]);
    let v = rrd_video(&rrd, None);
    assert_eq!(v["codec"], "H264");
    let rows = v["samples"].as_array().unwrap();
    let recorded = video_samples(&fx.path);
    assert_eq!(rows.len(), recorded.len());
    let times = fx.sample_times();
    let keyframes = fx.keyframes();
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row["frame"], i as u64);
        assert_eq!(row["capture_time_ns"], times[i]);
        assert_eq!(row["keyframe"], keyframes[i], "sample {i}");
        assert_eq!(row["sha256"], sha256_hex(&recorded[i]), "sample {i}");
    }
    assert_eq!(v["decoded"]["frames"], 30);
}

/// Catches `--video h264` that logs images, loses frames, never or always puts keyframes, leaves
/// SPS/PPS off an IDR, or encodes badly: FFmpeg decodes every sample of the .rrd into frames
/// within 35 dB of the recorded JPEGs, with an IDR (SPS, PPS) each second of frame time.
#[test]
fn video_h264_encodes_jpeg_input_that_ffmpeg_decodes_within_35_db() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let rrd = dir.path().join("encoded.rrd");
    let decoded = dir.path().join("encoded.rgb");
    replay(
        &src,
        &rrd,
        &[
            "--backend",
            "mock",
            "--video",
            "h264",
            "--keyframe-every",
            "1",
        ],
    );
    let v = rrd_video(&rrd, Some(&decoded));
    assert_eq!(v["codec"], "H264");
    let rows = v["samples"].as_array().unwrap();
    assert_eq!(rows.len(), 30);
    for (i, row) in rows.iter().enumerate() {
        let idr = i % 10 == 0;
        assert_eq!(row["keyframe"], idr, "sample {i}");
        let nals: Vec<u64> = row["nal_types"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_u64().unwrap())
            .collect();
        assert_eq!(nals.contains(&5), idr, "sample {i}: {nals:?}");
        if idr {
            assert!(
                nals.contains(&7) && nals.contains(&8),
                "sample {i}: {nals:?}"
            );
        }
    }
    let frames = read_frames(&decoded, 160, 128);
    assert_eq!(frames.len(), 30);
    let inputs: Vec<RgbImage> = decode_all(&src)
        .into_iter()
        .filter_map(|(_, _, m)| match m {
            Message::Image(img) => Some(img.to_rgb().unwrap()),
            _ => None,
        })
        .collect();
    for (i, (a, b)) in frames.iter().zip(&inputs).enumerate() {
        let db = psnr_db(a, b);
        assert!(db >= 35.0, "frame {i}: {db:.1} dB");
    }
}

/// Catches the models seeing different pixels through the two outputs (`--video jpeg` decoding
/// otherwise than passthrough) or with more workers (video decoded in the workers, out of order,
/// or context frames taken from another sample): the per-frame metrics are identical for H.264
/// passthrough with 1 and 4 workers and for `--video jpeg`; the JPEG run logs images, not video.
#[test]
fn metrics_are_the_same_through_passthrough_or_video_jpeg_and_with_1_or_4_workers() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 30);
    let fx = Fixture::new(&src, "metrics", &["--gop", "10"]);
    let a = replay(&fx.path, &dir.path().join("a.rrd"), &["--workers", "1"]);
    let b = replay(&fx.path, &dir.path().join("b.rrd"), &["--workers", "4"]);
    let c = replay(
        &fx.path,
        &dir.path().join("c.rrd"),
        &["--workers", "1", "--video", "jpeg"],
    );
    let ma = metrics_of(&a);
    assert_eq!(ma.len(), 30);
    assert!(ma.iter().any(|m| !m[3].is_null()), "some frames annotated");
    assert_eq!(ma, metrics_of(&b), "1 vs 4 workers");
    assert_eq!(ma, metrics_of(&c), "passthrough vs --video jpeg");
    let jpeg = rrd_video(&dir.path().join("c.rrd"), None);
    assert!(jpeg["samples"].as_array().unwrap().is_empty());
    for rrd in ["a.rrd", "b.rrd"] {
        let v = rrd_video(&dir.path().join(rrd), None);
        assert_eq!(v["samples"].as_array().unwrap().len(), 30, "{rrd}");
    }
}

/// Each frame as one line of checksums: its place, log and presentation times, its pixels, each
/// context frame's time and pixels, and the kinematics, camera model and annotation it carries.
fn frame_checksums(frames: &[Frame]) -> Vec<String> {
    frames
        .iter()
        .map(|f| {
            let context: Vec<String> = f
                .context
                .iter()
                .map(|c| {
                    let px = c.pixels.as_ref().expect("a video context frame has pixels");
                    format!("{}:{}", c.log_time_ns, &sha256_hex(px.as_raw())[..12])
                })
                .collect();
            let attached = format!(
                "{:?}{:?}{:?}{:?}{:?}{:?}",
                f.joints_left, f.joints_right, f.tip_left, f.tip_right, f.camera, f.annotation
            );
            format!(
                "#{} t={} pts={} px={} context=[{}] state={}",
                f.index,
                f.log_time_ns,
                f.image.stamp_ns,
                &sha256_hex(pixels(f).as_raw())[..12],
                context.join(" "),
                &sha256_hex(attached.as_bytes())[..12]
            )
        })
        .collect()
}

/// Catches the group-of-pictures decoding of the workers giving other frames than one decoder
/// in stream order: a frame shifted by one (pixels or times of a neighbour), a context frame
/// from another time or made of another picture, kinematics or annotations of another time, a
/// group's last pictures left in its decoder, frames lost to damage or a mid-GOP start counted
/// otherwise (a damaged keyframe starting a group is after damage, not before the first
/// keyframe). 60 frames with keyframes every 10 (six groups), without and with B-frames,
/// cut mid-GOP, damaged at a keyframe and inside a group, with the parameter sets in the first
/// sample only (a stream never cut: one thread decodes it; or cut where a fresh decoder lacks
/// them) and, with FFmpeg, H.265 closed and open GOPs (a CRA is cut at when no leading picture
/// follows it; with B-frames its RASL pictures refer behind it: one group): with 1, 2 and 4
/// decoding threads the frames, their checksums, the problems and the frames lost are the
/// serial decoder's, in the groups each stream allows.
#[test]
fn group_decoding_on_1_2_and_4_threads_gives_the_serial_decoders_frames() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 60);
    // (name, make_video.py's options, the groups: a keyframe starts one when the group before
    // holds 8 samples or more)
    let mut fixtures: Vec<(&str, &[&str], u64)> = vec![
        ("gops", &["--gop", "10"], 6),
        (
            "gops_b",
            // samples 5-9 before the first keyframe go with it: 5 groups
            &["--gop", "10", "--bframes", "2", "--start-at", "5"],
            5,
        ),
        ("gops_key_damaged", &["--gop", "10", "--damage", "20"], 6),
        (
            "gops_b_damaged",
            &["--gop", "10", "--bframes", "2", "--damage", "33"],
            6,
        ),
        (
            "gops_headers_once",
            &["--gop", "10", "--headers", "once"],
            6,
        ),
    ];
    if cfg!(feature = "ffmpeg") {
        fixtures.extend([
            (
                "gops_h265_closed",
                &[
                    "--codec",
                    "h265",
                    "--gop",
                    "10",
                    "--headers",
                    "once",
                    "--gop-kind",
                    "closed",
                ] as &[&str],
                6,
            ),
            // x265's open GOPs: CRA pictures at samples 10, 20, 29, 40 and 50
            ("gops_h265_cra", &["--codec", "h265", "--gop", "10"], 6),
            (
                // with B-frames x265 put a RASL picture after the CRA at 29 (not cut there)
                "gops_h265_rasl",
                &["--codec", "h265", "--gop", "10", "--bframes", "2"],
                5,
            ),
        ]);
    }
    for (name, args, groups) in fixtures {
        let fx = Fixture::new(&src, name, args);
        assert!(fx.keyframes().iter().filter(|k| **k).count() >= 5, "{name}");
        if name == "gops_h265_rasl" {
            // the fixture holds what it is for: a CRA (21) right before a RASL picture (8, 9)
            let types: Vec<u8> = video_samples(&fx.path)
                .iter()
                .map(|s| h265_picture_type(s))
                .collect();
            assert!(
                types
                    .windows(2)
                    .any(|w| w[0] == 21 && matches!(w[1], 8 | 9)),
                "{name}: no CRA with a leading picture: {types:?}"
            );
        }
        let options = AssembleOptions::default().with_context_size_px(Some((40, 32)));
        let assemble = |workers: usize| {
            let recording = Recording::open(&[&fx.path]).unwrap();
            let mut frames = Frames::new(&recording, options.clone().with_decode_workers(workers));
            let out: Vec<Frame> = frames.by_ref().collect();
            let lost = format!("{:?}", frames.frames_lost());
            (
                frame_checksums(&out),
                format!("{:?}", frames.problems()),
                lost,
                frames.video_groups(),
            )
        };
        let serial = assemble(0);
        assert!(serial.0.len() >= 45, "{name}: {} frames", serial.0.len());
        for workers in [1, 2, 4] {
            let parallel = assemble(workers);
            for (i, (a, b)) in serial.0.iter().zip(&parallel.0).enumerate() {
                assert_eq!(a, b, "{name}, {workers} threads: frame {i}");
            }
            assert_eq!(
                (&serial.0, &serial.1, &serial.2),
                (&parallel.0, &parallel.1, &parallel.2),
                "{name}, {workers} threads"
            );
            assert_eq!(
                parallel.3,
                Some(groups),
                "{name}, {workers} threads: groups"
            );
        }
    }
}

/// Catches the models fed other frames or context frames depending on `--workers` now that
/// the workers decode the video: `eval --dump-inputs` of a B-frame H.264 stream writes the same
/// input tensors (checksums of every file) and the same per-frame metrics with 1, 2 and 4
/// workers; and each frame's own planes of the trajectory model's input (the decoding thread's
/// small picture, taken as it is) are FFmpeg's picture of that frame resized, nearer to it than
/// to either neighbour's (a picture of another frame, or one not resized from its own decode,
/// fails).
#[test]
fn eval_inputs_and_metrics_of_a_video_do_not_depend_on_the_workers() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 40);
    let fx = Fixture::new(&src, "eval_gops", &["--gop", "8", "--bframes", "2"]);
    let run = |workers: &str| {
        let dump = dir.path().join(format!("inputs{workers}"));
        let json = dir.path().join(format!("eval{workers}.json"));
        run_ok(
            bin()
                .arg("eval")
                .arg(&fx.path)
                .args(["--backend", "tract", "--workers", workers, "--json"])
                .arg(&json)
                .arg("--dump-inputs")
                .arg(&dump),
        );
        let mut files: Vec<(String, String)> = Vec::new();
        for task in ["confidence", "trajectory"] {
            for e in std::fs::read_dir(dump.join(task)).unwrap() {
                let e = e.unwrap();
                let name = format!("{task}/{}", e.file_name().to_string_lossy());
                files.push((name, sha256_hex(&std::fs::read(e.path()).unwrap())));
            }
        }
        files.sort();
        let report: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        (files, metrics_of(&report))
    };
    let one = run("1");
    assert_eq!(one.1.len(), 40);
    assert!(one.0.len() >= 80, "two tensors a frame: {}", one.0.len());
    let (w, h) = fx.reference[0].dimensions();
    let v: Value = serde_json::from_str(&python_script(
        "check_video_inputs.py",
        &[
            dir.path().join("inputs1").as_os_str(),
            src.with_file_name("eval_gops.rgb").as_os_str(),
            format!("{w}x{h}").as_ref(),
            common::repo_root()
                .join("models/trajectory.json")
                .as_os_str(),
        ],
    ))
    .unwrap();
    assert_eq!(v["frames"], 40, "{v}");
    for (i, e) in v["error"].as_array().unwrap().iter().enumerate() {
        let at = e[1].as_f64().unwrap();
        assert!(
            at < 2.0,
            "frame {i}: {at} levels from FFmpeg's picture resized: {e}"
        );
        for neighbour in [&e[0], &e[2]].into_iter().filter_map(|n| n.as_f64()) {
            assert!(
                at < neighbour,
                "frame {i} is nearer a neighbour's picture: {e}"
            );
        }
    }
    for workers in ["2", "4"] {
        let other = run(workers);
        assert_eq!(one.0, other.0, "input checksums, 1 vs {workers} workers");
        assert_eq!(one.1, other.1, "metrics, 1 vs {workers} workers");
    }
}

/// Catches `--log-every` thinning the video (the viewer could not decode a stream with samples
/// missing): every frame's sample is logged, the overlays every 5th frame.
#[test]
fn log_every_thins_the_overlays_not_the_video() {
    let dir = tempfile::tempdir().unwrap();
    let src = jpeg_recording(dir.path(), 20);
    let fx = Fixture::new(&src, "thin", &["--gop", "10"]);
    let rrd = dir.path().join("thin.rrd");
    replay(&fx.path, &rrd, &["--backend", "mock", "--log-every", "5"]);
    let v = rrd_video(&rrd, None);
    assert_eq!(v["samples"].as_array().unwrap().len(), 20);
    let contents = rrd_contents(&rrd, &[]);
    let overlay = contents["rows"]["endoscope/confidence/predicted"]
        .as_object()
        .map(|a| a.values().next().unwrap().as_array().unwrap().len());
    assert_eq!(overlay, Some(4), "{}", contents["rows"]);
}

/// Catches a synth video recording the official readers cannot read, or with other content
/// than the JPEG one: in every encoding that has a video form, each frame is an H.264 sample at
/// the JPEG frame's time that decodes to the same picture (within the two codecs' losses), and
/// every other channel is the same; the file does not depend on `--workers` (frames encoded out
/// of order would change it); ROS 1 is refused.
#[test]
fn synth_video_writes_the_same_scene_as_compressed_video_the_official_readers_read() {
    let dir = tempfile::tempdir().unwrap();
    for encoding in ["protobuf", "json", "ros2"] {
        let jpeg = dir.path().join(format!("{encoding}-jpeg.mcap"));
        let video = dir.path().join(format!("{encoding}-video.mcap"));
        synth(&jpeg, &["--encoding", encoding]);
        synth(&video, &["--encoding", encoding, "--video", "h264"]);
        let official: Value =
            serde_json::from_str(&python_script("read_mcap.py", &[video.as_os_str()])).unwrap();
        let topic = &official["topics"]["/endoscope/video"];
        assert_eq!(topic["count"], 12, "{encoding}");
        assert!(topic["errors"].as_array().unwrap().is_empty(), "{encoding}");
        let samples = video_samples(&video);
        for (m, s) in topic["messages"].as_array().unwrap().iter().zip(&samples) {
            assert_eq!(m["format"], "h264");
            assert_eq!(m["sha256"], sha256_hex(s));
            assert_eq!(m["stamp_ns"], m["log_time_ns"]);
        }
        let (video_frames, problems) = frames_of(&video, AssembleOptions::default());
        assert!(problems.is_empty(), "{problems:?}");
        let (jpeg_frames, _) = frames_of(&jpeg, AssembleOptions::default());
        assert_eq!(video_frames.len(), 12);
        for (v, j) in video_frames.iter().zip(&jpeg_frames) {
            assert_eq!(v.log_time_ns, j.log_time_ns);
            assert_eq!(v.annotation.is_some(), j.annotation.is_some());
            let db = psnr_db(pixels(v), &j.image.to_rgb().unwrap());
            assert!(db >= 30.0, "{encoding} frame {}: {db:.1} dB", v.index);
        }
        let others = |path: &Path| -> Vec<(String, u64, Message)> {
            decode_all(path)
                .into_iter()
                .filter(|(_, _, m)| !matches!(m, Message::Image(_)))
                .collect()
        };
        assert_eq!(others(&jpeg), others(&video), "{encoding}");
    }
    // The stream is encoded in frame order whatever the number of rendering threads.
    let with_workers = |n: &str| {
        let path = dir.path().join(format!("workers{n}.mcap"));
        synth(&path, &["--video", "h264", "--workers", n]);
        std::fs::read(path).unwrap()
    };
    assert!(with_workers("1") == with_workers("4"), "1 vs 4 workers");
    // ROS 1 has no video form: refused before anything is written
    let out = bin()
        .arg("synth")
        .arg("-o")
        .arg(dir.path().join("ros1.mcap"))
        .args(["--frames", "2", "--encoding", "ros1", "--video", "h264"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ROS 1"));
    assert!(!dir.path().join("ros1.mcap").exists());
}

/// Catches `--split` that cuts a passed-through stream between keyframes (the segment re-encodes
/// instead of passing the recorded samples through, or starts with samples nothing can decode:
/// FFmpeg, reading the segment alone, gives fewer frames than it has samples), an encoded segment that does not open with an IDR (the encoder carried over), and
/// frames lost or duplicated at the cuts. Windows of 1.29 s (`--split 0.0215` minutes) over 8 s
/// at 5 fps with a keyframe each second: passed through, each cut waits for the next keyframe;
/// encoded, each segment starts at its window's first frame.
#[test]
fn split_segments_of_a_video_replay_each_start_at_a_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let make = |name: &str, extra: &[&str]| -> PathBuf {
        let path = dir.path().join(format!("{name}.mcap"));
        run_ok(
            bin()
                .arg("synth")
                .arg("-o")
                .arg(&path)
                .args([
                    "--frames", "40", "--fps", "5", "--size", "160x128", "--seed", "3",
                ])
                .args(extra),
        );
        path
    };
    let video = make("video", &["--video", "h264", "--keyframe-every", "1"]);
    let jpeg = make("jpeg", &[]);
    let recorded = video_samples(&video);
    assert_eq!(recorded.len(), 40);
    for (name, input, extra, want_starts) in [
        (
            "passthrough",
            &video,
            &[][..],
            vec![0u64, 10, 15, 20, 30, 35],
        ),
        (
            "encoded",
            &jpeg,
            &["--video", "h264"][..],
            vec![0, 7, 13, 20, 26, 33, 39],
        ),
    ] {
        let out_dir = dir.path().join(name);
        std::fs::create_dir(&out_dir).unwrap();
        let mut args = vec!["--backend", "mock", "--split", "0.0215"];
        args.extend(extra);
        replay(input, &out_dir.join("run.rrd"), &args);
        let mut segments: Vec<PathBuf> = std::fs::read_dir(&out_dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("run-"))
            .collect();
        segments.sort();
        let (mut starts, mut frames) = (Vec::new(), Vec::new());
        for segment in &segments {
            let v = rrd_video(segment, None);
            let rows = v["samples"].as_array().unwrap();
            assert_eq!(v["codec"], "H264", "{name} {segment:?}");
            assert_eq!(rows[0]["keyframe"], true, "{name} {segment:?}");
            assert_eq!(
                v["decoded"]["frames"],
                rows.len(),
                "{name} {segment:?}: FFmpeg decodes the segment on its own"
            );
            starts.push(rows[0]["frame"].as_u64().unwrap());
            for row in rows {
                let frame = row["frame"].as_u64().unwrap();
                frames.push(frame);
                if name == "passthrough" {
                    assert_eq!(row["sha256"], sha256_hex(&recorded[frame as usize]));
                }
            }
        }
        assert_eq!(starts, want_starts, "{name}: the segments' first frames");
        assert_eq!(
            frames,
            (0..40).collect::<Vec<u64>>(),
            "{name}: every frame once"
        );
    }
}
