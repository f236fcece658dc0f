//! `synth`: determinism, argument errors, and the consistency of kinematics with the images.

use crate::common;

use std::collections::BTreeMap;

use common::{bin, decode_all, sha256_hex, synth};
use esd_recording::messages::{ImagePayload, Message};
use esd_recording::profile::topics;

#[test]
fn same_seed_gives_identical_files_and_another_seed_another_scene() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a.mcap"),
        dir.path().join("b.mcap"),
        dir.path().join("c.mcap"),
    );
    synth(&a, &[]);
    synth(&b, &[]);
    synth(&c, &["--seed", "4"]);
    let (a, b, c) = (
        std::fs::read(a).unwrap(),
        std::fs::read(b).unwrap(),
        std::fs::read(c).unwrap(),
    );
    assert_eq!(a, b, "same seed, same bytes");
    assert_ne!(a, c);
    // Not only different bytes: a different annotation geometry.
    let first_annotation = |bytes: &[u8], name: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        decode_all(&path)
            .into_iter()
            .find_map(|(_, _, m)| match m {
                Message::Annotation(a) => Some(a),
                _ => None,
            })
            .expect("an annotation")
    };
    let (ann_a, ann_c) = (
        first_annotation(&a, "a2.mcap"),
        first_annotation(&c, "c2.mcap"),
    );
    assert_ne!(ann_a.trajectories, ann_c.trajectories);
}

#[test]
fn the_file_does_not_depend_on_the_number_of_workers() {
    // The bug: frames written in the order the workers finish them (or a worker's state leaking
    // into the next frame it renders), so the file changed with --workers. 30 frames over 1 and
    // 3 workers: the workers finish out of order.
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<Vec<u8>> = ["1", "3"]
        .iter()
        .map(|workers| {
            let path = dir.path().join(format!("w{workers}.mcap"));
            synth(&path, &["--frames", "30", "--workers", workers]);
            std::fs::read(path).unwrap()
        })
        .collect();
    assert!(
        files[0] == files[1],
        "--workers 1 and 3 wrote different files"
    );
}

#[test]
fn a_fixed_seed_still_gives_the_recording_of_the_grid_renderer() {
    // The bug: an unintended change of the frames (a change of the renderer, the surface grid or
    // the JPEG encoder) or of the order of the messages. The hashes were computed with the grid
    // renderer and jpeg-encoder JPEGs (issue #12 item 5), re-pinned when the bend threshold went
    // from 0.03 to 0.1 and the boundary was tabulated per frame:
    // `synth -o X --frames 24 --fps 2 --size 320x256 --seed 7 --encoding E`.
    // (They replace the per-pixel renderer's hashes of main at bcc5c42: the frames changed on
    // purpose; how far they may change is the PSNR test below.)
    let dir = tempfile::tempdir().unwrap();
    for (encoding, want) in [
        (
            "protobuf",
            "245be635ddd371dbc5776958e67b1104970f1b3b8b2e0e0f9d64401cf2ee0ab4",
        ),
        (
            "json",
            "a91fa10dc90e3483c638932d2b1b856112738a57e643d0ed55ad24630bade707",
        ),
        (
            "ros2",
            "4d806be081b02f1f922970d93d6514cda1382cc0fae70848004c3e44b78a6a35",
        ),
    ] {
        let path = dir.path().join(format!("{encoding}.mcap"));
        common::run_ok(bin().arg("synth").arg("-o").arg(&path).args([
            "--frames",
            "24",
            "--fps",
            "2",
            "--size",
            "320x256",
            "--seed",
            "7",
            "--encoding",
            encoding,
        ]));
        let got = sha256_hex(&std::fs::read(&path).unwrap());
        assert_eq!(got, want, "{encoding}");
    }
}

/// PSNR (dB, 0..255) of two RGB images of one size.
fn psnr(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let se: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    let mse = se / a.as_raw().len() as f64;
    10.0 * (255.0 * 255.0 / mse).log10()
}

#[test]
fn the_grid_renderer_looks_like_the_per_pixel_renderer() {
    // The bug: a cheaper renderer (the surface interpolated on its grid, skipped terms) that
    // changes the look. The fixture is the middle frame (t = 6 s) of `synth --frames 24 --fps 2
    // --size 320x256 --seed 7`, rendered (before JPEG) by the per-pixel renderer of main at
    // 5135c6f and saved as PNG.
    use esd_synth::{Scene, SceneConfig, render_frame};
    let reference =
        common::repo_root().join("tests/fixtures/synth/mid_320x256_seed7_per_pixel_renderer.png");
    let want = image::open(reference).unwrap().to_rgb8();
    let scene = Scene::new(SceneConfig {
        width: 320,
        height: 256,
        seed: 7,
        clip_duration_s: 10.0,
        duration_s: 12.0,
    });
    let (_, got) = render_frame(&scene, 6.0);
    // 51.7 dB with the grid renderer; 42.5 dB when no block is computed at every pixel (the
    // surface interpolated across the cut line, the layer edges and the vessels): 48 catches that.
    let db = psnr(&got, &want);
    assert!(
        db >= 48.0,
        "the middle frame is {db:.1} dB from the old renderer's"
    );
}

