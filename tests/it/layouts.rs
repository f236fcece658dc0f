//! Every layout the official Python MCAP writer produces reads as the recording it was rewritten
//! from (tests/python/make_layouts.py: each writer option alone, and every combination with the
//! summary repeating neither schemas nor channels): the same messages per topic, the same frames
//! and roles, the same per-frame metrics, and no problem reported.
//!
//! Bug caught (issue 11, defect 1): with `repeat_schemas=False, repeat_channels=False` the
//! summary holds no schema or channel, the indexed reader knew no channel before reading a chunk,
//! no role was assigned and the replay had 0 frames with exit code 0; with `repeat_schemas=False`
//! alone the summary was refused (`mcap::Summary::read` wants every channel's schema) and the file
//! read linearly with a problem; without statistics the start time came from the annotations.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use strum::VariantArray as _;

use serde_json::Value;

use common::{bin, python_script, run_ok, sha256_hex};
use esd_core::annotation::DissectionAnnotation;
use esd_recording::assemble::{AssembleOptions, Frame, Frames, TimeBound};
use esd_recording::inspect::inspect;
use esd_recording::messages::{CameraModelMsg, ImageMsg, JointStateMsg, TipPoseMsg};
use esd_recording::profile::Role;
use esd_recording::source::{McapFile, ReadMode, ReadOptions, Source};
use esd_recording::stream::Recording;

/// Per topic: the log time and payload digest of every message, in order.
type Messages = BTreeMap<String, Vec<(u64, String)>>;

/// What the library's source reads from a file.
struct Read {
    indexed: bool,
    messages: Messages,
    start_time_ns: Option<u64>,
    topic_counts: Option<BTreeMap<String, u64>>,
    problems: String,
}

fn read(path: &Path) -> Read {
    let file = McapFile::open(path).unwrap();
    let mut source = Source::new(&file, ReadOptions::default());
    let mut messages = Messages::new();
    for m in source.by_ref() {
        messages
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time_ns, sha256_hex(&m.data)));
    }
    Read {
        indexed: source.mode() == ReadMode::Indexed,
        messages,
        start_time_ns: source.start_time_ns(),
        topic_counts: source.topic_counts().cloned(),
        problems: problems_text(source.problems()),
    }
}

