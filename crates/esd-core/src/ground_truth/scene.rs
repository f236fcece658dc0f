//! The sanitised geometry of one annotation at the map's resolution: the trajectory segments, the
//! margin polygons that take part, and their edges (the boundary B).

use super::geometry::Seg;
use crate::annotation::shape::{is_degenerate_polygon, usable_point};
use crate::annotation::{DissectionAnnotation, PointPx};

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
    /// out-of-range coordinate. [`crate::annotation::validate`] reports everything left out.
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
