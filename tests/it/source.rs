//! Reading recordings: indexed and linear, damage of every kind, selection, split recordings.

use crate::common;

use std::path::Path;
use strum::VariantArray as _;

use common::{RawOut, demo, write_mcap};
use esd_core::annotation::DissectionAnnotation;
use esd_recording::assemble::{AssembleOptions, Frames, TimeBound};
use esd_recording::codec::MessageKind;
use esd_recording::messages::{ImageMsg, ImagePayload, Message};
use esd_recording::profile::{Role, WireEncoding, topics};
use esd_recording::source::problems::{ProblemKind, ProblemLog};
use esd_recording::source::{ReadMode, ReadOptions, Source};
use esd_recording::stream::Recording;

const T0: u64 = 1_735_689_600_000_000_000;
const MS: u64 = 1_000_000;

fn frames_of(
    paths: &[&Path],
    options: AssembleOptions,
) -> (Vec<esd_recording::assemble::Frame>, ProblemLog) {
    let recording = Recording::open(paths).unwrap();
    let mut frames = Frames::new(&recording, options);
    let all: Vec<_> = frames.by_ref().collect();
    (all, frames.problems())
}

fn count_frames(bytes: &[u8]) -> (usize, ProblemLog) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    std::fs::write(&path, bytes).unwrap();
    let (frames, problems) = frames_of(&[&path], AssembleOptions::default());
    (frames.len(), problems)
}

#[test]
fn demo_reads_indexed_with_every_frame_annotation_and_kinematics() {
    let file = esd_recording::source::McapFile::open(demo()).unwrap();
    assert_eq!(
        Source::new(&file, ReadOptions::default()).mode(),
        ReadMode::Indexed
    );
    let (frames, problems) = frames_of(&[&demo()], AssembleOptions::default());
    assert!(problems.is_empty(), "{problems:?}");
    assert_eq!(frames.len(), 300);
    assert_eq!(frames.iter().filter(|f| f.annotation.is_some()).count(), 30);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.index, i as u64);
        assert!(f.joints_left.is_some() && f.joints_right.is_some() && f.camera.is_some());
        // Kinematics at or before the frame, never after.
        assert!(f.tip_right.as_ref().unwrap().stamp_ns <= f.log_time_ns);
        assert_eq!(
            f.tip_right.as_ref().unwrap().stamp_ns,
            f.log_time_ns,
            "synth samples at frame times"
        );
        if let Some(a) = &f.annotation {
            assert_eq!(a.image_timestamp_ns, f.log_time_ns);
        }
        // Context: nearest frames at t-2 s and t-1 s, the earliest repeated at the start.
        let expect = |offset_s: u64| f.log_time_ns.saturating_sub(offset_s * 1000 * MS).max(T0);
        assert_eq!(f.context[0].log_time_ns, expect(2));
        assert_eq!(f.context[1].log_time_ns, expect(1));
    }
    assert!(
        frames
            .windows(2)
            .all(|w| w[0].log_time_ns < w[1].log_time_ns)
    );
}

#[test]
fn truncation_sweep_never_panics_and_never_loses_frames_as_the_cut_moves_later() {
    let bytes = std::fs::read(demo()).unwrap();
    let mut previous = 0;
    for i in 0..=50 {
        let cut = bytes.len() * i / 50;
        if cut < 8 {
            // Shorter than the magic: refused when opened, as no recording.
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("cut.mcap");
            std::fs::write(&path, &bytes[..cut]).unwrap();
            assert!(matches!(
                Recording::open(&[&path]),
                Err(esd_recording::Error::NotMcap { .. })
            ));
            continue;
        }
        let (n, problems) = count_frames(&bytes[..cut]);
        assert!(
            n >= previous,
            "cut at {cut}: {n} frames, {previous} at an earlier cut"
        );
        if i < 50 {
            assert!(
                problems.count(ProblemKind::Truncated) + problems.count(ProblemKind::BadRecord) > 0,
                "cut at {cut} reported no truncation: {problems:?}"
            );
        }
        previous = n;
    }
    assert_eq!(previous, 300);
}

/// Offsets of the chunk records of a file (from its summary).
fn chunk_offsets(bytes: &[u8]) -> Vec<(usize, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut c: Vec<_> = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset as usize, c.chunk_length as usize))
        .collect();
    c.sort();
    c
}

