//! Geometric primitives of the ground-truth map: segments, nearest points, the even-odd edge
//! crossing and the best angular candidate on one margin segment.
//!
//! The fast generator and the brute-force oracle both evaluate these functions, so that the two
//! agree to the last bit wherever they consider the same segments; the primitives themselves are
//! checked against dense sampling in the unit tests below.

use crate::annotation::PointPx;
pub(crate) use crate::annotation::shape::{cross, dot, edge_crossing_x, inside_even_odd, sub};

/// Distances below this (pixels) count as "on the trajectory" (confidence exactly 1): a pixel
/// centre that lies on a slanted segment is rarely at distance exactly 0.0 in floating point.
pub(crate) const ON_TRAJECTORY_PX: f64 = 1e-9;

/// A segment `p + t·d`, `t` in [0, 1], with its bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Seg {
    pub p: PointPx,
    pub d: PointPx,
    /// `|d|²`; 0 for a degenerate (point) segment.
    pub dd: f64,
    /// `1 / |d|²`; 0 for a degenerate segment.
    pub inv_dd: f64,
    pub lo: PointPx,
    pub hi: PointPx,
}

impl Seg {
    pub fn new(p: PointPx, q: PointPx) -> Seg {
        let d = sub(q, p);
        let dd = dot(d, d);
        // a segment too short to invert its length² is a point
        let (d, dd, inv_dd) = if dd > 0.0 && (1.0 / dd).is_finite() {
            (d, dd, 1.0 / dd)
        } else {
            ([0.0; 2], 0.0, 0.0)
        };
        Seg {
            p,
            d,
            dd,
            inv_dd,
            lo: [p[0].min(q[0]), p[1].min(q[1])],
            hi: [p[0].max(q[0]), p[1].max(q[1])],
        }
    }
}

/// Squared distance from `a` to the segment and the nearest point of the segment.
#[inline]
pub(crate) fn nearest_on_segment(a: PointPx, s: &Seg) -> (f64, PointPx) {
    let w = sub(a, s.p);
    let t = (dot(w, s.d) * s.inv_dd).clamp(0.0, 1.0);
    let n = [s.p[0] + t * s.d[0], s.p[1] + t * s.d[1]];
    let e = sub(a, n);
    (dot(e, e), n)
}

/// Squared distance from `a` to the segment.
#[inline]
pub(crate) fn dist2_to_segment(a: PointPx, s: &Seg) -> f64 {
    nearest_on_segment(a, s).0
}

/// A margin point considered for `e*`: its angular key (see [`angle_key`]) and distance from
/// the area point. Candidates are ordered by key, then by distance (nearest wins a tie).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Cand {
    pub key: f64,
    pub dist: f64,
}

impl Cand {
    #[inline]
    pub fn better_than(self, other: Cand) -> bool {
        self.key < other.key || (self.key == other.key && self.dist < other.dist)
    }
}

/// Keeps the better of `best` and `c`.
#[inline]
pub(crate) fn keep_best(best: &mut Option<Cand>, c: Option<Cand>) {
    if let Some(c) = c {
        match best {
            Some(b) if !c.better_than(*b) => {}
            _ => *best = Some(c),
        }
    }
}

/// A key strictly increasing with the angle between `e` and `v` over [0, π]: 0 at angle 0, 1 at
/// π/2, 2 at π. Independent of the lengths of `e` and `v`, precise near 0 (it behaves like the
/// angle there), with one division and no trigonometry.
#[inline]
pub(crate) fn angle_key(e: PointPx, v: PointPx) -> f64 {
    let c = cross(e, v).abs();
    let d = dot(e, v);
    if d >= 0.0 {
        let s = c + d;
        if s > 0.0 { c / s } else { 0.0 }
    } else {
        1.0 + (-d) / (c - d)
    }
}

/// The reference direction of an area point `a`: `v = a - t` from its calibration point `t`
/// (not normalised: `|v| = dt`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Reference {
    pub v: PointPx,
    pub dt: f64,
}

impl Reference {
    /// From the calibration point `t` at squared distance `dt2`.
    #[inline]
    pub fn new(a: PointPx, t: PointPx, dt2: f64) -> Reference {
        Reference {
            v: sub(a, t),
            dt: dt2.sqrt(),
        }
    }
}

