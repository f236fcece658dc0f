//! Ground-truth confidence maps: the fast generator against the brute-force oracle, the
//! properties of docs/design.md#ground-truth, hand-computed values, and bad annotations.

use esd_core::annotation::{AnnotationProblem, DissectionAnnotation, PointPx, Shape, validate};
use esd_core::ground_truth::{self, ConfidenceGenerator, ConfidenceMap, GtOptions, oracle};
use proptest::prelude::*;

fn ann(
    w: u32,
    h: u32,
    trajectories: Vec<Vec<PointPx>>,
    margins: Vec<Vec<PointPx>>,
) -> DissectionAnnotation {
    DissectionAnnotation {
        image_timestamp_ns: 1,
        image_width: w,
        image_height: h,
        trajectories,
        safety_margins: margins,
        clip: None,
    }
}

/// Even-odd point-in-polygon written independently of the library (winding of crossings to the
/// right, half-open in y).
fn inside(poly: &[PointPx], p: PointPx) -> bool {
    let n = poly.len();
    let mut c = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] <= p[1] && p[1] < b[1]) || (b[1] <= p[1] && p[1] < a[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                c = !c;
            }
        }
    }
    c
}

/// Distance from `p` to the closest edge of any polygon.
fn dist_to_edges(polys: &[Vec<PointPx>], p: PointPx) -> f64 {
    let mut best = f64::INFINITY;
    for poly in polys {
        let n = poly.len();
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let dd = d[0] * d[0] + d[1] * d[1];
            let t = if dd > 0.0 {
                (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / dd).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + t * d[0] - p[0], a[1] + t * d[1] - p[1]];
            best = best.min((q[0] * q[0] + q[1] * q[1]).sqrt());
        }
    }
    best
}

fn centre(x: u32, y: u32) -> PointPx {
    [f64::from(x) + 0.5, f64::from(y) + 0.5]
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

fn max_level_diff(a: &ConfidenceMap, b: &ConfidenceMap) -> u8 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.to_u8()
        .iter()
        .zip(b.to_u8())
        .map(|(x, y)| x.abs_diff(y))
        .max()
        .unwrap_or(0)
}

fn assert_well_formed(map: &ConfidenceMap) {
    assert_eq!(map.values.len(), map.width as usize * map.height as usize);
    for (i, v) in map.values.iter().enumerate() {
        assert!(
            v.is_finite() && (0.0..=1.0).contains(v),
            "value {v} at index {i}"
        );
    }
}

// ---------------------------------------------------------------- strategies

/// A coordinate in [lo, hi), optionally snapped to a multiple of 0.5 so that pixel centres fall
/// exactly on segments and distances tie exactly.
fn coord(lo: f64, hi: f64, snap: bool) -> impl Strategy<Value = f64> {
    (lo..hi).prop_map(move |v| if snap { (v * 2.0).round() / 2.0 } else { v })
}

fn point(w: f64, h: f64, snap: bool) -> impl Strategy<Value = PointPx> {
    (coord(-4.0, w + 4.0, snap), coord(-4.0, h + 4.0, snap)).prop_map(|(x, y)| [x, y])
}

/// A star-shaped (simple) polygon around a centre, or an arbitrary vertex list (often
/// self-intersecting).
fn polygon(w: f64, h: f64, snap: bool) -> impl Strategy<Value = Vec<PointPx>> {
    let star = (
        coord(0.2 * w, 0.8 * w, snap),
        coord(0.2 * h, 0.8 * h, snap),
        prop::collection::vec((0.0..1.0f64, 4.0..(0.6 * w.max(h))), 3..=12),
    )
        .prop_map(move |(cx, cy, spokes)| {
            let n = spokes.len() as f64;
            let snapf = |v: f64| if snap { (v * 2.0).round() / 2.0 } else { v };
            spokes
                .iter()
                .enumerate()
                .map(|(i, (jit, r))| {
                    let th = std::f64::consts::TAU * (i as f64 + 0.8 * jit) / n;
                    [snapf(cx + r * th.cos()), snapf(cy + r * th.sin())]
                })
                .collect::<Vec<_>>()
        });
    let wild = prop::collection::vec(point(w, h, snap), 3..=8);
    prop_oneof![3 => star, 1 => wild]
}