#[test]
fn a_damaged_chunk_is_reported_at_its_offset_and_the_rest_delivered() {
    let bytes = std::fs::read(demo()).unwrap();
    let chunks = chunk_offsets(&bytes);
    let (start, len) = chunks[3];
    // Flipped bytes inside the data: the CRC catches them; the chunk's messages are kept.
    let mut flipped = bytes.clone();
    for b in &mut flipped[start + len / 2..start + len / 2 + 64] {
        *b ^= 0x5a;
    }
    let (n, problems) = count_frames(&flipped);
    assert!(n >= 299, "{n} frames");
    assert_eq!(problems.count(ProblemKind::BadChunkCrc), 1, "{problems:?}");
    let first = problems
        .first
        .iter()
        .find(|p| p.kind == ProblemKind::BadChunkCrc)
        .unwrap();
    assert_eq!(
        first.location.file_offset,
        Some(start as u64),
        "located at the chunk"
    );
    // A broken compressed stream: that chunk's frames are lost, all others delivered.
    let mut broken = bytes.clone();
    let data_start = start + 9 + 8 + 8 + 8 + 4 + 4 + 4 + 8;
    for b in &mut broken[data_start..data_start + 16] {
        *b = 0;
    }
    let (n, problems) = count_frames(&broken);
    assert!((300 - 45..300).contains(&n), "{n} frames");
    assert!(problems.count(ProblemKind::BadRecord) >= 1, "{problems:?}");
}

#[test]
fn a_wrong_record_length_is_bypassed_by_the_index_and_resynchronised_without_it() {
    let bytes = std::fs::read(demo()).unwrap();
    let chunks = chunk_offsets(&bytes);
    let (start, _) = chunks[2];
    let mut damaged = bytes.clone();
    damaged[start + 1..start + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    // The summary's chunk index still locates every chunk.
    let (n_indexed, _) = count_frames(&damaged);
    assert_eq!(n_indexed, 300);
    // Without the summary (cut off), the chunk's own header still gives its length.
    let summary_start = chunks.last().map(|(s, l)| s + l).unwrap();
    let (n_linear, p_linear) = count_frames(&damaged[..summary_start]);
    assert_eq!(n_linear, 300);
    assert_eq!(p_linear.count(ProblemKind::BadRecord), 1, "{p_linear:?}");
    // A wiped record header and chunk header: the reader resynchronises on the next chunk.
    let mut wiped = bytes[..summary_start].to_vec();
    for b in &mut wiped[start..start + 48] {
        *b = 0;
    }
    let (n_wiped, p_wiped) = count_frames(&wiped);
    assert_eq!(p_wiped.count(ProblemKind::SkippedBytes), 1, "{p_wiped:?}");
    assert!((300 - 45..300).contains(&n_wiped), "{n_wiped}");
}

fn image(t: u64, data: Vec<u8>) -> Message {
    Message::Image(ImageMsg {
        stamp_ns: t,
        frame_id: "cam".into(),
        payload: ImagePayload::Compressed {
            format: "jpeg".into(),
            data,
        },
    })
}

fn jpeg(w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8, y as u8, 90]));
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut out)
        .encode_image(&img)
        .unwrap();
    out
}

fn annotation(t: u64, trajectory: Vec<[f64; 2]>, margin: Vec<[f64; 2]>) -> Message {
    Message::Annotation(DissectionAnnotation {
        image_timestamp_ns: t,
        image_width: 32,
        image_height: 24,
        trajectories: vec![trajectory],
        safety_margins: vec![margin],
        clip: Some("c".into()),
    })
}

