//! The library entry points a caller can reach, on arbitrary inputs (issue #16): opening and
//! reading recordings (arbitrary bytes, mutations of a valid MCAP), the ground truth and the
//! annotation checks on hostile annotations (NaN, infinite, huge, empty), and model cards on
//! arbitrary JSON. Each gives a value or an error, never a panic (a panic fails the property).

use std::path::PathBuf;

use esd_core::annotation::{DissectionAnnotation, validate};
use esd_core::ground_truth::{self, GtOptions};
use esd_model::card::ModelCard;
use esd_recording::assemble::{AssembleOptions, Frames};
use esd_recording::source::problems::{ProblemKind, ProblemLog};
use esd_recording::stream::Recording;
use proptest::prelude::*;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(name)
}

/// Opens `bytes` as a recording and reads every frame (errors are fine).
fn read_all(bytes: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("input.mcap");
    std::fs::write(&path, bytes).unwrap();
    let Ok(recording) = Recording::open(&[&path]) else {
        return;
    };
    let frames = Frames::new(&recording, AssembleOptions::default());
    let _ = frames.check_selection();
    let _ = frames.span_ns();
    for frame in frames {
        let _ = frame.annotation;
    }
}

/// A coordinate: ordinary, or one a damaged annotation may hold.
fn arb_coord() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..80.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
    ]
}

fn arb_polylines() -> impl Strategy<Value = Vec<Vec<[f64; 2]>>> {
    prop::collection::vec(
        prop::collection::vec([arb_coord(), arb_coord()], 0..6),
        0..3,
    )
}

fn arb_annotation() -> impl Strategy<Value = DissectionAnnotation> {
    (0u32..48, 0u32..48, arb_polylines(), arb_polylines()).prop_map(
        |(image_width, image_height, trajectories, safety_margins)| DissectionAnnotation {
            image_timestamp_ns: 0,
            image_width,
            image_height,
            trajectories,
            safety_margins,
            clip: None,
        },
    )
}