prop_compose! {
    fn annotation_with(snap: Option<bool>)(w in 40u32..=96, h in 32u32..=80,
        snap in snap.map_or_else(|| any::<bool>().boxed(), |s| Just(s).boxed()))
        (trajs in prop::collection::vec(
            prop::collection::vec(point(f64::from(w), f64::from(h), snap), 2..=6), 1..=2),
         margins in prop::collection::vec(polygon(f64::from(w), f64::from(h), snap), 1..=2),
         w in Just(w), h in Just(h))
        -> DissectionAnnotation {
        ann(w, h, trajs, margins)
    }
}

/// Random annotations, half of them on a half-pixel lattice (exact ties, centres on segments).
fn arb_annotation() -> impl Strategy<Value = DissectionAnnotation> {
    annotation_with(None)
}

fn arb_kappa() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(2.0),
        Just(1.0),
        Just(1.5),
        Just(3.0),
        Just(f64::INFINITY)
    ]
}

// ---------------------------------------------------------------- properties

proptest! {
    // 256 cases unless PROPTEST_CASES says otherwise
    #![proptest_config(ProptestConfig::default())]

    /// The fast generator gives the oracle's 8-bit map (within one level), and both maps are
    /// in [0, 1], finite, and 0 outside every margin polygon.
    #[test]
    fn fast_matches_oracle_and_is_zero_outside(a in arb_annotation(), kappa in arb_kappa()) {
        let opts = GtOptions::default().with_kappa(kappa);
        let fast = ground_truth::confidence_map(&a, a.image_width, a.image_height, &opts);
        let slow = oracle::confidence_map(&a, a.image_width, a.image_height, &opts);
        assert_well_formed(&fast);
        assert_well_formed(&slow);
        let diff = max_level_diff(&fast, &slow);
        prop_assert!(diff <= 1, "fast and oracle differ by {} levels", diff);
        for y in 0..a.image_height {
            for x in 0..a.image_width {
                let p = centre(x, y);
                // (a centre on an edge may round either way; its value is ~0 anyway)
                if !a.safety_margins.iter().any(|m| inside(m, p))
                    && dist_to_edges(&a.safety_margins, p) > 1e-9
                {
                    prop_assert_eq!(fast.get(x, y), 0.0, "({}, {}) outside but nonzero", x, y);
                    prop_assert_eq!(slow.get(x, y), 0.0);
                }
            }
        }
    }

    /// Rendering bands of rows gives the rows of the whole map.
    #[test]
    fn row_bands_equal_the_whole_map(a in arb_annotation(), cut in 0.0..1.0f64) {
        let opts = GtOptions::default();
        let (w, h) = (a.image_width, a.image_height);
        let g = ConfidenceGenerator::new(&a, w, h, &opts);
        let whole = g.render();
        let k = ((f64::from(h) * cut) as u32).min(h);
        let mut top = vec![f32::NAN; (k * w) as usize];
        let mut bottom = vec![f32::NAN; ((h - k) * w) as usize];
        g.render_rows(0..k, &mut top).unwrap();
        ground_truth::confidence_map_rows(&a, w, h, &opts, k..h, &mut bottom).unwrap();
        top.extend(bottom);
        prop_assert_eq!(top, whole.values);
    }

    /// A pixel centre exactly on a trajectory segment, inside the area and off the margin, is 1.
    #[test]
    fn one_on_the_trajectory(
        w in 40u32..=96, h in 32u32..=80,
        cells in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64), 2..=5),
        horizontal in any::<bool>(),
    ) {
        // vertices at pixel centres, inside a margin that covers the image
        let pts: Vec<PointPx> = cells
            .iter()
            .map(|(u, v)| {
                let x = 4 + (u * f64::from(w - 8)) as u32;
                let y = 4 + (v * f64::from(h - 8)) as u32;
                centre(x, y)
            })
            .collect();
        let pts = if horizontal {
            // an axis-aligned polyline: every pixel centre along it is on the trajectory
            let y = pts[0][1];
            pts.iter().map(|p| [p[0], y]).collect()
        } else {
            pts
        };
        let (wf, hf) = (f64::from(w), f64::from(h));
        let margin = vec![[1.0, 1.0], [wf - 1.0, 1.0], [wf - 1.0, hf - 1.0], [1.0, hf - 1.0]];
        let a = ann(w, h, vec![pts.clone()], vec![margin]);
        let map = ground_truth::confidence_map(&a, w, h, &GtOptions::default());
        let slow = oracle::confidence_map(&a, w, h, &GtOptions::default());
        for p in &pts {
            let (x, y) = (p[0] as u32, p[1] as u32);
            prop_assert_eq!(map.get(x, y), 1.0, "vertex ({}, {})", x, y);
            prop_assert_eq!(slow.get(x, y), 1.0);
        }
        // pixel centres exactly on a slanted segment between two centres: steps of
        // (dx, dy) / gcd(dx, dy)
        for s in pts.windows(2) {
            let (x0, y0) = (s[0][0] as i64, s[0][1] as i64);
            let (dx, dy) = (s[1][0] as i64 - x0, s[1][1] as i64 - y0);
            let g = gcd(dx.unsigned_abs(), dy.unsigned_abs()).max(1) as i64;
            for k in 0..=g {
                let (x, y) = ((x0 + k * dx / g) as u32, (y0 + k * dy / g) as u32);
                prop_assert_eq!(map.get(x, y), 1.0, "({}, {}) on a segment", x, y);
            }
        }
        if horizontal {
            let y = pts[0][1] as u32;
            let lo = pts.iter().map(|p| p[0] as u32).min().unwrap();
            let hi = pts.iter().map(|p| p[0] as u32).max().unwrap();
            for x in lo..=hi {
                prop_assert_eq!(map.get(x, y), 1.0, "({}, {}) on the horizontal trajectory", x, y);
            }
        }
    }

    /// Across a straight band (any angle), away from its ends, the confidence falls from the
    /// trajectory to the margin: non-increasing in the distance from the trajectory, on each side,
    /// and equal to (w - s) / w for a side of half-width w at distance s wherever that side's
    /// edge is within κ·d_min.
    #[test]
    fn monotone_across_a_straight_band(
        angle in 0.0..std::f64::consts::PI,
        w1 in 6.0..20.0f64, w2 in 6.0..20.0f64,
        off in (-2.0..2.0f64, -2.0..2.0f64),
    ) {
        let (w, h) = (96u32, 80u32);
        let c = [48.0 + off.0, 40.0 + off.1];
        let e = [angle.cos(), angle.sin()];
        let n = [-e[1], e[0]];
        let half_len = 70.0;
        let at = |s: f64, t: f64| [c[0] + s * e[0] + t * n[0], c[1] + s * e[1] + t * n[1]];
        let traj = vec![at(-half_len, 0.0), at(half_len, 0.0)];
        let margin = vec![at(-half_len, -w1), at(half_len, -w1), at(half_len, w2), at(-half_len, w2)];
        let a = ann(w, h, vec![traj], vec![margin]);
        let map = ground_truth::confidence_map(&a, w, h, &GtOptions::default());
        let mut sides: [Vec<(f64, f32)>; 2] = [Vec::new(), Vec::new()];
        for y in 0..h {
            for x in 0..w {
                let p = centre(x, y);
                let d = [p[0] - c[0], p[1] - c[1]];
                let (s, t) = (d[0] * e[0] + d[1] * e[1], d[0] * n[0] + d[1] * n[1]);
                let side_w = if t >= 0.0 { w2 } else { w1 };
                // far from the ends: the side edge is both the nearest margin point and the hit
                if s.abs() > half_len - (w1 + w2) - 2.0 || t.abs() >= side_w {
                    continue;
                }
                let v = map.get(x, y);
                // where the side edge's hit is within κ·d_min (d_min may be the other side's
                // distance on a lopsided band), C = (w - s) / w
                let other_w = if t >= 0.0 { w1 } else { w2 };
                let d_min = (side_w - t.abs()).min(other_w + t.abs());
                if side_w - t.abs() <= 2.0 * d_min - 1e-9 {
                    let expect = (side_w - t.abs()) / side_w;
                    prop_assert!((f64::from(v) - expect).abs() < 1e-5,
                        "({}, {}): {} expected {}", x, y, v, expect);
                }
                sides[usize::from(t >= 0.0)].push((t.abs(), v));
            }
        }
        for side in &mut sides {
            side.sort_by(|a, b| a.0.total_cmp(&b.0));
            for pair in side.windows(2) {
                prop_assert!(pair[1].1 <= pair[0].1 + 1e-6, "not monotone: {:?}", pair);
            }
        }
    }

    /// Reversing a margin polygon's orientation or rotating its first vertex changes nothing.
    #[test]
    // (off the lattice: there exact ties between candidates at the κ threshold may round
    // either way once the edges are traversed in the other direction)
    fn margin_orientation_and_start_vertex_do_not_matter(
        a in annotation_with(Some(false)), rot in 0usize..12,
    ) {
        let opts = GtOptions::default();
        let (w, h) = (a.image_width, a.image_height);
        let base = ground_truth::confidence_map(&a, w, h, &opts);
        let mut reversed = a.clone();
        for m in &mut reversed.safety_margins {
            m.reverse();
        }
        let mut rotated = a.clone();
        for m in &mut rotated.safety_margins {
            let k = rot % m.len();
            m.rotate_left(k);
        }
        let r = ground_truth::confidence_map(&reversed, w, h, &opts);
        let s = ground_truth::confidence_map(&rotated, w, h, &opts);
        prop_assert!(max_level_diff(&base, &r) <= 1, "reversed: {} levels", max_level_diff(&base, &r));
        prop_assert!(max_level_diff(&base, &s) <= 1, "rotated: {} levels", max_level_diff(&base, &s));
    }

    /// Any annotation, however broken, gives a finite map in [0, 1] and never panics.
    #[test]
    fn arbitrary_input_never_panics(
        w in 0u32..40, h in 0u32..40,
        trajs in prop::collection::vec(prop::collection::vec(
            (prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(1e300), -50.0..90.0f64],
             -50.0..90.0f64).prop_map(|(x, y)| [x, y]), 0..4), 0..3),
        margins in prop::collection::vec(prop::collection::vec(
            (-50.0..90.0f64, prop_oneof![Just(f64::NEG_INFINITY), -50.0..90.0f64])
                .prop_map(|(x, y)| [x, y]), 0..6), 0..3),
        kappa in prop_oneof![Just(f64::NAN), Just(-1.0), 0.0..4.0f64],
    ) {
        let a = ann(40, 40, trajs, margins);
        let opts = GtOptions::default().with_kappa(kappa);
        let map = ground_truth::confidence_map(&a, w, h, &opts);
        assert_well_formed(&map);
        let slow = oracle::confidence_map(&a, w, h, &opts);
        prop_assert!(max_level_diff(&map, &slow) <= 1);
        let _ = validate(&a);
    }
}