/// Where the ray `a + r·v` (r >= 0) meets the segment `p + t·d` (t in [0, 1]), given
/// `w = p - a` and `den = cross(v, d) != 0`: the squared distance from `a` of the hit point.
///
/// The hit point is taken on the segment, `e = p + t·d` with `t = cross(w, v) / den`, and must
/// lie ahead of `a` (`(e - a)·v > 0`). So a hit is never nearer than the segment itself, even
/// where the ray runs almost along the segment's line and `t` is ill-conditioned: the pruning of
/// the fast generator relies on it.
#[inline(always)]
pub(crate) fn ray_hit(w: PointPx, v: PointPx, d: PointPx, den: f64) -> Option<f64> {
    // r = rn / den and t = tn / den, signs tested without dividing
    let (rn, tn) = (cross(w, d), cross(w, v));
    let (rn, tn, den) = if den > 0.0 {
        (rn, tn, den)
    } else {
        (-rn, -tn, -den)
    };
    if rn < 0.0 || tn < 0.0 || tn > den {
        return None;
    }
    let t = tn / den;
    let e = [w[0] + t * d[0], w[1] + t * d[1]];
    if dot(e, v) <= 0.0 {
        return None;
    }
    Some(dot(e, e))
}

/// The best candidate of segment `s` for area point `a` with reference `rf` and search
/// radius² `r2`: among the points `e` of the segment with `|e - a|² <= r2`, the one whose
/// direction `e - a` has the smallest angle to `rf.v` (nearest on a tie). `None` when no point
/// of the segment lies in the disc.
///
/// The candidate part of the segment is its intersection with the disc, a sub-segment. Along a
/// segment that does not pass through `a` the direction of `e - a` turns monotonically through
/// less than π, so the angle to `v` is smallest where the ray `a + r·v` hits the sub-segment
/// (angle 0) or else at one of the sub-segment's ends.
#[inline]
pub(crate) fn candidate(a: PointPx, rf: &Reference, r2: f64, s: &Seg) -> Option<Cand> {
    candidate_impl(a, rf, r2, s, false)
}

/// [`candidate`] for a caller that already holds an angle-0 candidate: only another angle-0
/// candidate (a ray hit) can beat it, so the sub-segment ends are not examined unless the
/// segment is parallel to the ray (where an end can lie on the ray).
#[inline]
pub(crate) fn ray_hit_candidate(a: PointPx, rf: &Reference, r2: f64, s: &Seg) -> Option<Cand> {
    candidate_impl(a, rf, r2, s, true)
}

#[inline(always)]
fn candidate_impl(a: PointPx, rf: &Reference, r2: f64, s: &Seg, hit_only: bool) -> Option<Cand> {
    let bx = (s.lo[0] - a[0]).max(a[0] - s.hi[0]).max(0.0);
    let by = (s.lo[1] - a[1]).max(a[1] - s.hi[1]).max(0.0);
    if bx * bx + by * by > r2 {
        return None;
    }
    let v = rf.v;
    let w = sub(s.p, a);
    let den = cross(v, s.d);
    if den != 0.0 {
        if let Some(d2) = ray_hit(w, v, s.d, den)
            && d2 <= r2
        {
            return Some(Cand {
                key: 0.0,
                dist: d2.sqrt(),
            });
        }
        if hit_only {
            return None;
        }
    }
    if s.dd == 0.0 {
        let d2 = dot(w, w);
        return (d2 <= r2).then(|| Cand {
            key: angle_key(w, v),
            dist: d2.sqrt(),
        });
    }
    // |w + t·d|² = r2
    let b = dot(w, s.d);
    let c = dot(w, w) - r2;
    let disc = b * b - s.dd * c;
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t0 = ((-b - sq) * s.inv_dd).max(0.0);
    let t1 = ((-b + sq) * s.inv_dd).min(1.0);
    if t0.is_nan() || t1.is_nan() || t0 > t1 {
        return None;
    }
    let e0 = [w[0] + t0 * s.d[0], w[1] + t0 * s.d[1]];
    let e1 = [w[0] + t1 * s.d[0], w[1] + t1 * s.d[1]];
    let (k0, k1) = (angle_key(e0, v), angle_key(e1, v));
    let (d0, d1) = (dot(e0, e0), dot(e1, e1));
    let (key, d2) = if k1 < k0 || (k1 == k0 && d1 < d0) {
        (k1, d1)
    } else {
        (k0, d0)
    };
    Some(Cand {
        key,
        dist: d2.sqrt(),
    })
}