fn problems_text(p: &esd_recording::source::problems::ProblemLog) -> String {
    p.first
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Everything a frame carries, comparable across files (channel ids differ between layouts).
#[derive(Debug, PartialEq)]
struct FrameView {
    index: u64,
    log_time_ns: u64,
    size_px: (u32, u32),
    image: Arc<ImageMsg>,
    context: Vec<(u64, Arc<ImageMsg>)>,
    joints: [Option<Arc<JointStateMsg>>; 2],
    tips: [Option<TipPoseMsg>; 2],
    camera: Option<Arc<CameraModelMsg>>,
    annotation: Option<Arc<DissectionAnnotation>>,
    gt_confidence: Option<Arc<ImageMsg>>,
}

impl FrameView {
    fn of(f: Frame) -> FrameView {
        FrameView {
            index: f.index,
            log_time_ns: f.log_time_ns,
            size_px: (f.width, f.height),
            image: f.image,
            context: f
                .context
                .into_iter()
                .map(|c| (c.log_time_ns, c.image))
                .collect(),
            joints: [f.joints_left, f.joints_right],
            tips: [f.tip_left, f.tip_right],
            camera: f.camera,
            annotation: f.annotation,
            gt_confidence: f.gt_confidence,
        }
    }
}

/// The frames assembled from a file, with its roles and what the summary promised.
#[derive(PartialEq)]
struct Assembled {
    roles: BTreeMap<Role, String>,
    expected_frames: Option<u64>,
    frames: Vec<FrameView>,
}

fn assemble(path: &Path, options: AssembleOptions) -> (Assembled, String) {
    let recording = Recording::open(&[path]).unwrap();
    let mut frames = Frames::new(&recording, options);
    let roles = frames.roles().clone();
    let expected_frames = frames.expected_frames();
    let views = frames.by_ref().map(FrameView::of).collect();
    let problems = problems_text(&frames.problems());
    (
        Assembled {
            roles,
            expected_frames,
            frames: views,
        },
        problems,
    )
}

/// Seconds 1.0 to 2.5 from the recording's start (times relative to the start time).
fn ranged() -> AssembleOptions {
    AssembleOptions::default().with_range(
        Some(TimeBound::SecondsFromStart(1.0)),
        Some(TimeBound::SecondsFromStart(2.5)),
    )
}

/// `inspect`'s report, less what depends on the layout (path, size, read mode, channel ids).
fn inspected(path: &Path) -> Value {
    let recording = Recording::open(&[path]).unwrap();
    let mut v = serde_json::to_value(inspect(&recording).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    for key in ["path", "size_bytes", "read_mode"] {
        o.remove(key);
    }
    let channels = o["channels"].as_array_mut().unwrap();
    for c in channels.iter_mut() {
        c.as_object_mut().unwrap().remove("id");
    }
    channels.sort_by_key(|c| c["topic"].as_str().unwrap().to_owned());
    v
}

/// `esd-replay eval --backend mock`: its per-frame metrics and the problems it counted.
fn eval(path: &Path, json: &Path) -> (Value, Value) {
    run_ok(
        bin()
            .arg("eval")
            .arg(path)
            .args(["--backend", "mock", "--workers", "1", "--json"])
            .arg(json),
    );
    let r: Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    (r["frames"].clone(), r["problems"].clone())
}

#[test]
fn every_layout_of_the_official_writer_reads_as_the_original() {
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("original.mcap");
    run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(&original)
            .args(["--frames", "40", "--size", "160x128", "--seed", "5"])
            .args(["--annotate-every", "0.5"]),
    );
    let out_dir = dir.path().join("layouts");
    let manifest: Value = serde_json::from_str(&python_script(
        "make_layouts.py",
        &[original.as_os_str(), out_dir.as_os_str()],
    ))
    .unwrap();

    // The original, as the official reader found it and as the library reads it.
    let official: Messages = manifest["topics"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(topic, v)| {
            let times = v["log_times_ns"].as_array().unwrap();
            let digests = v["sha256"].as_array().unwrap();
            let messages = times
                .iter()
                .zip(digests)
                .map(|(t, d)| (t.as_u64().unwrap(), d.as_str().unwrap().to_owned()))
                .collect();
            (topic.clone(), messages)
        })
        .collect();
    let base = read(&original);
    assert_eq!(
        base.messages, official,
        "the original reads as the official reader reads it"
    );
    assert_eq!(base.problems, "");
    let (frames, problems) = assemble(&original, AssembleOptions::default());
    assert_eq!(problems, "");
    assert_eq!(frames.frames.len(), 40);
    // Every role but an imported GT map (synth records none).
    assert_eq!(
        frames.roles.len(),
        Role::VARIANTS.len() - 1,
        "{:?}",
        frames.roles
    );
    assert!(!frames.roles.contains_key(&Role::GtConfidence));
    let annotated = frames
        .frames
        .iter()
        .filter(|f| f.annotation.is_some())
        .count();
    assert_eq!(annotated, 8);
    let (ranged_frames, _) = assemble(&original, ranged());
    assert_eq!(ranged_frames.frames.len(), 16);
    let report = inspected(&original);
    assert_eq!(report["problem_counts"], serde_json::json!({}));
    let (metrics, eval_problems) = eval(&original, &dir.path().join("original.json"));
    assert_eq!(metrics.as_array().unwrap().len(), 40);
    assert_eq!(eval_problems, serde_json::json!({}));

    let layouts = manifest["layouts"].as_array().unwrap();
    let mut failures: Vec<String> = Vec::new();
    for layout in layouts {
        let name = layout["name"].as_str().unwrap();
        let path = out_dir.join(layout["file"].as_str().unwrap());
        let statistics = layout["options"]["statistics"].as_bool().unwrap();
        let mut wrong: Vec<String> = Vec::new();
        let mut fail = |what: &str| wrong.push(what.to_owned());
        let r = read(&path);
        if r.messages != base.messages {
            fail("messages per topic differ");
        }
        if !r.problems.is_empty() {
            fail(&format!("reading problems: {}", r.problems));
        }
        // The start time from the summary of indexed files (its statistics or chunk index), and
        // the messages per topic from their statistics.
        if r.start_time_ns != base.start_time_ns.filter(|_| r.indexed) {
            fail(&format!("start time {:?}", r.start_time_ns));
        }
        let counts = base
            .topic_counts
            .clone()
            .filter(|_| r.indexed && statistics);
        if r.topic_counts != counts {
            fail(&format!("topic counts {:?}", r.topic_counts));
        }
        let (assembled, problems) = assemble(&path, AssembleOptions::default());
        if assembled.roles != frames.roles {
            fail(&format!("roles {:?}", assembled.roles));
        }
        if assembled.frames.len() != frames.frames.len() {
            fail(&format!("{} frames", assembled.frames.len()));
        } else if assembled.frames != frames.frames {
            fail("frames differ");
        }
        if assembled.expected_frames.is_some_and(|n| n != 40) {
            fail(&format!("expects {:?} frames", assembled.expected_frames));
        }
        if !problems.is_empty() {
            fail(&format!("assembly problems: {problems}"));
        }
        if assemble(&path, ranged()).0.frames != ranged_frames.frames {
            fail("frames 1.0 s to 2.5 s from the start differ");
        }
        if inspected(&path) != report {
            fail("inspect reports differently");
        }
        let (m, p) = eval(&path, &dir.path().join(format!("{name}.json")));
        if m != metrics {
            fail("per-frame metrics differ");
        }
        if p != eval_problems {
            fail(&format!("eval problems {p}"));
        }
        if !wrong.is_empty() {
            failures.push(format!("{name}: {}", wrong.join("; ")));
        }
    }
    println!(
        "{} layouts of the official Python writer checked",
        layouts.len()
    );
    assert!(layouts.len() >= 60, "only {} layouts", layouts.len());
    assert!(
        failures.is_empty(),
        "{} of {} layouts differ:\n{}",
        failures.len(),
        layouts.len(),
        failures.join("\n")
    );
}