// ---------------------------------------------------------------- hand-computed values

/// Trajectory y = 50 from x = 10 to 150 in a 200 x 100 frame, margin the rectangle
/// x in [0, 200], y in [30, 70].
fn horizontal_band() -> DissectionAnnotation {
    ann(
        200,
        100,
        vec![vec![[10.0, 50.0], [80.0, 50.0], [150.0, 50.0]]],
        vec![vec![[0.0, 30.0], [200.0, 30.0], [200.0, 70.0], [0.0, 70.0]]],
    )
}

#[test]
fn hand_computed_horizontal_band() {
    let a = horizontal_band();
    let map = ground_truth::confidence_map(&a, 200, 100, &GtOptions::default());
    let u8s = map.to_u8();
    let level = |x: u32, y: u32| u8s[(y * 200 + x) as usize];

    // (100.5, 60.5): t = (100.5, 50), d_t = 10.5; u points down; d_min = 70 - 60.5 = 9.5 and the
    // ray hits y = 70 at 9.5 <= 2 * 9.5: d_e = 9.5, C = 9.5 / (10.5 + 9.5) = 0.475.
    assert!(
        (map.get(100, 60) - 0.475).abs() < 1e-6,
        "{}",
        map.get(100, 60)
    );
    assert_eq!(level(100, 60), 121); // round(121.125)
    // (100.5, 40.5): d_t = 9.5, d_e = 10.5: C = 10.5 / 20 = 0.525
    assert!((map.get(100, 40) - 0.525).abs() < 1e-6);
    assert_eq!(level(100, 40), 134); // round(133.875)
    // (100.5, 50.5): d_t = 0.5, d_e = 19.5: C = 0.975
    assert!((map.get(100, 50) - 0.975).abs() < 1e-6);
    // (100.5, 69.5): d_t = 19.5, d_e = 0.5: C = 0.025
    assert!((map.get(100, 69) - 0.025).abs() < 1e-6);

    // Beyond the trajectory's end, (160.5, 50.5): t = (150, 50), d_t = sqrt(10.5² + 0.5²);
    // d_min = 19.5 (top and bottom edges; the right edge is 39.5 away), so candidates lie within
    // R = 39. The ray (almost along +x) meets x = 200 at 39.5 / cos(θ) > 39: outside the disc.
    // The disc meets y = 70 for x in 160.5 ± sqrt(39² - 19.5²); the end (160.5 + 33.77, 70) has
    // the smallest angle to u (30° - 2.73°; the y = 30 end is at -30°), so d_e = 39.
    let dt = (10.5f64 * 10.5 + 0.5 * 0.5).sqrt();
    let expect = 39.0 / (dt + 39.0);
    assert!(
        (f64::from(map.get(160, 50)) - expect).abs() < 1e-6,
        "{} vs {expect}",
        map.get(160, 50)
    );
    assert_eq!(level(160, 50), (255.0 * expect).round() as u8); // 201

    // Outside the margin and on its edge-adjacent rows
    assert_eq!(map.get(100, 29), 0.0);
    assert_eq!(map.get(100, 70), 0.0);
    // On the trajectory
    assert_eq!(map.get(100, 49), 0.975);

    // The same at a quarter of the resolution: the annotation is scaled first (y = 12.5 inside
    // [7.5, 17.5]); at (25.5, 15.5): d_t = 3, d_e = 2, C = 0.4.
    let small = ground_truth::confidence_map(&a, 50, 25, &GtOptions::default());
    assert!(
        (small.get(25, 15) - 0.4).abs() < 1e-6,
        "{}",
        small.get(25, 15)
    );

    let slow = oracle::confidence_map(&a, 200, 100, &GtOptions::default());
    assert_eq!(max_level_diff(&map, &slow), 0);
}

