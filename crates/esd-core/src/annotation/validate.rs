//! Checks of an annotation before its map is trusted: what is wrong with it, shape by shape.
//!
//! The generators never fail on a bad annotation; they leave unusable shapes out (see
//! [`crate::ground_truth::confidence_map`]). [`validate`] says what was left out and what looks wrong.

use serde::{Deserialize, Serialize};

use super::shape::{
    MAX_COORD, cross, dedup_closed, inside_even_odd, is_degenerate_polygon, sub, usable_point,
};
use super::{DissectionAnnotation, PointPx};

/// Which list of the annotation a problem is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    Trajectory,
    SafetyMargin,
}

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Shape::Trajectory => "trajectory",
            Shape::SafetyMargin => "safety margin",
        })
    }
}

/// One thing wrong with an annotation. Indices are positions in `trajectories` /
/// `safety_margins` (and in the shape's vertex list), from 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "problem", rename_all = "snake_case")]
pub enum AnnotationProblem {
    /// The pixel frame has no pixels.
    #[error("image size {width}x{height} has no pixels")]
    EmptyImage { width: u32, height: u32 },
    /// No trajectory at all: the map is all zero.
    #[error("the annotation has no trajectory")]
    NoTrajectories,
    /// No safety margin at all: the map is all zero.
    #[error("the annotation has no safety margin")]
    NoSafetyMargins,
    /// A NaN or infinite coordinate; the shape is left out of the map.
    #[error("{shape} {index}: vertex {vertex} has a non-finite coordinate")]
    NonFiniteCoordinate {
        shape: Shape,
        index: usize,
        vertex: usize,
    },
    /// A coordinate beyond ±1e9 px; the shape is left out of the map.
    #[error("{shape} {index}: vertex {vertex} is out of range ({x}, {y})")]
    CoordinateOutOfRange {
        shape: Shape,
        index: usize,
        vertex: usize,
        x: f64,
        y: f64,
    },
    /// Fewer than 2 points. One point is still used as a calibration point; none leaves the
    /// trajectory out.
    #[error("trajectory {index} has {points} point(s), at least 2 are needed")]
    TrajectoryTooShort { index: usize, points: usize },
    /// Every point of the trajectory is the same.
    #[error("trajectory {index} has zero length")]
    ZeroLengthTrajectory { index: usize },
    /// Fewer than 3 distinct vertices, or all vertices on one line (about zero area); the
    /// polygon is left out of the map.
    #[error("safety margin {index} is degenerate ({vertices} distinct vertices, about zero area)")]
    DegeneratePolygon { index: usize, vertices: usize },
    /// Two edges cross or overlap (the map still uses the even-odd rule).
    #[error("safety margin {index} intersects itself: edges {edge_a} and {edge_b}")]
    SelfIntersectingPolygon {
        index: usize,
        edge_a: usize,
        edge_b: usize,
    },
    /// The polygon does not overlap the image.
    #[error("safety margin {index} lies outside the {width}x{height} image")]
    PolygonOutsideImage {
        index: usize,
        width: u32,
        height: u32,
    },
    /// No part of the trajectory is inside any (usable) safety margin.
    #[error("trajectory {index} lies outside every safety margin")]
    TrajectoryOutsideMargins { index: usize },
}

fn coordinate_problem(shape: Shape, index: usize, pts: &[PointPx]) -> Option<AnnotationProblem> {
    pts.iter().enumerate().find_map(|(vertex, p)| {
        if !p.iter().all(|v| v.is_finite()) {
            Some(AnnotationProblem::NonFiniteCoordinate {
                shape,
                index,
                vertex,
            })
        } else if !usable_point(p) {
            debug_assert!(p.iter().any(|v| v.abs() > MAX_COORD));
            Some(AnnotationProblem::CoordinateOutOfRange {
                shape,
                index,
                vertex,
                x: p[0],
                y: p[1],
            })
        } else {
            None
        }
    })
}

fn orient(a: PointPx, b: PointPx, c: PointPx) -> f64 {
    cross(sub(b, a), sub(c, a))
}

fn on_segment(a: PointPx, b: PointPx, p: PointPx) -> bool {
    p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

/// Whether the closed segments `ab` and `cd` share a point.
fn segments_touch(a: PointPx, b: PointPx, c: PointPx, d: PointPx) -> bool {
    let o1 = orient(a, b, c);
    let o2 = orient(a, b, d);
    let o3 = orient(c, d, a);
    let o4 = orient(c, d, b);
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && on_segment(a, b, c))
        || (o2 == 0.0 && on_segment(a, b, d))
        || (o3 == 0.0 && on_segment(c, d, a))
        || (o4 == 0.0 && on_segment(c, d, b))
}

