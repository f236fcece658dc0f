//! The sanitised geometry of one annotation at the map's resolution: the trajectory segments, the
//! margin polygons that take part, and their edges (the boundary B).

use super::geometry::{Seg, cross, dot, sub};
use crate::recording::annotation::{DissectionAnnotation, PointPx};

/// Coordinates beyond this magnitude (pixels) are treated like non-finite ones: they cannot be a
/// real annotation and would overflow the squared distances.
pub(crate) const MAX_COORD: f64 = 1e9;

/// Vertices within this distance (pixels) of one line make a polygon degenerate (about zero area).
pub(crate) const DEGENERATE_PX: f64 = 1e-6;

pub(crate) fn usable_point(p: &PointPx) -> bool {
    p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORD)
}

/// The polygon without consecutive repeated vertices (the closing repeat included).
pub(crate) fn dedup_closed(poly: &[PointPx]) -> Vec<PointPx> {
    let mut out: Vec<PointPx> = Vec::with_capacity(poly.len());
    for p in poly {
        if out.last() != Some(p) {
            out.push(*p);
        }
    }
    while out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    out
}

/// Fewer than 3 distinct vertices, or every vertex within [`DEGENERATE_PX`] of one line.
pub(crate) fn is_degenerate_polygon(poly: &[PointPx]) -> bool {
    let v = dedup_closed(poly);
    if v.len() < 3 {
        return true;
    }
    let v0 = v[0];
    let far = v
        .iter()
        .copied()
        .max_by(|a, b| {
            let da = dot(sub(*a, v0), sub(*a, v0));
            let db = dot(sub(*b, v0), sub(*b, v0));
            da.total_cmp(&db)
        })
        .unwrap_or(v0);
    let axis = sub(far, v0);
    let len = dot(axis, axis).sqrt();
    if len.is_nan() || len == 0.0 {
        return true;
    }
    v.iter()
        .all(|p| (cross(sub(*p, v0), axis) / len).abs() <= DEGENERATE_PX)
}

/// What the generators read: only usable shapes, already in the target pixel frame.
#[derive(Debug, Clone)]
pub(crate) struct Scene {
    pub width: u32,
    pub height: u32,
    /// Segments of every usable trajectory (a one-point trajectory is a point segment).
    pub traj: Vec<Seg>,
    /// Edges of every usable margin polygon, closing edges included.
    pub bnd: Vec<Seg>,
    /// Usable margin polygons (open vertex lists; the last vertex joins the first).
    pub polygons: Vec<Vec<PointPx>>,
}

impl Scene {
    /// Scales `ann` to `width` x `height` and keeps the shapes that can take part: trajectories
    /// with at least one point, polygons that are not degenerate, none with a non-finite or
    /// out-of-range coordinate. [`super::validate`] reports everything left out.
    pub fn new(ann: &DissectionAnnotation, width: u32, height: u32) -> Scene {
        let ann = ann.scaled_to(width, height);
        let mut traj = Vec::new();
        for line in &ann.trajectories {
            if line.is_empty() || !line.iter().all(usable_point) {
                continue;
            }
            if line.len() == 1 {
                traj.push(Seg::new(line[0], line[0]));
            }
            traj.extend(line.windows(2).map(|w| Seg::new(w[0], w[1])));
        }
        let mut polygons = Vec::new();
        let mut bnd = Vec::new();
        for poly in &ann.safety_margins {
            if !poly.iter().all(usable_point) || is_degenerate_polygon(poly) {
                continue;
            }
            let n = poly.len();
            bnd.extend((0..n).map(|i| Seg::new(poly[i], poly[(i + 1) % n])));
            polygons.push(poly.clone());
        }
        Scene {
            width,
            height,
            traj,
            bnd,
            polygons,
        }
    }

    /// Nothing can be inside the dissection area, or no pixel can have a confidence.
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0 || self.traj.is_empty() || self.polygons.is_empty()
    }
}
