//! The planar geometry of annotation shapes (vectors, the even-odd test) and the rules that make
//! a shape usable, shared by the annotation checks and the ground-truth generator.

use super::PointPx;

#[inline]
pub fn sub(a: PointPx, b: PointPx) -> PointPx {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
pub fn dot(a: PointPx, b: PointPx) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

#[inline]
pub fn cross(a: PointPx, b: PointPx) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// The x where the edge `vi`–`vj` crosses the horizontal line at `y`, if it crosses it under the
/// half-open rule of the even-odd (PNPOLY) test: exactly one endpoint strictly below `y`.
#[inline]
pub fn edge_crossing_x(vi: PointPx, vj: PointPx, y: f64) -> Option<f64> {
    if (vi[1] > y) != (vj[1] > y) {
        Some((vj[0] - vi[0]) * (y - vi[1]) / (vj[1] - vi[1]) + vi[0])
    } else {
        None
    }
}

/// Even-odd point-in-polygon test (the closing edge joins the last vertex to the first).
/// A point is inside when an odd number of edge crossings lie strictly to its right.
pub fn inside_even_odd(poly: &[PointPx], a: PointPx) -> bool {
    let mut inside = false;
    let mut j = poly.len().wrapping_sub(1);
    for i in 0..poly.len() {
        if let Some(x) = edge_crossing_x(poly[i], poly[j], a[1])
            && a[0] < x
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Coordinates beyond this magnitude (pixels) are treated like non-finite ones: they cannot be a
/// real annotation and would overflow the squared distances.
pub const MAX_COORD: f64 = 1e9;

/// Vertices within this distance (pixels) of one line make a polygon degenerate (about zero area).
pub const DEGENERATE_PX: f64 = 1e-6;

pub fn usable_point(p: &PointPx) -> bool {
    p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORD)
}

/// The polygon without consecutive repeated vertices (the closing repeat included).
pub fn dedup_closed(poly: &[PointPx]) -> Vec<PointPx> {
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
pub fn is_degenerate_polygon(poly: &[PointPx]) -> bool {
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