/// κ decides between the far ray hit and a nearer edge point (docs/design.md#ground-truth; the paper's Fig. 2(e)).
#[test]
fn kappa_threshold_changes_the_far_end_pixel() {
    let a = horizontal_band();
    let dt = (10.5f64 * 10.5 + 0.5 * 0.5).sqrt();
    // κ = 3: R = 58.5 now reaches the right edge; the ray hit at 39.5 / cos θ (angle 0) wins.
    let u = [10.5 / dt, 0.5 / dt];
    let hit = 39.5 / u[0];
    let map = ground_truth::confidence_map(&a, 200, 100, &GtOptions::default().with_kappa(3.0));
    let expect = hit / (dt + hit);
    assert!((f64::from(map.get(160, 50)) - expect).abs() < 1e-6);
    // κ below 1 acts as 1: the only candidates are the nearest margin points.
    let k0 = ground_truth::confidence_map(&a, 200, 100, &GtOptions::default().with_kappa(0.2));
    let k1 = ground_truth::confidence_map(&a, 200, 100, &GtOptions::default().with_kappa(1.0));
    assert_eq!(k0, k1);
    assert!((f64::from(k1.get(160, 50)) - 19.5 / (dt + 19.5)).abs() < 1e-6);
}

/// With κ = ∞ every margin point is a candidate; a pixel whose ray misses the margin entirely
/// (here just inside a concave corner) takes the best sub-segment end. Found by the property
/// test: the fast path once mistook "no hit" for a hit within an infinite radius.
#[test]
fn infinite_kappa_without_a_ray_hit() {
    let a = ann(
        46,
        32,
        vec![vec![[29.5, -1.0], [11.5, 35.0], [0.0, 0.0]]],
        vec![vec![
            [45.0, 23.5],
            [23.5, 28.0],
            [20.0, 27.5],
            [17.5, 25.0],
            [17.5, 22.0],
            [20.0, 19.5],
            [25.0, 18.5],
        ]],
    );
    let opts = GtOptions::default().with_kappa(f64::INFINITY);
    let fast = ground_truth::confidence_map(&a, 46, 32, &opts);
    let slow = oracle::confidence_map(&a, 46, 32, &opts);
    assert_eq!(max_level_diff(&fast, &slow), 0);
    assert!(fast.get(22, 27) > 0.1, "{}", fast.get(22, 27));
}