#[test]
fn bad_payloads_images_and_annotations_are_counted_and_the_rest_delivered() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let good = jpeg(32, 24);
    let square = vec![[4.0, 4.0], [28.0, 4.0], [28.0, 20.0], [4.0, 20.0]];
    let bow_tie = vec![[4.0, 4.0], [28.0, 20.0], [28.0, 4.0], [4.0, 20.0]];
    let mut out = Vec::new();
    for (i, enc) in [
        WireEncoding::Protobuf,
        WireEncoding::Ros2,
        WireEncoding::Json,
    ]
    .into_iter()
    .enumerate()
    {
        // Invalid protobuf / CDR / JSON payloads on a tip channel of each encoding.
        let (topic, kind) = [
            (topics::TIP_LEFT, MessageKind::TipPose),
            (topics::TIP_RIGHT, MessageKind::TipPose),
            (topics::JOINTS_LEFT, MessageKind::JointState),
        ][i];
        out.push(RawOut {
            topic,
            kind,
            encoding: enc,
            log_time_ns: T0,
            data: vec![0xff; 7],
        });
    }
    for k in 0..8u64 {
        let t = T0 + k * 100 * MS;
        let data = match k {
            2 => b"not a jpeg at all".to_vec(),
            _ => good.clone(),
        };
        out.push(RawOut::valid(
            topics::IMAGE_COMPRESSED,
            WireEncoding::Protobuf,
            t,
            &image(t, data),
        ));
        if k == 3 {
            // A duplicate frame: the same log time again.
            out.push(RawOut::valid(
                topics::IMAGE_COMPRESSED,
                WireEncoding::Protobuf,
                t,
                &image(t, good.clone()),
            ));
        }
    }
    let ann = |t, tr, m| {
        RawOut::valid(
            topics::ANNOTATION,
            WireEncoding::Json,
            t,
            &annotation(t, tr, m),
        )
    };
    out.push(ann(T0 + 100 * MS, vec![[5.0, 12.0]], square.clone()));
    out.push(ann(T0 + 400 * MS, vec![[5.0, 12.0], [27.0, 12.0]], bow_tie));
    out.push(ann(
        T0 + 500 * MS,
        vec![[5.0, 12.0], [27.0, 12.0]],
        vec![[40.0, 30.0], [60.0, 30.0], [60.0, 50.0], [40.0, 50.0]],
    ));
    // 30 ms after the frame at 600 ms: matched to the nearest image, with a warning.
    out.push(ann(
        T0 + 630 * MS,
        vec![[5.0, 12.0], [27.0, 12.0]],
        square.clone(),
    ));
    // Far from every image.
    out.push(ann(T0 + 5000 * MS, vec![[5.0, 12.0], [27.0, 12.0]], square));
    out.push(RawOut {
        topic: topics::ANNOTATION,
        kind: MessageKind::Annotation,
        encoding: WireEncoding::Json,
        log_time_ns: T0 + 700 * MS,
        data: b"{\"image_timestamp_ns\": 1".to_vec(),
    });
    out.sort_by_key(|m| m.log_time_ns);
    write_mcap(&path, Some(Some(mcap::Compression::Zstd)), &out);

    let (frames, p) = frames_of(&[&path], AssembleOptions::default());
    assert_eq!(
        frames.len(),
        7,
        "8 images, one undecodable, one duplicate dropped"
    );
    assert_eq!(p.count(ProblemKind::BadImage), 1);
    assert_eq!(p.count(ProblemKind::DuplicateFrame), 1);
    assert_eq!(
        p.count(ProblemKind::DecodeFailed),
        4,
        "three kinematics payloads and an annotation: {p:?}"
    );
    assert!(p.count(ProblemKind::BadAnnotation) >= 3, "{p:?}");
    assert_eq!(p.count(ProblemKind::InexactAnnotation), 1);
    assert_eq!(p.count(ProblemKind::UnmatchedAnnotation), 1);
    let with_annotation: Vec<u64> = frames
        .iter()
        .filter(|f| f.annotation.is_some())
        .map(|f| (f.log_time_ns - T0) / MS)
        .collect();
    assert_eq!(with_annotation, vec![100, 400, 500, 600]);
    // Each problem is reported once per kind and topic, with its location.
    let decode: Vec<_> = p
        .first
        .iter()
        .filter(|x| x.kind == ProblemKind::DecodeFailed)
        .collect();
    assert_eq!(decode.len(), 4);
    assert_eq!(
        decode
            .iter()
            .filter(|x| x.location.log_time_ns == Some(T0))
            .count(),
        3
    );
}

