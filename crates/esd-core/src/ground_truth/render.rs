//! The fast confidence-map generator: scanline even-odd fill of the dissection area and per-block
//! candidate lists of segments, so each pixel looks at a handful of segments instead of all.
//!
//! The image is cut into `BLOCK` x `BLOCK` pixel blocks, built on first use row of blocks by row
//! of blocks. For a block with centre `c` whose pixel centres are all within `h` of `c`:
//! * its trajectory list holds the segments within `dt(c) + 2h` of `c` (`dt(c)` the trajectory
//!   distance of `c`): every segment nearest to one of its pixels;
//! * its boundary list holds the margin edges within `κ·(dm(c) + h) + h` of `c` (`dm(c)` the
//!   distance of `c` to the boundary): every edge nearest to one of its pixels, and every edge
//!   that reaches the candidate disc of one (radius `κ·d_min(a) <= κ·(dm(c) + h)`).
//!
//! Both lists are sorted by distance from `c`. For a pixel centre `a` at `rad = |a - c|`, a
//! segment at `dc` from `c` is at least `dc - rad` from `a`: each scan stops as soon as that bound
//! exceeds what could still matter (the best trajectory distance, the disc radius, or the
//! distance of an angle-0 candidate already found). See [`pixel`] for the angle-0 fast path.
//!
//! Every segment that can change a pixel's result is evaluated with the same primitives as the
//! oracle, and the reductions (minimum distance; lexicographic minimum of angle key then
//! distance; the lowest segment index on an exact trajectory tie) do not depend on the order of
//! evaluation, so the map equals the oracle's.

use std::ops::Range;

use super::geometry::{
    Cand, ON_TRAJECTORY_PX, Reference, Seg, candidate, confidence, cross, dist2_to_segment, dot,
    edge_crossing_x, keep_best, nearest_on_segment, ray_hit, ray_hit_candidate, sub,
};
use super::scene::Scene;

/// Block side in pixels.
const BLOCK: u32 = 16;
/// Slack (pixels) on every pruning bound, far above the rounding of f64 pixel coordinates.
const SLACK: f64 = 1e-6;

/// A trajectory segment of a block's list: its distance from the block centre and its index in
/// the scene (exact ties go to the lowest index, as in the oracle).
#[derive(Debug, Clone, Copy)]
struct TrajEntry {
    dc: f64,
    index: u32,
    seg: Seg,
}

/// A boundary segment of a block's list: its distance from the block centre, and the two
/// vectors the ray test needs next to it.
#[derive(Debug, Clone, Copy)]
struct Entry {
    dc: f64,
    p: [f64; 2],
    d: [f64; 2],
    seg: u32,
}

#[derive(Debug, Clone, Copy)]
struct Block {
    /// Centre, and distance from it to the boundary.
    c: [f64; 2],
    dm: f64,
    traj: (u32, u32),
    bnd: (u32, u32),
}

/// Candidate lists of the blocks of one block row, built on first use.
struct BlockRow {
    by: u32,
    slot: Vec<u32>,
    blocks: Vec<Block>,
    /// Trajectory segments of the blocks, each block's sorted by distance from its centre.
    traj: Vec<TrajEntry>,
    /// Boundary segments of the blocks, each block's sorted by its lower bound.
    bnd: Vec<Entry>,
    scratch: Vec<f64>,
}

const UNBUILT: u32 = u32::MAX;

impl BlockRow {
    fn new(n_bx: usize) -> BlockRow {
        BlockRow {
            by: u32::MAX,
            slot: vec![UNBUILT; n_bx],
            blocks: Vec::new(),
            traj: Vec::new(),
            bnd: Vec::new(),
            scratch: Vec::new(),
        }
    }

    fn enter(&mut self, by: u32) {
        if self.by != by {
            self.by = by;
            self.slot.fill(UNBUILT);
            self.blocks.clear();
            self.traj.clear();
            self.bnd.clear();
        }
    }

    fn get(&mut self, bx: u32, scene: &Scene, kappa: f64) -> Block {
        let s = self.slot[bx as usize];
        if s != UNBUILT {
            return self.blocks[s as usize];
        }
        let b = self.build(bx, scene, kappa);
        self.slot[bx as usize] = self.blocks.len() as u32;
        self.blocks.push(b);
        b
    }

