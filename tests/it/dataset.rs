//! `gt --export`, `export` (mmseg layout) and `import etsm`: files, values, and a round trip that
//! keeps the metrics.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{RawOut, bin, demo, run_ok, write_mcap};
use esd_core::annotation::DissectionAnnotation;
use esd_core::ground_truth::{GtOptions, confidence_map};
use esd_core::ground_truth::{GtSource, RenderOn, frame_ground_truth};
use esd_core::metrics::{confidence_errors, resample_by_arc_length, trajectory_metrics};
use esd_recording::assemble::{AssembleOptions, Frame, Frames};
use esd_recording::messages::{ImageMsg, ImagePayload, Message};
use esd_recording::profile::{WireEncoding, topics};
use esd_recording::stream::Recording;

fn frames(path: &Path) -> Vec<Frame> {
    let recording = Recording::open(&[path]).unwrap();
    Frames::new(&recording, AssembleOptions::default()).collect()
}

fn annotated(path: &Path) -> BTreeMap<u64, Frame> {
    frames(path)
        .into_iter()
        .filter(|f| f.annotation.is_some())
        .map(|f| (f.log_time_ns, f))
        .collect()
}

#[test]
fn gt_export_writes_one_exact_8_bit_map_per_annotated_frame() {
    let dir = tempfile::tempdir().unwrap();
    run_ok(bin().arg("gt").arg(demo()).arg("--export").arg(dir.path()));
    let expected = annotated(&demo());
    let written: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(written.len(), expected.len());
    assert_eq!(expected.len(), 30);
    for (t, f) in expected.iter().step_by(7) {
        let png = image::open(dir.path().join(format!("{t}.png"))).unwrap();
        let png = png.as_luma8().expect("8-bit grayscale");
        assert_eq!(png.dimensions(), (650, 512));
        let map = confidence_map(
            f.annotation.as_ref().unwrap(),
            650,
            512,
            &GtOptions::default(),
        );
        assert_eq!(png.as_raw(), &map.to_u8(), "round(255 C) at {t}");
        assert!(png.as_raw().contains(&255) && png.as_raw().contains(&0));
    }
    let small = tempfile::tempdir().unwrap();
    run_ok(
        bin()
            .arg("gt")
            .arg(demo())
            .arg("--export")
            .arg(small.path())
            .args(["--resolution", "224x224", "--every", "20"]),
    );
    let pngs: Vec<_> = std::fs::read_dir(small.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    // Frames 0, 20, ... 280 of which those at whole seconds are annotated: 0, 20 (2 s), 40 (4 s) ...
    assert_eq!(pngs.len(), 15);
    assert_eq!(image::image_dimensions(&pngs[0]).unwrap(), (224, 224));
}

#[test]
fn export_then_import_keeps_images_maps_annotations_and_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mmseg");
    run_ok(bin().arg("export").arg(demo()).arg("--out").arg(&out));
    // The mmseg layout: same NAME in images/ and annotations/, grayscale maps.
    let names = |sub: &str, split: &str| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(out.join(sub).join(split))
            .unwrap()
            .map(|e| {
                e.unwrap()
                    .path()
                    .file_stem()
                    .unwrap()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        names("images", "training"),
        names("annotations", "training")
    );
    assert_eq!(
        names("images", "validation"),
        names("annotations", "validation")
    );
    assert_eq!(names("images", "training").len(), 20);
    assert!(
        names("images", "validation")
            .iter()
            .all(|n| n.starts_with("synth_0007-clip_0002")),
        "the last clip is held out"
    );
    let entries: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trajectories.json")).unwrap()).unwrap();
    assert_eq!(entries.as_object().unwrap().len(), 30);
    let first = entries.as_object().unwrap().values().next().unwrap();
    assert_eq!(first["resampled"][0].as_array().unwrap().len(), 6);

    let imported = dir.path().join("imported.mcap");
    run_ok(
        bin()
            .args(["import", "etsm"])
            .arg(&out)
            .arg("-o")
            .arg(&imported),
    );
    let original = annotated(&demo());
    let back = annotated(&imported);
    assert_eq!(back.len(), original.len());
    let gt = GtOptions::default();
    for ((t, a), (t2, b)) in original.iter().zip(&back) {
        assert_eq!(t, t2);
        // The recorded JPEG bytes travel unchanged.
        assert_eq!(a.image.payload, b.image.payload);
        let (ann_a, ann_b) = (
            a.annotation.as_ref().unwrap(),
            b.annotation.as_ref().unwrap(),
        );
        // The imported GT map is the exported PNG.
        let ImagePayload::Raw {
            data,
            width,
            height,
            encoding,
            ..
        } = &b.gt_confidence.as_ref().expect("a GT map").payload
        else {
            panic!("GT maps are mono8 raw images")
        };
        assert_eq!((encoding.as_str(), *width, *height), ("mono8", 650, 512));
        let orig_map = confidence_map(ann_a, 650, 512, &gt);
        assert_eq!(data, &orig_map.to_u8());

        // Metrics of one fixed prediction against the original and the imported ground truth.
        let pred: Vec<[f64; 2]> = resample_by_arc_length(&ann_a.trajectories[0], 6)
            .iter()
            .map(|p| [p[0] + 7.0, p[1] - 3.0])
            .collect();
        let m_a = trajectory_metrics(&pred, &ann_a.trajectories, 650, 512).unwrap();
        let m_b = trajectory_metrics(&pred, &ann_b.trajectories, 650, 512).unwrap();
        assert_eq!(
            serde_json::to_value(&m_a).unwrap(),
            serde_json::to_value(&m_b).unwrap()
        );
        let pred_map: Vec<f32> = (0..224 * 224)
            .map(|i| ((i % 224) as f32 * 1.1) % 255.0)
            .collect();
        let c_a = confidence_errors(
            &pred_map,
            224,
            224,
            255.0,
            &confidence_map(ann_a, 224, 224, &gt),
        )
        .unwrap();
        let c_b = confidence_errors(
            &pred_map,
            224,
            224,
            255.0,
            &confidence_map(ann_b, 224, 224, &gt),
        )
        .unwrap();
        assert_eq!(
            serde_json::to_value(c_a).unwrap(),
            serde_json::to_value(c_b).unwrap()
        );

        // Without the polygons, the recorded (imported) map is the ground truth: the same map up
        // to the 8-bit rounding, so the metrics agree within half a level.
        let (recorded, source) = frame_ground_truth(
            None,
            || b.gt_confidence.as_deref().and_then(|m| m.to_rgb().ok()),
            650,
            512,
            &gt,
            RenderOn::AllCores,
        )
        .expect("a recorded map");
        assert_eq!(source, GtSource::Recorded);
        let (rendered, source) = frame_ground_truth(
            b.annotation.as_deref(),
            || b.gt_confidence.as_deref().and_then(|m| m.to_rgb().ok()),
            650,
            512,
            &gt,
            RenderOn::ThisThread,
        )
        .unwrap();
        assert_eq!(source, GtSource::Annotation);
        assert!(
            recorded
                .values
                .iter()
                .zip(&rendered.values)
                .all(|(x, y)| (x - y).abs() <= 0.5 / 255.0 + 1e-6)
        );
        let full: Vec<f32> = (0..650 * 512)
            .map(|i| ((i % 650) as f32 * 0.37) % 255.0)
            .collect();
        let e_rec = confidence_errors(&full, 650, 512, 255.0, &recorded).unwrap();
        let e_ann = confidence_errors(&full, 650, 512, 255.0, &rendered).unwrap();
        assert!(
            (e_rec.mae - e_ann.mae).abs() <= 0.5,
            "{} vs {}",
            e_rec.mae,
            e_ann.mae
        );
    }
}

#[test]
fn bad_annotations_give_a_per_frame_report_and_no_nan() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let t0 = esd_synth::START_TIME_NS;
    let img = image::RgbImage::from_pixel(64, 48, image::Rgb([180, 90, 80]));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut jpeg)
        .encode_image(&img)
        .unwrap();
    type Lines = Vec<Vec<[f64; 2]>>;
    let cases: Vec<(Lines, Lines)> = vec![
        (
            vec![vec![[5.0, 5.0], [50.0, 40.0]]],
            vec![vec![[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]]],
        ), // degenerate polygon
        (
            vec![vec![[60.0, 2.0], [62.0, 4.0]]],
            vec![vec![[5.0, 20.0], [30.0, 20.0], [30.0, 40.0], [5.0, 40.0]]],
        ), // outside its margin
        (vec![], vec![]), // empty lists
        (
            vec![vec![[f64::NAN, 3.0], [9.0, 9.0]]],
            vec![vec![[1.0, 1.0], [60.0, 1.0], [60.0, 40.0]]],
        ), // NaN
    ];
    let mut out = Vec::new();
    for (i, (trajectories, safety_margins)) in cases.into_iter().enumerate() {
        let t = t0 + i as u64 * 1_000_000_000;
        let image = Message::Image(ImageMsg {
            stamp_ns: t,
            frame_id: "cam".into(),
            payload: ImagePayload::Compressed {
                format: "jpeg".into(),
                data: jpeg.clone(),
            },
        });
        out.push(RawOut::valid(
            topics::IMAGE_COMPRESSED,
            WireEncoding::Protobuf,
            t,
            &image,
        ));
        let ann = DissectionAnnotation {
            image_timestamp_ns: t,
            image_width: 64,
            image_height: 48,
            trajectories,
            safety_margins,
            clip: None,
        };
        // NaN is not JSON: write it as the null a careless exporter might produce, then fix by hand.
        let mut data =
            esd_recording::codec::encode(&Message::Annotation(ann.clone()), WireEncoding::Json)
                .unwrap_or_else(|_| b"{}".to_vec());
        if ann.trajectories.first().is_some_and(|t| t[0][0].is_nan()) {
            data = String::from_utf8(data)
                .unwrap()
                .replace("null", "1e999")
                .into_bytes();
        }
        out.push(RawOut {
            topic: topics::ANNOTATION,
            kind: esd_recording::codec::MessageKind::Annotation,
            encoding: WireEncoding::Json,
            log_time_ns: t,
            data,
        });
    }
    write_mcap(&path, Some(Some(mcap::Compression::Zstd)), &out);
    let export = dir.path().join("gt");
    let o = run_ok(bin().arg("gt").arg(&path).arg("--export").arg(&export));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("BadAnnotation"), "{stderr}");
    for needle in ["degenerate", "outside", "no trajectory"] {
        assert!(stderr.to_lowercase().contains(needle), "{needle}: {stderr}");
    }
    let maps: Vec<_> = std::fs::read_dir(&export)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(maps.len() >= 3, "{maps:?}");
    let recording = Recording::open(&[&path]).unwrap();
    for f in Frames::new(&recording, AssembleOptions::default()) {
        if let Some(a) = &f.annotation {
            let map = confidence_map(a, 64, 48, &GtOptions::default());
            assert!(
                map.values
                    .iter()
                    .all(|v| v.is_finite() && (0.0..=1.0).contains(v))
            );
        }
    }
}