#[test]
fn zero_sized_and_mismatched_raw_images_are_bad_images() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("raw.mcap");
    let raw = |t: u64, w: u32, h: u32, len: usize| {
        let m = Message::Image(ImageMsg {
            stamp_ns: t,
            frame_id: "cam".into(),
            payload: ImagePayload::Raw {
                width: w,
                height: h,
                encoding: "rgb8".into(),
                step: w * 3,
                data: vec![7; len],
            },
        });
        RawOut::valid(topics::IMAGE_RAW, WireEncoding::Ros2, t, &m)
    };
    write_mcap(
        &path,
        None,
        &[
            raw(T0, 4, 3, 36),
            raw(T0 + 100 * MS, 0, 0, 0),
            raw(T0 + 200 * MS, 4, 3, 20),
            raw(T0 + 300 * MS, 4, 3, 36),
        ],
    );
    let (frames, p) = frames_of(&[&path], AssembleOptions::default());
    assert_eq!(frames.len(), 2);
    assert_eq!(p.count(ProblemKind::BadImage), 2);
}

#[test]
fn non_monotonic_timestamps_are_reported_in_linear_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("backwards.mcap");
    let good = jpeg(16, 16);
    let times = [0u64, 100, 200, 150, 300];
    let out: Vec<RawOut> = times
        .iter()
        .map(|ms| {
            let t = T0 + ms * MS;
            RawOut::valid(
                topics::IMAGE_COMPRESSED,
                WireEncoding::Json,
                t,
                &image(t, good.clone()),
            )
        })
        .collect();
    write_mcap(&path, None, &out);
    let (frames, p) = frames_of(&[&path], AssembleOptions::default());
    assert_eq!(frames.len(), 5, "delivered, not dropped");
    assert_eq!(p.count(ProblemKind::NonMonotonicTime), 1);
}

#[test]
fn start_end_every_and_topic_overrides_select_frames() {
    let opts = || AssembleOptions::default();
    let (all, _) = frames_of(&[&demo()], opts());
    let (window, _) = frames_of(
        &[&demo()],
        opts().with_range(
            Some(TimeBound::SecondsFromStart(10.0)),
            Some(TimeBound::SecondsFromStart(19.95)),
        ),
    );
    assert_eq!(window.len(), 100);
    assert_eq!(window[0].log_time_ns, T0 + 10_000 * MS);
    // Context frames reach back before the window's start.
    assert_eq!(window[0].context[0].log_time_ns, T0 + 8_000 * MS);
    let (absolute, _) = frames_of(
        &[&demo()],
        opts().with_range(Some(TimeBound::AbsoluteNs(T0 + 29_000 * MS)), None),
    );
    assert_eq!(absolute.len(), 10);
    let (every, _) = frames_of(&[&demo()], opts().with_every(7));
    assert_eq!(every.len(), 300usize.div_ceil(7));
    assert!(
        every
            .iter()
            .zip(all.iter().step_by(7))
            .all(|(a, b)| a.log_time_ns == b.log_time_ns)
    );
    // Overriding the image role with a topic that holds no image: no frames, and a clear problem.
    let bad = std::collections::BTreeMap::from([(Role::Image, "/robot/left/tip".to_string())]);
    let (none, p) = frames_of(&[&demo()], opts().with_topics(bad));
    assert!(none.is_empty());
    assert!(p.count(ProblemKind::MissingChannel) >= 1);
    assert!(TimeBound::parse("abc").is_err());
    assert_eq!(
        TimeBound::parse("1.5"),
        Ok(TimeBound::SecondsFromStart(1.5))
    );
}

#[test]
fn split_recordings_replay_as_one_timeline() {
    // Split the demo into two files at 15 s, as a recorder rotating its output would.
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let messages = common::decode_all(&demo());
    let split = T0 + 15_000 * MS;
    let to_out = |part: &dyn Fn(u64) -> bool| -> Vec<RawOut> {
        messages
            .iter()
            .filter(|(_, t, _)| part(*t))
            .map(|(topic, t, m)| {
                let topic: &'static str = Box::leak(topic.clone().into_boxed_str());
                let enc = if matches!(m, Message::JointState(_) | Message::Annotation(_)) {
                    WireEncoding::Json
                } else {
                    WireEncoding::Protobuf
                };
                RawOut::valid(topic, enc, *t, m)
            })
            .collect()
    };
    write_mcap(
        &a,
        Some(Some(mcap::Compression::Zstd)),
        &to_out(&|t| t < split),
    );
    write_mcap(
        &b,
        Some(Some(mcap::Compression::Lz4)),
        &to_out(&|t| t >= split),
    );
    // Given in either order, the files make one timeline.
    let (frames, problems) = frames_of(&[&b, &a], AssembleOptions::default());
    assert!(problems.is_empty(), "{problems:?}");
    assert_eq!(frames.len(), 300);
    assert_eq!(frames.iter().filter(|f| f.annotation.is_some()).count(), 30);
    assert!(
        frames
            .windows(2)
            .all(|w| w[0].log_time_ns < w[1].log_time_ns)
    );
    assert_eq!(frames[149].file, 1);
    assert_eq!(
        frames[150].file, 0,
        "the second half comes from the file given first"
    );
    // Context crosses the file boundary.
    assert_eq!(frames[160].context[0].log_time_ns, T0 + 14_000 * MS);
}