    fn build(&mut self, bx: u32, scene: &Scene, kappa: f64) -> Block {
        let x0 = bx * BLOCK;
        let x1 = (x0 + BLOCK).min(scene.width);
        let y0 = self.by * BLOCK;
        let y1 = (y0 + BLOCK).min(scene.height);
        let c = [
            (f64::from(x0) + f64::from(x1)) / 2.0,
            (f64::from(y0) + f64::from(y1)) / 2.0,
        ];
        let hx = (f64::from(x1 - x0) - 1.0) / 2.0;
        let hy = (f64::from(y1 - y0) - 1.0) / 2.0;
        let h = hx.hypot(hy);

        let d = &mut self.scratch;
        d.clear();
        d.extend(scene.traj.iter().map(|s| dist2_to_segment(c, s).sqrt()));
        let dt = d.iter().copied().fold(f64::INFINITY, f64::min);
        let start = self.traj.len() as u32;
        let lim = dt + 2.0 * h + SLACK;
        self.traj.extend(
            d.iter()
                .zip(&scene.traj)
                .enumerate()
                .filter(|(_, (v, _))| **v <= lim)
                .map(|(i, (v, s))| TrajEntry {
                    dc: *v,
                    index: i as u32,
                    seg: *s,
                }),
        );
        self.traj[start as usize..].sort_by(|a, b| a.dc.total_cmp(&b.dc));
        let traj = (start, self.traj.len() as u32);

        d.clear();
        d.extend(scene.bnd.iter().map(|s| dist2_to_segment(c, s).sqrt()));
        let dm = d.iter().copied().fold(f64::INFINITY, f64::min);
        let lim = kappa * (dm + h) + h + SLACK;
        let start = self.bnd.len();
        self.bnd.extend(
            d.iter()
                .zip(&scene.bnd)
                .enumerate()
                .filter(|(_, (v, _))| **v <= lim)
                .map(|(i, (v, s))| Entry {
                    dc: *v,
                    p: s.p,
                    d: s.d,
                    seg: i as u32,
                }),
        );
        let list = &mut self.bnd[start..];
        // a stable sort: equal bounds keep segment order
        list.sort_by(|a, b| a.dc.total_cmp(&b.dc));
        Block {
            c,
            dm,
            traj,
            bnd: (start as u32, self.bnd.len() as u32),
        }
    }
}

/// First pixel index `i` (clamped to `0..=w`) whose centre `i + 0.5` is `>= x`.
#[inline]
fn first_centre_at_or_after(x: f64, w: u32) -> usize {
    (x - 0.5).ceil().clamp(0.0, f64::from(w)) as usize
}

/// The spans `[i0, i1)` of pixels of the row at centre `yc` inside any polygon, sorted and
/// disjoint. Per polygon the sorted crossings pair up into spans `[x_2m, x_2m+1)` of centres with
/// an odd number of crossings to their right: the even-odd rule of
/// [`super::geometry::inside_even_odd`] with the same crossing formula, so the two agree exactly.
/// Spans of several polygons are merged (their union).
fn row_spans(scene: &Scene, yc: f64, spans: &mut Vec<(usize, usize)>, xs: &mut Vec<f64>) {
    spans.clear();
    for poly in &scene.polygons {
        xs.clear();
        let mut j = poly.len().wrapping_sub(1);
        for i in 0..poly.len() {
            if let Some(x) = edge_crossing_x(poly[i], poly[j], yc) {
                xs.push(x);
            }
            j = i;
        }
        xs.sort_unstable_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let i0 = first_centre_at_or_after(pair[0], scene.width);
            let i1 = first_centre_at_or_after(pair[1], scene.width);
            if i0 < i1 {
                spans.push((i0, i1));
            }
        }
    }
    if scene.polygons.len() > 1 {
        spans.sort_unstable();
        let mut merged: usize = 0;
        for k in 0..spans.len() {
            if merged > 0 && spans[k].0 <= spans[merged - 1].1 {
                spans[merged - 1].1 = spans[merged - 1].1.max(spans[k].1);
            } else {
                spans[merged] = spans[k];
                merged += 1;
            }
        }
        spans.truncate(merged);
    }
}

/// Fills `out` (the rows `rows`, row-major, `scene.width` values each) with the confidence map.
/// The caller checks the sizes.
pub(crate) fn fill_rows(scene: &Scene, kappa: f64, rows: Range<u32>, out: &mut [f32]) {
    out.fill(0.0);
    if scene.is_empty() {
        return;
    }
    let w = scene.width as usize;
    let mut spans = Vec::new();
    let mut xs = Vec::new();
    let mut blocks = BlockRow::new(w.div_ceil(BLOCK as usize));
    let bw = BLOCK as usize;
    for (row_out, y) in out.chunks_exact_mut(w).zip(rows) {
        let yc = f64::from(y) + 0.5;
        row_spans(scene, yc, &mut spans, &mut xs);
        if spans.is_empty() {
            continue;
        }
        blocks.enter(y / BLOCK);
        for &(i0, i1) in &spans {
            let mut x0 = i0;
            while x0 < i1 {
                // the part of the span in one block
                let x1 = ((x0 / bw + 1) * bw).min(i1);
                let blk = blocks.get((x0 / bw) as u32, scene, kappa);
                for (x, v) in (x0..x1).zip(&mut row_out[x0..x1]) {
                    *v = pixel(scene, kappa, &blocks, &blk, [x as f64 + 0.5, yc]);
                }
                x0 = x1;
            }
        }
    }
}