/// A pixel centre on the line of a margin edge (outside the edge) whose reference ray runs
/// along that line, away from the edge: no hit there (the ill-conditioned intersection once read
/// as a hit at distance 0). Found by the property test.
#[test]
fn ray_along_an_edge_line_is_no_hit() {
    let a = ann(
        94,
        35,
        vec![vec![[39.0, 12.5], [28.0, 29.0]]],
        vec![
            vec![
                [30.0, 7.0],
                [36.0, 38.0],
                [3.0, 15.5],
                [8.0, -6.0],
                [27.0, 3.0],
            ],
            vec![[53.0, 35.5], [27.5, 18.5], [0.0, 34.0]],
        ],
    );
    let opts = GtOptions::default();
    let fast = ground_truth::confidence_map(&a, 94, 35, &opts);
    let slow = oracle::confidence_map(&a, 94, 35, &opts);
    assert_eq!(max_level_diff(&fast, &slow), 0);
    // (15.5, 10.5) is on the line through (53, 35.5) and (27.5, 18.5)
    assert!(slow.get(15, 10) > 0.3, "{}", slow.get(15, 10));
}

#[test]
fn union_of_margins_and_even_odd_holes() {
    // an outer square with an inner square listed as a second ring of the same polygon is a
    // hole under the even-odd rule; a separate polygon is a union member
    let ring = vec![
        [10.0, 10.0],
        [50.0, 10.0],
        [50.0, 50.0],
        [10.0, 50.0],
        [10.0, 10.0],
        [20.0, 20.0],
        [20.0, 40.0],
        [40.0, 40.0],
        [40.0, 20.0],
        [20.0, 20.0],
    ];
    let other = vec![[60.0, 10.0], [75.0, 10.0], [75.0, 50.0], [60.0, 50.0]];
    let a = ann(
        80,
        60,
        vec![
            vec![[15.0, 5.0], [15.0, 55.0]],
            vec![[67.5, 5.0], [67.5, 55.0]],
        ],
        vec![ring, other],
    );
    let map = ground_truth::confidence_map(&a, 80, 60, &GtOptions::default());
    assert_eq!(map.get(30, 30), 0.0, "inside the hole");
    assert!(map.get(12, 30) > 0.0, "in the ring");
    assert!(map.get(70, 30) > 0.0, "in the second polygon");
    assert_eq!(map.get(55, 30), 0.0, "between the polygons");
    let slow = oracle::confidence_map(&a, 80, 60, &GtOptions::default());
    assert_eq!(max_level_diff(&map, &slow), 0);
}