#[test]
fn lz4_uncompressed_and_unchunked_files_read_like_zstd() {
    let dir = tempfile::tempdir().unwrap();
    let good = jpeg(16, 16);
    let out: Vec<RawOut> = (0..5u64)
        .map(|k| {
            let t = T0 + k * 100 * MS;
            RawOut::valid(
                topics::IMAGE_COMPRESSED,
                WireEncoding::Ros2,
                t,
                &image(t, good.clone()),
            )
        })
        .collect();
    let layouts = [
        (Some(Some(mcap::Compression::Lz4)), ReadMode::Indexed),
        (Some(None), ReadMode::Indexed),
        (None, ReadMode::Linear),
    ];
    for (i, (layout, mode)) in layouts.into_iter().enumerate() {
        let path = dir.path().join(format!("{i}.mcap"));
        write_mcap(&path, layout, &out);
        let (frames, p) = frames_of(&[&path], AssembleOptions::default());
        assert_eq!(frames.len(), 5, "{layout:?}");
        assert_eq!(p.total(), p.count(ProblemKind::MissingChannel), "{p:?}");
        let file = esd_recording::source::McapFile::open(&path).unwrap();
        assert_eq!(
            Source::new(&file, ReadOptions::default()).mode(),
            mode,
            "{layout:?}"
        );
    }
}

#[test]
fn annotations_logged_after_the_selected_window_still_reach_their_frames() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("late.mcap");
    let good = jpeg(32, 24);
    let square = vec![[4.0, 4.0], [28.0, 4.0], [28.0, 20.0], [4.0, 20.0]];
    let mut out: Vec<RawOut> = (0..10u64)
        .map(|k| {
            let t = T0 + k * 100 * MS;
            RawOut::valid(
                topics::IMAGE_COMPRESSED,
                WireEncoding::Protobuf,
                t,
                &image(t, good.clone()),
            )
        })
        .collect();
    // The annotator publishes the annotation of the image at 400 ms two seconds later.
    let a = annotation(T0 + 400 * MS, vec![[5.0, 12.0], [27.0, 12.0]], square);
    out.push(RawOut::valid(
        topics::ANNOTATION,
        WireEncoding::Json,
        T0 + 2400 * MS,
        &a,
    ));
    write_mcap(&path, Some(Some(mcap::Compression::Zstd)), &out);
    let window = AssembleOptions::default().with_range(
        Some(TimeBound::SecondsFromStart(0.2)),
        Some(TimeBound::SecondsFromStart(0.5)),
    );
    let (frames, p) = frames_of(&[&path], window);
    assert_eq!(frames.len(), 4);
    let annotated: Vec<u64> = frames
        .iter()
        .filter(|f| f.annotation.is_some())
        .map(|f| (f.log_time_ns - T0) / MS)
        .collect();
    assert_eq!(annotated, vec![400], "{p:?}");
}