/// The confidence of an area point from its trajectory distance `dt`, its margin distance
/// `d_min` and the chosen candidate: `d_e / (d_t + d_e)`, 1 on the trajectory, 0 on the margin.
/// Without a candidate (possible only through rounding when κ is close to 1) the nearest margin
/// point stands in for `e*`. Never NaN.
#[inline]
pub(crate) fn confidence(dt: f64, d_min: f64, best: Option<Cand>) -> f32 {
    if dt <= ON_TRAJECTORY_PX {
        return 1.0;
    }
    if d_min <= 0.0 || d_min.is_nan() {
        return 0.0;
    }
    let de = best.map_or(d_min, |c| c.dist);
    let c = de / (dt + de);
    if c.is_finite() {
        c.clamp(0.0, 1.0) as f32
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_key_is_monotone_in_angle() {
        let u: PointPx = [0.6, 0.8];
        let mut last = -1.0;
        for i in 0..=1000 {
            let th = std::f64::consts::PI * f64::from(i) / 1000.0;
            let base = u[1].atan2(u[0]);
            let e = [3.0 * (base + th).cos(), 3.0 * (base + th).sin()];
            let k = angle_key(e, u);
            assert!(k > last || i == 0, "{i}: {k} <= {last}");
            last = k;
        }
        assert!(angle_key([2.0, 0.0], [1.0, 0.0]) == 0.0);
        assert!((angle_key([0.0, 2.0], [1.0, 0.0]) - 1.0).abs() < 1e-15);
        assert!((angle_key([-2.0, 0.0], [1.0, 0.0]) - 2.0).abs() < 1e-15);
    }

    /// The exact per-segment candidate matches dense sampling of the segment.
    #[test]
    fn candidate_matches_dense_sampling() {
        let mut state = 0x1234_5678_9abc_def0_u64;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut hits = 0;
        for _ in 0..2000 {
            let a = [rnd() * 20.0, rnd() * 20.0];
            let p = [rnd() * 20.0, rnd() * 20.0];
            let q = [rnd() * 20.0, rnd() * 20.0];
            let th = rnd() * std::f64::consts::TAU;
            let len = rnd() * 10.0 + 0.01;
            let u = [len * th.cos(), len * th.sin()];
            let rf = Reference::new(a, sub(a, u), dot(u, u));
            let s = Seg::new(p, q);
            let r = rnd() * 15.0 + 0.1;
            let got = candidate(a, &rf, r * r, &s);
            let n = 20_000;
            let mut sampled: Option<Cand> = None;
            for i in 0..=n {
                let t = f64::from(i) / f64::from(n);
                let e = [p[0] + t * s.d[0] - a[0], p[1] + t * s.d[1] - a[1]];
                if dot(e, e) <= r * r {
                    let c = Cand {
                        key: angle_key(e, u),
                        dist: dot(e, e).sqrt(),
                    };
                    keep_best(&mut sampled, Some(c));
                }
            }
            match (got, sampled) {
                (None, None) => {}
                (Some(g), Some(b)) => {
                    hits += usize::from(g.key == 0.0);
                    assert!(g.key <= b.key + 1e-12, "{g:?} worse than sampled {b:?}");
                    // one sample step seen from the candidate's distance bounds the angle error
                    let step = s.dd.sqrt() / f64::from(n);
                    let tol = 2.0 * step / b.dist.max(1e-9) + 1e-9;
                    assert!(b.key - g.key < tol, "{g:?} vs sampled {b:?}");
                    assert!((g.dist - b.dist).abs() < 1e-2, "{g:?} vs sampled {b:?}");
                }
                // the disc only grazes the segment between two samples
                (Some(g), None) => assert!((g.dist - r).abs() < 1e-2, "{g:?} r={r}"),
                (None, Some(b)) => panic!("missed candidate {b:?} r={r} a={a:?} p={p:?} q={q:?}"),
            }
        }
        assert!(hits > 100, "too few ray hits exercised: {hits}");
    }

    #[test]
    fn even_odd_square_and_bow_tie() {
        let sq = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        assert!(inside_even_odd(&sq, [5.0, 5.0]));
        assert!(!inside_even_odd(&sq, [15.0, 5.0]));
        assert!(!inside_even_odd(&sq[..2], [5.0, 0.0]));
        assert!(!inside_even_odd(&[], [5.0, 5.0]));
        let bow = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
        assert!(inside_even_odd(&bow, [2.0, 5.0]));
        assert!(inside_even_odd(&bow, [8.0, 5.0]));
        assert!(!inside_even_odd(&bow, [5.0, 2.0]));
        assert!(!inside_even_odd(&bow, [5.0, 8.0]));
    }

    #[test]
    fn confidence_is_well_defined() {
        assert_eq!(confidence(0.0, 0.0, None), 1.0);
        assert_eq!(confidence(2.0, 0.0, None), 0.0);
        assert_eq!(confidence(2.0, f64::NAN, None), 0.0);
        let hit = Cand {
            key: 0.0,
            dist: 3.0,
        };
        assert!((confidence(2.0, 3.0, Some(hit)) - 0.6).abs() < 1e-7);
        assert!((confidence(2.0, 3.0, None) - 0.6).abs() < 1e-7);
    }
}