#[test]
fn to_u8_and_get() {
    let m = ConfidenceMap {
        width: 3,
        height: 1,
        values: vec![0.0, 0.5, 1.0],
    };
    assert_eq!(m.to_u8(), vec![0, 128, 255]);
    assert_eq!(m.get(1, 0), 0.5);
    assert_eq!(m.get(3, 0), 0.0);
    assert_eq!(m.get(0, 1), 0.0);
    assert_eq!(ground_truth::to_level(f32::NAN), 0);
    assert_eq!(ground_truth::to_level(2.0), 255);
}

#[test]
fn render_rows_rejects_bad_sizes() {
    let a = horizontal_band();
    let g = ConfidenceGenerator::new(&a, 20, 10, &GtOptions::default());
    let mut out = vec![0.0; 20 * 3];
    assert!(g.render_rows(0..3, &mut out).is_ok());
    assert!(g.render_rows(0..2, &mut out).is_err());
    assert!(g.render_rows(9..12, &mut out).is_err());
    #[allow(clippy::reversed_empty_ranges)]
    let backwards = 5..2;
    assert!(g.render_rows(backwards, &mut out).is_err());
    assert!(g.render_rows(10..10, &mut []).is_ok());
}

// ---------------------------------------------------------------- bad annotations

fn square() -> Vec<PointPx> {
    vec![[10.0, 10.0], [90.0, 10.0], [90.0, 70.0], [10.0, 70.0]]
}