/// Rewrites `from` with the official Rust writer into many 4 KiB zstd chunks, each schema and
/// channel written once (in the chunk of its first message), the summary repeating them or not.
fn rewrite_with_summary(
    from: &Path,
    to: &Path,
    repeat_schemas: bool,
    repeat_channels: bool,
    indexes_and_statistics: bool,
) {
    let file = esd_recording::source::McapFile::open(from).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4096))
        .repeat_schemas(repeat_schemas)
        .repeat_channels(repeat_channels)
        .emit_message_indexes(indexes_and_statistics)
        .emit_statistics(indexes_and_statistics)
        .create(std::io::BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for (i, m) in Source::new(&file, ReadOptions::default()).enumerate() {
        let c = &m.channel;
        let id = match ids.get(&c.id) {
            Some(id) => *id,
            None => {
                let schema = w
                    .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)
                    .unwrap();
                let id = w
                    .add_channel(schema, &c.topic, &c.message_encoding, &Default::default())
                    .unwrap();
                *ids.entry(c.id).or_insert(id)
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: i as u32,
            log_time: m.log_time_ns,
            publish_time: m.log_time_ns,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
}

/// Bug caught (issue 11, defect 1): a summary without the schemas and channels (the spec makes
/// repeating them optional) left the indexed reader with no channel before its first chunk: no
/// role, 0 frames, exit code 0; one repeating channels without their schemas was refused and
/// read linearly with a problem. The channels are now taken from the chunks before roles are
/// assigned: the same roles, frames, counts and start time as the original, no problem.
#[test]
fn a_summary_without_schemas_or_channels_still_gives_every_role_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("original.mcap");
    common::synth(&original, &["--annotate-every", "0.5"]);
    let (frames, problems) = frames_of(&[&original], AssembleOptions::default());
    assert!(problems.is_empty(), "{problems:?}");
    let recording = Recording::open(&[&original]).unwrap();
    let roles = Frames::new(&recording, AssembleOptions::default())
        .roles()
        .clone();
    assert_eq!(
        roles.len(),
        Role::VARIANTS.len() - 1,
        "all but a GT map: {roles:?}"
    );
    let image_topic = topics::IMAGE_COMPRESSED.to_owned();
    for (repeat_schemas, repeat_channels, indexed) in [
        (false, false, true),
        (false, false, false),
        (false, true, true),
        (true, false, false),
    ] {
        let case = format!(
            "schemas {repeat_schemas}, channels {repeat_channels}, message indexes and statistics {indexed}"
        );
        let path = dir.path().join("rewritten.mcap");
        rewrite_with_summary(&original, &path, repeat_schemas, repeat_channels, indexed);
        let file = esd_recording::source::McapFile::open(&path).unwrap();
        let source = Source::new(&file, ReadOptions::default());
        assert_eq!(source.mode(), ReadMode::Indexed, "{case}");
        assert!(
            source.problems().is_empty(),
            "{case}: {:?}",
            source.problems()
        );
        let kinds: Vec<_> = source
            .channels()
            .iter()
            .map(|c| MessageKind::from_schema_name(&c.schema_name))
            .collect();
        assert_eq!(
            kinds.len(),
            7,
            "{case}: every channel known before any chunk is read"
        );
        assert!(kinds.iter().all(Option::is_some), "{case}: {kinds:?}");
        assert_eq!(
            source.start_time_ns(),
            Some(frames[0].log_time_ns),
            "{case}"
        );
        assert_eq!(
            source
                .topic_counts()
                .and_then(|c| c.get(&image_topic))
                .copied(),
            indexed.then_some(12),
            "{case}"
        );
        // Chunks filtered by channel (the image topic only) still deliver every image.
        let images = Source::new(
            &file,
            ReadOptions {
                topics: Some([image_topic.clone()].into()),
                ..ReadOptions::default()
            },
        )
        .count();
        assert_eq!(images, 12, "{case}");
        let recording = Recording::open(&[&path]).unwrap();
        let mut assembled = Frames::new(&recording, AssembleOptions::default());
        assert_eq!(assembled.roles(), &roles, "{case}");
        assert_eq!(assembled.expected_frames(), indexed.then_some(12), "{case}");
        let got: Vec<_> = assembled.by_ref().collect();
        assert!(
            assembled.problems().is_empty(),
            "{case}: {:?}",
            assembled.problems()
        );
        assert_eq!(got.len(), frames.len(), "{case}");
        for (a, b) in got.iter().zip(&frames) {
            assert_eq!(a.log_time_ns, b.log_time_ns, "{case}");
            assert_eq!(a.image, b.image, "{case}");
            assert_eq!(a.annotation, b.annotation, "{case}");
            assert_eq!(a.joints_right, b.joints_right, "{case}");
        }
    }
}