/// One pixel centre `a` of the dissection area, at `rad = |a - c|` from its block's centre.
/// An entry at `dc` from the centre is at least `dc - rad` from `a`, and
/// `dm - rad <= d_min(a) <= dm + rad`.
///
/// Fast path: with `r_lo = κ·(dm - rad) <= κ·d_min(a)`, scan for ray hits (angle 0); the nearest
/// one is the answer whenever it is within `r_lo`: it is then inside the exact disc, and no
/// candidate beats an angle-0 one that is nearer. Otherwise `d_min(a)` is computed and the scan
/// redone exactly.
#[inline(always)]
fn pixel(scene: &Scene, kappa: f64, lists: &BlockRow, blk: &Block, a: [f64; 2]) -> f32 {
    let ca = sub(a, blk.c);
    let rad = dot(ca, ca).sqrt() + SLACK;

    // the calibration point: a segment at dc from the centre is at least dc - rad from a
    let mut dt2 = f64::INFINITY;
    let mut best_index = u32::MAX;
    let mut t = a;
    let mut reach = f64::INFINITY;
    for e in &lists.traj[blk.traj.0 as usize..blk.traj.1 as usize] {
        if e.dc - rad > reach {
            break;
        }
        let (d2, n) = nearest_on_segment(a, &e.seg);
        if d2 < dt2 || (d2 == dt2 && e.index < best_index) {
            dt2 = d2;
            best_index = e.index;
            t = n;
            reach = dt2.sqrt() + SLACK;
        }
    }
    if best_index == u32::MAX {
        return 0.0;
    }
    let rf = Reference::new(a, t, dt2);
    if rf.dt <= ON_TRAJECTORY_PX {
        return 1.0;
    }
    let bnd = &lists.bnd[blk.bnd.0 as usize..blk.bnd.1 as usize];

    let dm_lo = blk.dm - rad;
    if dm_lo > SLACK {
        let r_lo = kappa * dm_lo - SLACK;
        // only hits within r_lo are of use, and a segment beyond can only be hit further away
        let mut hit = f64::INFINITY;
        let mut limit = r_lo + rad + SLACK;
        let r_hi = kappa * (blk.dm + rad) + SLACK;
        for e in bnd {
            if e.dc > limit {
                break;
            }
            let d = ray_hit_distance(scene, a, &rf, r_hi * r_hi, e);
            if d < hit {
                hit = d;
                let l = hit + rad + SLACK;
                if l < limit {
                    limit = l;
                }
            }
        }
        // (with κ = ∞, r_lo is ∞ too: "no hit" must not pass)
        if hit <= r_lo && hit < f64::INFINITY {
            // d_min(a) >= dm - rad > 0: only the candidate matters
            let best = Cand {
                key: 0.0,
                dist: hit,
            };
            return confidence(rf.dt, dm_lo, Some(best));
        }
    }

    // the nearest boundary segment is within d_min(a) + rad <= dm + 2·rad of the centre
    let lim_dmin = blk.dm + 2.0 * rad + SLACK;
    let mut d2_min = f64::INFINITY;
    for e in bnd {
        if e.dc > lim_dmin {
            break;
        }
        let d2 = dist2_to_segment(a, &scene.bnd[e.seg as usize]);
        if d2 < d2_min {
            d2_min = d2;
        }
    }
    let d_min = d2_min.sqrt();
    if d_min <= 0.0 {
        return confidence(rf.dt, d_min, None);
    }
    let r = kappa * d_min;
    let r2 = r * r;
    let mut best: Option<Cand> = None;
    let mut limit = r + rad + SLACK;
    for e in bnd {
        if e.dc > limit {
            break;
        }
        let seg = &scene.bnd[e.seg as usize];
        match best {
            Some(b) if b.key == 0.0 => keep_best(&mut best, ray_hit_candidate(a, &rf, r2, seg)),
            _ => keep_best(&mut best, candidate(a, &rf, r2, seg)),
        }
        if let Some(b) = best
            && b.key == 0.0
        {
            limit = limit.min(b.dist + rad + SLACK);
        }
    }
    confidence(rf.dt, d_min, best)
}

/// The distance of the ray hit of a block entry (the same value as [`candidate`]'s angle-0
/// candidate for that segment), with no disc or bounding-box test (but within `r2_hi` for a
/// segment parallel to the ray); +∞ when the ray misses it. For the fast path, which only uses
/// a hit well inside the exact disc.
#[inline(always)]
fn ray_hit_distance(scene: &Scene, a: [f64; 2], rf: &Reference, r2_hi: f64, e: &Entry) -> f64 {
    let w = sub(e.p, a);
    let den = cross(rf.v, e.d);
    if den == 0.0 {
        // parallel: an end of the segment may lie on the ray (rare; the exact primitive decides)
        return candidate(a, rf, r2_hi, &scene.bnd[e.seg as usize])
            .filter(|c| c.key == 0.0)
            .map_or(f64::INFINITY, |c| c.dist);
    }
    ray_hit(w, rf.v, e.d, den).map_or(f64::INFINITY, f64::sqrt)
}