#[test]
fn bad_arguments_exit_2_with_a_message_and_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--size".into(), "0x0".into()], "positive"),
        (vec!["--size".into(), "12by4".into()], "WIDTHxHEIGHT"),
        (vec!["--fps".into(), "0".into()], "positive"),
        (vec!["--frames".into(), "0".into()], "frames"),
    ];
    for (args, expected) in cases {
        let o = bin()
            .arg("synth")
            .arg("-o")
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    let unwritable = dir.path().join("missing-folder").join("x.mcap");
    let o = bin()
        .arg("synth")
        .arg("-o")
        .arg(&unwritable)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
    let o = bin()
        .arg("synth")
        .arg("-o")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a folder as output");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "no partial file: {left:?}");
}

/// Projecting the recorded knife tip with the recorded camera model lands on the drawn knife.
#[test]
fn projected_knife_tip_lands_on_the_knife() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tip.mcap");
    common::run_ok(bin().arg("synth").arg("-o").arg(&path).args([
        "--frames", "60", "--size", "650x512", "--seed", "11", "--fps", "5",
    ]));
    let messages = decode_all(&path);
    let camera = messages
        .iter()
        .find_map(|(_, _, m)| match m {
            Message::CameraModel(c) => Some(c.clone()),
            _ => None,
        })
        .expect("a camera model");
    let tips: BTreeMap<u64, ([f64; 3], [f64; 4])> = messages
        .iter()
        .filter(|(t, ..)| t == topics::TIP_RIGHT)
        .map(|(_, time, m)| match m {
            Message::TipPose(p) => (*time, (p.position_m, p.orientation_xyzw)),
            _ => unreachable!(),
        })
        .collect();
    // The knife: a bright, unsaturated metal electrode at the tip, and behind it, along the
    // recorded instrument axis, a sheath darker than the tissue on either side of it.
    let luma = |img: &image::RgbImage, p: [f64; 2]| -> Option<(f64, u8, u8)> {
        let (x, y) = (p[0].floor() as i64, p[1].floor() as i64);
        (x >= 0 && y >= 0 && x < img.width() as i64 && y < img.height() as i64).then(|| {
            let [r, g, b] = img.get_pixel(x as u32, y as u32).0;
            let (max, min) = (r.max(g).max(b), r.min(g).min(b));
            (
                0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b),
                max,
                max - min,
            )
        })
    };
    let on_knife = |img: &image::RgbImage, p: [f64; 2], back: [f64; 2]| {
        let electrode = (-2..=2).any(|dy| {
            (-2..=2).any(|dx| {
                luma(img, [p[0] + f64::from(dx), p[1] + f64::from(dy)])
                    .is_some_and(|(_, max, sat)| max > 140 && sat < 25)
            })
        });
        let reach = 0.07 * f64::from(img.height());
        let at = |along: f64, across: f64| {
            luma(
                img,
                [
                    p[0] + back[0] * along - back[1] * across,
                    p[1] + back[1] * along + back[0] * across,
                ],
            )
            .map(|l| l.0)
        };
        let sheath = match (at(reach, 0.0), at(reach, reach), at(reach, -reach)) {
            (Some(s), Some(a), Some(b)) => s + 20.0 < a && s + 20.0 < b,
            _ => false,
        };
        electrode && sheath
    };
    let (mut on, mut shifted, mut frames) = (0, 0, 0);
    for (topic, time, m) in &messages {
        let Message::Image(img) = m else { continue };
        assert_eq!(topic, topics::IMAGE_COMPRESSED);
        let ImagePayload::Compressed { data, .. } = &img.payload else {
            panic!("synth writes JPEG")
        };
        let frame = image::load_from_memory(data).unwrap().to_rgb8();
        let (tip, q) = tips.get(time).expect("a tip pose at every frame time");
        let px = camera
            .project_to_image_px(*tip)
            .expect("in front of the camera");
        // The instrument axis is the pose's z axis; its image direction points back up the shaft.
        let [x, y, z, w] = *q;
        let axis = [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ];
        let behind = [
            tip[0] - 0.002 * axis[0],
            tip[1] - 0.002 * axis[1],
            tip[2] - 0.002 * axis[2],
        ];
        let pb = camera
            .project_to_image_px(behind)
            .expect("in front of the camera");
        let n = ((pb[0] - px[0]).powi(2) + (pb[1] - px[1]).powi(2)).sqrt();
        let back = [(pb[0] - px[0]) / n, (pb[1] - px[1]) / n];
        frames += 1;
        on += usize::from(on_knife(&frame, px, back));
        for offset in [[30.0, -25.0], [-30.0, 25.0], [0.0, -40.0]] {
            shifted += usize::from(on_knife(
                &frame,
                [px[0] + offset[0], px[1] + offset[1]],
                back,
            ));
        }
    }
    assert_eq!(frames, 60);
    assert!(on >= 57, "tip on the knife in {on}/60 frames");
    assert!(
        shifted <= 18,
        "a shifted point also passes in {shifted}/180 cases"
    );
}