/// A JSON value of any type.
fn arb_json() -> impl Strategy<Value = serde_json::Value> {
    use serde_json::{Value, json};
    prop_oneof![
        // edge values that parse but a card must refuse (a 0 x 0 input, a zero or negative scale)
        prop::sample::select(vec![
            json!(0),
            json!(-1.0),
            json!(0.0),
            json!(1e300),
            json!([])
        ]),
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(|v| json!(v)),
        prop_oneof![
            Just(0.0),
            Just(-1.0),
            Just(1e300),
            Just(1e-300),
            any::<f64>()
        ]
        .prop_map(|v| json!(v)),
        prop::collection::vec(any::<char>(), 0..=8)
            .prop_map(|chars| Value::String(chars.into_iter().collect())),
        prop::collection::vec(-2.0..2.0f64, 0..5).prop_map(|v| json!(v)),
        Just(json!({})),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Bug caught: a reader that indexes or allocates from unchecked header fields panics on
    /// a file that is not MCAP (or starts like one).
    #[test]
    fn arbitrary_bytes_open_and_read_without_panic(
        prefix in prop_oneof![Just(b"\x89MCAP0\r\n".to_vec()), Just(Vec::new())],
        bytes in prop::collection::vec(any::<u8>(), 0..512),
    ) {
        read_all(&[prefix, bytes].concat());
    }

    /// Bug caught: a damaged record (a flipped length, a cut chunk) in a real MCAP panics the
    /// reader or the frame assembly.
    #[test]
    fn mutated_mcap_reads_without_panic(
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = std::fs::read(fixture("tests/fixtures/json.mcap")).unwrap();
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        read_all(&bytes);
    }

    /// Bug caught: a NaN, infinite or degenerate polygon, or a 0 x 0 frame, panics the ground
    /// truth (a division, an index, a cast) or the annotation checks.
    #[test]
    fn ground_truth_of_hostile_annotations_does_not_panic(
        ann in arb_annotation(),
        kappa in prop_oneof![Just(f64::NAN), Just(0.0), Just(1e300), 0.1..5.0f64],
        (w, h) in (0u32..40, 0u32..40),
    ) {
        let _ = validate(&ann);
        let map = ground_truth::confidence_map(&ann, w, h, &GtOptions::default().with_kappa(kappa));
        prop_assert_eq!(map.values.len(), (w * h) as usize);
        let _ = ann.scaled_to(w, h);
    }

    /// Bug caught: a card with a field of the wrong type or value (0 x 0 input, a negative
    /// scale, NaN normalisation) panics instead of being refused with the card's path.
    #[test]
    fn model_cards_of_arbitrary_json_load_or_are_refused(
        field in prop::sample::select(vec![
            "name", "task", "input", "output", "height", "width", "normalization", "scale",
            "frames", "points", "mean", "std",
        ]),
        value in arb_json(),
        garbage in prop::collection::vec(any::<u8>(), 0..64),
        raw in prop::bool::weighted(0.2),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("card.json");
        let text = std::fs::read_to_string(fixture("tests/fixtures/onnx/tiny_confidence.json")).unwrap();
        let mut card: serde_json::Value = serde_json::from_str(&text).unwrap();
        match field {
            "mean" | "std" => card["normalization"][field] = value,
            _ => card[field] = value,
        }
        if raw {
            std::fs::write(&path, &garbage).unwrap();
        } else {
            std::fs::write(&path, card.to_string()).unwrap();
        }
        if let Err(e) = ModelCard::load(&path) {
            prop_assert!(e.to_string().contains("card.json"), "{e}");
        }
    }
}

/// Bugs caught: a card value out of range (a 0 x 0 input, a zero or negative scale, a zero std, a
/// zero normalisation scale, which maps every pixel to one value) loaded, or refused without
/// naming the field and why (serde's own errors of the task-tagged card name no field), or
/// without the card's path. Every numeric field of both card kinds, every edge value.
#[test]
fn every_out_of_range_card_value_is_refused_naming_its_field_and_why() {
    use serde_json::json;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("card.json");
    let mut checked = 0;
    for card_name in ["tiny_confidence.json", "tiny_trajectory.json"] {
        let text =
            std::fs::read_to_string(fixture(&format!("tests/fixtures/onnx/{card_name}"))).unwrap();
        let original: serde_json::Value = serde_json::from_str(&text).unwrap();
        for field in [
            "height",
            "width",
            "scale",
            "frames",
            "points",
            "frame_interval_s",
            "normalization.scale",
            "normalization.std",
        ] {
            for value in [
                json!(0),
                json!(-1),
                json!(0.0),
                json!(-2.5),
                json!(1e300),
                json!([0.0, 0.0, 0.0]),
            ] {
                let mut card = original.clone();
                match field.split_once('.') {
                    Some((a, b)) => card[a][b] = value.clone(),
                    None if card.get(field).is_some() => card[field] = value.clone(),
                    None => continue,
                }
                // What the refusal must say: the range for a number of the field's type, else
                // the type; `None`: the value is valid (a 1e300 s frame interval is positive).
                let integer = ["height", "width", "frames", "points"].contains(&field);
                let f32_field = ["scale", "normalization.scale"].contains(&field);
                let why = match (field, &value) {
                    ("normalization.std", v) if v.is_array() => {
                        Some("must hold 3 positive numbers")
                    }
                    ("normalization.std", _) => Some("invalid type"),
                    (_, v) if v.is_array() => Some("invalid type"),
                    _ if integer && value == json!(0) => Some("must be at least 1"),
                    _ if integer => Some("invalid"),
                    ("frame_interval_s", v) if v.as_f64() == Some(1e300) => None,
                    // 1e300 is +inf as an f32
                    _ if f32_field || field == "frame_interval_s" => {
                        Some("must be a positive number")
                    }
                    _ => unreachable!("{field}"),
                };
                std::fs::write(&path, card.to_string()).unwrap();
                let refusal = ModelCard::load(&path).err().map(|e| e.to_string());
                match (why, refusal) {
                    (None, None) => {}
                    (None, Some(e)) => panic!("{card_name} {field}={value}: refused: {e}"),
                    (Some(why), None) => panic!("{card_name} {field}={value}: loaded ({why})"),
                    (Some(why), Some(e)) => {
                        assert!(e.contains("card.json"), "{field}={value}: {e}");
                        assert!(e.contains(field), "{field}={value}: names no field: {e}");
                        assert!(e.contains(why), "{field}={value}: not {why:?}: {e}");
                    }
                }
                checked += 1;
            }
        }
    }
    // 5 fields of the confidence card, 7 of the trajectory card
    assert_eq!(
        checked,
        (5 + 7) * 6,
        "every field of each card, every value"
    );
}

/// What reading a damaged recording gave: refused on opening (the message), or read to the end
/// (the frames assembled and the problems recorded).
enum Outcome {
    Refused(String),
    Read { frames: usize, problems: ProblemLog },
}

/// Opens `bytes` as `input.mcap` and assembles every frame.
fn read_outcome(bytes: &[u8]) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("input.mcap");
    std::fs::write(&path, bytes).unwrap();
    let recording = match Recording::open(&[&path]) {
        Ok(r) => r,
        Err(e) => return Outcome::Refused(e.to_string()),
    };
    let mut frames = Frames::new(&recording, AssembleOptions::default());
    let _ = frames.check_selection();
    let n = frames.by_ref().count();
    Outcome::Read {
        frames: n,
        problems: frames.problems(),
    }
}