#[test]
fn clean_annotation_has_no_problems() {
    let a = ann(
        100,
        80,
        vec![vec![[20.0, 40.0], [80.0, 40.0]]],
        vec![square()],
    );
    assert_eq!(validate(&a), vec![]);
    // a closing vertex repeated is fine
    let mut closed = square();
    closed.push(closed[0]);
    let a = ann(
        100,
        80,
        vec![vec![[20.0, 40.0], [80.0, 40.0]]],
        vec![closed],
    );
    assert_eq!(validate(&a), vec![]);
}

#[test]
fn empty_lists_are_reported_and_give_a_zero_map() {
    let a = ann(100, 80, vec![], vec![]);
    let p = validate(&a);
    assert!(p.contains(&AnnotationProblem::NoTrajectories));
    assert!(p.contains(&AnnotationProblem::NoSafetyMargins));
    let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
    assert!(map.values.iter().all(|v| *v == 0.0));

    // a margin but no trajectory: nothing has a confidence
    let a = ann(100, 80, vec![], vec![square()]);
    assert_eq!(validate(&a), vec![AnnotationProblem::NoTrajectories]);
    let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
    assert!(map.values.iter().all(|v| *v == 0.0));

    let a = ann(
        0,
        80,
        vec![vec![[20.0, 40.0], [80.0, 40.0]]],
        vec![square()],
    );
    assert!(validate(&a).contains(&AnnotationProblem::EmptyImage {
        width: 0,
        height: 80
    }));
    let map = ground_truth::confidence_map(&a, 0, 0, &GtOptions::default());
    assert!(map.values.is_empty());
}

#[test]
fn degenerate_polygons_are_reported_and_left_out() {
    let line = vec![[10.0, 10.0], [90.0, 70.0]];
    let collinear = vec![[10.0, 10.0], [50.0, 40.0], [90.0, 70.0]];
    let repeated = vec![[10.0, 10.0], [10.0, 10.0], [90.0, 70.0], [10.0, 10.0]];
    for (poly, vertices) in [(line, 2), (collinear, 3), (repeated, 2)] {
        let a = ann(
            100,
            80,
            vec![vec![[20.0, 40.0], [80.0, 40.0]]],
            vec![poly.clone(), square()],
        );
        let p = validate(&a);
        assert_eq!(
            p,
            vec![AnnotationProblem::DegeneratePolygon { index: 0, vertices }],
            "{poly:?}"
        );
        // the degenerate polygon does not cut the square's map
        let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
        let clean = ground_truth::confidence_map(
            &ann(100, 80, a.trajectories.clone(), vec![square()]),
            100,
            80,
            &GtOptions::default(),
        );
        assert_eq!(map, clean);
    }
}

#[test]
fn trajectory_outside_its_margin_is_reported() {
    let a = ann(
        100,
        80,
        vec![
            vec![[20.0, 40.0], [80.0, 40.0]],
            vec![[95.0, 75.0], [99.0, 79.0]],
        ],
        vec![square()],
    );
    assert_eq!(
        validate(&a),
        vec![AnnotationProblem::TrajectoryOutsideMargins { index: 1 }]
    );
    // a trajectory crossing the margin without a vertex inside is not outside
    let a = ann(
        100,
        80,
        vec![vec![[0.0, 40.0], [100.0, 40.0]]],
        vec![square()],
    );
    assert_eq!(validate(&a), vec![]);
    // only a trajectory outside: the map is still well defined (confidence from the distance
    // to that trajectory)
    let a = ann(
        100,
        80,
        vec![vec![[95.0, 75.0], [99.0, 79.0]]],
        vec![square()],
    );
    let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
    assert_well_formed(&map);
    assert!(map.get(50, 40) > 0.0);
}

#[test]
fn non_finite_coordinates_are_reported_and_never_reach_the_map() {
    let a = ann(
        100,
        80,
        vec![
            vec![[20.0, 40.0], [f64::NAN, 40.0]],
            vec![[20.0, 40.0], [80.0, 40.0]],
        ],
        vec![
            vec![[10.0, 10.0], [90.0, f64::INFINITY], [10.0, 70.0]],
            square(),
            vec![[1e12, 0.0], [0.0, 5.0], [5.0, 5.0]],
        ],
    );
    let p = validate(&a);
    assert!(p.contains(&AnnotationProblem::NonFiniteCoordinate {
        shape: Shape::Trajectory,
        index: 0,
        vertex: 1
    }));
    assert!(p.contains(&AnnotationProblem::NonFiniteCoordinate {
        shape: Shape::SafetyMargin,
        index: 0,
        vertex: 1
    }));
    assert!(p.iter().any(|q| matches!(
        q,
        AnnotationProblem::CoordinateOutOfRange {
            shape: Shape::SafetyMargin,
            index: 2,
            vertex: 0,
            ..
        }
    )));
    let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
    assert_well_formed(&map);
    // the bad shapes are left out: the map is that of the good ones
    let clean = ann(
        100,
        80,
        vec![vec![[20.0, 40.0], [80.0, 40.0]]],
        vec![square()],
    );
    assert_eq!(
        map,
        ground_truth::confidence_map(&clean, 100, 80, &GtOptions::default())
    );
}

