//! The brute-force reference of the confidence map: for every pixel, every polygon, every segment.
//!
//! Test and benchmark support, not an API: it is slow (O(pixels · segments)) on purpose, with no
//! spatial index and no pruning, so that it is obviously the algorithm of docs/design.md#ground-truth. It shares the
//! per-segment primitives of [`super::geometry`] with the fast generator (so the two agree to the
//! bit) and the sanitising of the annotation.

use super::geometry::{
    Cand, ON_TRAJECTORY_PX, Reference, candidate, confidence, dist2_to_segment, inside_even_odd,
    keep_best, nearest_on_segment,
};
use super::scene::Scene;
use super::{ConfidenceMap, GtOptions};
use crate::annotation::DissectionAnnotation;

/// The confidence map of `ann` at `width` x `height`, computed pixel by pixel over all segments.
pub fn confidence_map(
    ann: &DissectionAnnotation,
    width: u32,
    height: u32,
    opts: &GtOptions,
) -> ConfidenceMap {
    let scene = Scene::new(ann, width, height);
    let kappa = opts.effective_kappa();
    let mut values = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let a = [f64::from(x) + 0.5, f64::from(y) + 0.5];
            values.push(pixel(&scene, kappa, a));
        }
    }
    ConfidenceMap {
        width,
        height,
        values,
    }
}

fn pixel(scene: &Scene, kappa: f64, a: [f64; 2]) -> f32 {
    // 1. the dissection area: inside any margin polygon (even-odd rule)
    if !scene.polygons.iter().any(|p| inside_even_odd(p, a)) {
        return 0.0;
    }
    // 2. the calibration point: the nearest point of any trajectory segment (first segment wins
    //    an exact tie)
    let mut best_t: Option<(f64, [f64; 2])> = None;
    for s in &scene.traj {
        let (d2, n) = nearest_on_segment(a, s);
        if best_t.is_none_or(|(b, _)| d2 < b) {
            best_t = Some((d2, n));
        }
    }
    let Some((dt2, t)) = best_t else {
        return 0.0;
    };
    // 3. the distance to the boundary
    let d_min = scene
        .bnd
        .iter()
        .map(|s| dist2_to_segment(a, s))
        .fold(f64::INFINITY, f64::min)
        .sqrt();
    let rf = Reference::new(a, t, dt2);
    if rf.dt <= ON_TRAJECTORY_PX || d_min <= 0.0 {
        return confidence(rf.dt, d_min, None);
    }
    // 4. the candidate with the smallest angle to a - t within kappa · d_min
    let r = kappa * d_min;
    let mut best: Option<Cand> = None;
    for s in &scene.bnd {
        keep_best(&mut best, candidate(a, &rf, r * r, s));
    }
    confidence(rf.dt, d_min, best)
}