/// The problems only a message decoder (or the image and annotation checks after it) records:
/// a flip that reached them.
const DECODER_PROBLEMS: &[ProblemKind] = &[
    ProblemKind::DecodeFailed,
    ProblemKind::BadImage,
    ProblemKind::BadAnnotation,
];

/// Mutated copies of the unchunked fixture read in this test.
const FLIP_RUNS: usize = 300;

/// `json_unchunked.mcap` (no chunks, no compression, no data CRC) with its summary CRC zeroed
/// too ("not computed"): nothing checks a flipped byte before the reader and the decoders do.
fn unchunked_without_crcs() -> Vec<u8> {
    let mut bytes = std::fs::read(fixture("tests/fixtures/json_unchunked.mcap")).unwrap();
    // ... Footer (opcode 0x02, length 20: summary start, summary offset start, summary CRC)
    // then the magic (8 bytes).
    let footer = bytes.len() - 8 - 29;
    assert_eq!(bytes[footer], 0x02, "the footer record");
    assert_eq!(&bytes[footer + 1..footer + 9], &20u64.to_le_bytes());
    bytes[footer + 25..footer + 29].fill(0);
    bytes
}

/// Bugs caught: a message decoder (JSON payloads; image, joint, tip, camera and annotation
/// messages) or the frame assembly that panics on a damaged message, a refusal that does not
/// name the file, and frames lost without a recorded problem. The flipped bytes land in an
/// uncompressed, unchunked file without CRCs, so most of them reach the decoders (in the zstd
/// chunks of `json.mcap`, checked by CRC, nearly every flip is refused before any decoder runs);
/// the share that did is asserted, so a reader that stopped at the first damaged record, or
/// decoders that stopped recording their problems, fail it too.
#[test]
fn flipped_bytes_of_an_unchunked_mcap_reach_the_decoders_without_panic() {
    flip_and_read(&unchunked_without_crcs());
}

/// Reads [`FLIP_RUNS`] copies of `clean` with 1 to 4 bytes flipped; fails on a panic, a refusal
/// that does not name the file, frames lost without a problem, or too few copies whose damage
/// reached the message decoders.
fn flip_and_read(clean: &[u8]) {
    use rand::{Rng, SeedableRng};
    let Outcome::Read {
        frames: clean_frames,
        problems,
    } = read_outcome(clean)
    else {
        panic!("the clean fixture is refused")
    };
    assert!(clean_frames > 0);
    assert!(problems.is_empty(), "{problems:?}");

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26);
    let (mut refused, mut reached, mut lost_frames) = (0, 0, 0);
    let mut failures = Vec::new();
    for _ in 0..FLIP_RUNS {
        let mut bytes = clean.to_vec();
        let flips: Vec<(usize, u8)> = (0..rng.random_range(1..=4))
            .map(|_| {
                (
                    rng.random_range(0..bytes.len()),
                    rng.random_range(1..=255u8),
                )
            })
            .collect();
        for &(at, x) in &flips {
            bytes[at] ^= x;
        }
        let outcome = std::panic::catch_unwind(|| read_outcome(&bytes));
        match outcome {
            Err(_) => failures.push(format!("{flips:?}: panicked")),
            Ok(Outcome::Refused(e)) => {
                refused += 1;
                if !e.contains("input.mcap") {
                    failures.push(format!("{flips:?}: refused without naming the file: {e}"));
                }
            }
            Ok(Outcome::Read { frames, problems }) => {
                if frames > 0 && DECODER_PROBLEMS.iter().any(|k| problems.count(*k) > 0) {
                    reached += 1;
                }
                if frames < clean_frames {
                    lost_frames += 1;
                    if problems.is_empty() {
                        failures.push(format!(
                            "{flips:?}: {frames} of {clean_frames} frames, no problem recorded"
                        ));
                    }
                }
            }
        }
    }
    println!(
        "{FLIP_RUNS} mutated copies: {refused} refused, {reached} decoded frames and recorded a \
         decoder's problem, {lost_frames} lost frames"
    );
    assert!(
        failures.is_empty(),
        "{} of {FLIP_RUNS} mutated copies (flips as (offset, xor)):\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        reached * 3 >= FLIP_RUNS,
        "only {reached} of {FLIP_RUNS} mutated copies decoded frames and recorded a decoder's \
         problem: the flips did not reach the message decoders"
    );
}