#[test]
fn one_point_trajectory_is_reported_and_used_as_a_point() {
    let a = ann(100, 80, vec![vec![[50.0, 40.0]]], vec![square()]);
    assert_eq!(
        validate(&a),
        vec![AnnotationProblem::TrajectoryTooShort {
            index: 0,
            points: 1
        }]
    );
    let map = ground_truth::confidence_map(&a, 100, 80, &GtOptions::default());
    assert_well_formed(&map);
    // radial from the point: (60.5, 40.5) has d_t ≈ 10.51, the ray meets x = 90 near 29.5 away
    assert!(
        map.get(60, 40) > 0.7 && map.get(60, 40) < 0.75,
        "{}",
        map.get(60, 40)
    );
    let slow = oracle::confidence_map(&a, 100, 80, &GtOptions::default());
    assert_eq!(max_level_diff(&map, &slow), 0);

    let z = ann(
        100,
        80,
        vec![vec![[50.0, 40.0], [50.0, 40.0]]],
        vec![square()],
    );
    assert_eq!(
        validate(&z),
        vec![AnnotationProblem::ZeroLengthTrajectory { index: 0 }]
    );
    let empty = ann(100, 80, vec![vec![]], vec![square()]);
    assert_eq!(
        validate(&empty),
        vec![AnnotationProblem::TrajectoryTooShort {
            index: 0,
            points: 0
        }]
    );
}

#[test]
fn self_intersecting_and_outside_polygons_are_reported() {
    let bow = vec![[10.0, 10.0], [90.0, 70.0], [90.0, 10.0], [10.0, 70.0]];
    let a = ann(100, 80, vec![vec![[20.0, 40.0], [80.0, 40.0]]], vec![bow]);
    assert_eq!(
        validate(&a),
        vec![AnnotationProblem::SelfIntersectingPolygon {
            index: 0,
            edge_a: 0,
            edge_b: 2
        }]
    );
    let far = vec![[200.0, 10.0], [290.0, 10.0], [290.0, 70.0]];
    let a = ann(
        100,
        80,
        vec![vec![[20.0, 40.0], [80.0, 40.0]]],
        vec![square(), far],
    );
    assert_eq!(
        validate(&a),
        vec![AnnotationProblem::PolygonOutsideImage {
            index: 1,
            width: 100,
            height: 80
        }]
    );
    // a spike folding back along an edge is a self-intersection
    let spike = vec![[10.0, 10.0], [90.0, 10.0], [50.0, 10.0], [50.0, 70.0]];
    let a = ann(100, 80, vec![vec![[20.0, 20.0], [60.0, 30.0]]], vec![spike]);
    assert!(
        validate(&a)
            .iter()
            .any(|p| matches!(p, AnnotationProblem::SelfIntersectingPolygon { .. }))
    );
}

#[test]
fn problems_serialise_and_read_well() {
    let p = AnnotationProblem::NonFiniteCoordinate {
        shape: Shape::SafetyMargin,
        index: 2,
        vertex: 5,
    };
    let json = serde_json::to_string(&p).unwrap();
    assert_eq!(
        json,
        r#"{"problem":"non_finite_coordinate","shape":"safety_margin","index":2,"vertex":5}"#
    );
    assert_eq!(serde_json::from_str::<AnnotationProblem>(&json).unwrap(), p);
    assert_eq!(
        p.to_string(),
        "safety margin 2: vertex 5 has a non-finite coordinate"
    );
    assert_eq!(
        AnnotationProblem::TrajectoryOutsideMargins { index: 0 }.to_string(),
        "trajectory 0 lies outside every safety margin"
    );
}