/// The first pair of edges of a (deduplicated, >= 3 vertices) polygon that cross, overlap, or
/// fold back onto each other.
fn self_intersection(v: &[PointPx]) -> Option<(usize, usize)> {
    let n = v.len();
    let edge = |i: usize| (v[i], v[(i + 1) % n]);
    for i in 0..n {
        let (a, b) = edge(i);
        // the next edge shares vertex b: it only intersects by folding back along this one
        let (_, c) = edge((i + 1) % n);
        if orient(a, b, c) == 0.0
            && (c[0] - b[0]) * (a[0] - b[0]) + (c[1] - b[1]) * (a[1] - b[1]) > 0.0
        {
            return Some((i, (i + 1) % n));
        }
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing vertex, checked as (n-1, 0) above
            }
            let (c, d) = edge(j);
            if segments_touch(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

/// Whether any point of the polyline is inside the polygon (a vertex inside, or a segment
/// crossing an edge).
fn polyline_meets_polygon(line: &[PointPx], poly: &[PointPx]) -> bool {
    if line.iter().any(|p| inside_even_odd(poly, *p)) {
        return true;
    }
    let n = poly.len();
    line.windows(2)
        .any(|s| (0..n).any(|i| segments_touch(s[0], s[1], poly[i], poly[(i + 1) % n])))
}

/// Every problem of `ann` in its own pixel frame, in a stable order (image, lists, trajectories,
/// margins, then trajectories against margins). Empty for a clean annotation.
pub fn validate(ann: &DissectionAnnotation) -> Vec<AnnotationProblem> {
    let mut out = Vec::new();
    let (w, h) = (ann.image_width, ann.image_height);
    if w == 0 || h == 0 {
        out.push(AnnotationProblem::EmptyImage {
            width: w,
            height: h,
        });
    }
    if ann.trajectories.is_empty() {
        out.push(AnnotationProblem::NoTrajectories);
    }
    if ann.safety_margins.is_empty() {
        out.push(AnnotationProblem::NoSafetyMargins);
    }

    let mut usable_traj = Vec::new();
    for (index, line) in ann.trajectories.iter().enumerate() {
        if let Some(p) = coordinate_problem(Shape::Trajectory, index, line) {
            out.push(p);
            continue;
        }
        if line.len() < 2 {
            out.push(AnnotationProblem::TrajectoryTooShort {
                index,
                points: line.len(),
            });
        } else if line.iter().all(|p| *p == line[0]) {
            out.push(AnnotationProblem::ZeroLengthTrajectory { index });
        }
        if !line.is_empty() {
            usable_traj.push((index, line));
        }
    }

    let mut usable_poly = Vec::new();
    for (index, poly) in ann.safety_margins.iter().enumerate() {
        if let Some(p) = coordinate_problem(Shape::SafetyMargin, index, poly) {
            out.push(p);
            continue;
        }
        if is_degenerate_polygon(poly) {
            out.push(AnnotationProblem::DegeneratePolygon {
                index,
                vertices: distinct_vertices(poly),
            });
            continue;
        }
        let v = dedup_closed(poly);
        if let Some((edge_a, edge_b)) = self_intersection(&v) {
            out.push(AnnotationProblem::SelfIntersectingPolygon {
                index,
                edge_a,
                edge_b,
            });
        }
        let (lo, hi) = bbox(&v);
        if hi[0] <= 0.0 || hi[1] <= 0.0 || lo[0] >= f64::from(w) || lo[1] >= f64::from(h) {
            out.push(AnnotationProblem::PolygonOutsideImage {
                index,
                width: w,
                height: h,
            });
        }
        usable_poly.push(v);
    }

    if !usable_poly.is_empty() {
        for (index, line) in usable_traj {
            if !usable_poly.iter().any(|p| polyline_meets_polygon(line, p)) {
                out.push(AnnotationProblem::TrajectoryOutsideMargins { index });
            }
        }
    }
    out
}

fn distinct_vertices(poly: &[PointPx]) -> usize {
    let mut v: Vec<PointPx> = poly.to_vec();
    v.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    v.dedup();
    v.len()
}

fn bbox(v: &[PointPx]) -> (PointPx, PointPx) {
    v.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}
