//! Rasterises one synthetic endoscope frame: tissue layers, instruments, light, smoke, lens mask.
//!
//! The lit tissue surface (layers, mottle, relief, gloss, smoke weight) is smooth almost
//! everywhere, and it is most of the work: it is computed on a grid at every [`grid_step`]-th pixel
//! in x and y and interpolated between, except in the blocks at a corner of which the surface bends by
//! more than [`BEND_WITHIN`] (the cut line, the layer edges, vessels, highlight rims), which are
//! computed at every pixel. The instruments, their shadows, the light they get and the lens edge are drawn at
//! every pixel. The cut's boundary curve is tabulated once per frame.

use image::RgbImage;

use super::scene::{Affine, Clip, Instrument, Scene, SceneState, smoothstep};

type Rgb = [f64; 3];

const MUCOSA: Rgb = [0.80, 0.46, 0.40];
const FLAP: Rgb = [0.66, 0.70, 0.84];
const SUBMUCOSA: Rgb = [0.70, 0.80, 0.93];
const SUB_FIBRE: Rgb = [0.90, 0.93, 0.97];
const MUSCLE: Rgb = [0.60, 0.17, 0.15];
const MUSCLE_LIGHT: Rgb = [0.74, 0.30, 0.26];
const VESSEL: Rgb = [0.52, 0.12, 0.16];
const SHADOW: Rgb = [0.22, 0.07, 0.07];
const BURN: Rgb = [0.30, 0.19, 0.12];
const SMOKE: Rgb = [0.88, 0.86, 0.84];
const SHEATH: Rgb = [0.13, 0.15, 0.19];
const ELECTRODE: Rgb = [0.80, 0.82, 0.85];
const STEEL: Rgb = [0.62, 0.64, 0.67];

#[inline]
fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
fn scale(a: Rgb, k: f64) -> Rgb {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// The tissue colour at a tissue point (before light and instruments), `mottle` the mottle field
/// there. A layer that a mix gives weight exactly 0 is not computed: `mix(a, b, 0.0)` is `a`,
/// bit for bit, so the frame is the same as if it were.
fn tissue(
    clip: &Clip,
    boundary: &BoundaryTable,
    state: &SceneState,
    q: [f64; 2],
    h: f64,
    mottle: f64,
) -> Rgb {
    let f = &clip.fields;
    let c = clip.to_clip(q);
    let d = boundary.distance(clip, c);
    // Vessels: the zero crossings of smooth noise form a continuous branching network.
    let vessels = f64::from(f.vessels.sample(q)).abs();
    let vessel_w = smoothstep(0.035, 0.012, vessels);

    // Normal mucosa, at the pocket's entrance and beyond the flap.
    let mut mucosa = mix(MUCOSA, scale(MUCOSA, 0.82), 0.5 + 0.5 * mottle);
    mucosa = mix(mucosa, VESSEL, 0.55 * vessel_w);

    // The pocket fades into normal mucosa beyond the ends of the cut line and above the flap.
    let band = clip.band_top_px;
    let w_px = clip.u_end - clip.u_start;
    let pocket = smoothstep(clip.u_start - 0.25 * w_px, clip.u_start, c[0])
        * smoothstep(clip.u_end + 0.25 * w_px, clip.u_end, c[0])
        * smoothstep(-band - 0.45 * h, -band - 0.25 * h, d);
    if pocket == 0.0 {
        return mucosa;
    }

    // The dissection front is V-shaped: furthest ahead on the boundary, at the knife.
    let front = state.knife_u - 0.3 * h * (1.0 - (-d.abs() / (0.12 * h)).exp());
    let cut = smoothstep(front + 0.006 * h, front - 0.006 * h, c[0]);
    let fibre = f64::from(f.fibres.sample([c[1], c[0]]));
    // The submucosa being dissected: stretched fibres across the gap, or the open gap once cut.
    let intact = mix(SUBMUCOSA, SUB_FIBRE, smoothstep(0.1, 0.6, fibre));
    let gap = mix(SHADOW, scale(SUBMUCOSA, 0.55), smoothstep(0.0, -band, d));
    let sub = mix(intact, gap, cut);

    let mut colour = if d < -band {
        // Above the cut: the lifted flap's underside (submucosa with vessels).
        let mut flap = mix(FLAP, scale(FLAP, 0.86), 0.5 + 0.5 * mottle);
        flap = mix(flap, VESSEL, 0.35 * vessel_w);
        mix(sub, flap, smoothstep(-band, -band - 0.01 * h, d))
    } else if d < 0.0 {
        sub
    } else {
        // Below: the muscle layer, exposed where cut, shining through the submucosa where not.
        let stripes = f64::from(f.fibres.sample(c));
        let mut muscle = mix(MUSCLE, MUSCLE_LIGHT, smoothstep(-0.4, 0.6, stripes));
        if cut != 0.0 {
            let burn = f64::from(f.burns.sample(c));
            muscle = mix(
                muscle,
                BURN,
                cut * smoothstep(0.25, 0.45, burn) * smoothstep(0.05 * h, 0.0, d),
            );
        }
        let covered = mix(muscle, SUBMUCOSA, 0.55);
        let muscle = mix(covered, muscle, cut);
        mix(sub, muscle, smoothstep(0.0, 0.004 * h, d))
    };
    // The cut line is a dark crevice.
    // (Beyond 5 widths the crevice's weight, exp(-25) < 1e-10, is nothing on 0..255.)
    if cut != 0.0 && d.abs() < 5.0 * 0.006 * h {
        colour = scale(
            colour,
            1.0 - 0.45 * cut * (-(d / (0.006 * h)).powi(2)).exp(),
        );
    }

    if let Some((dist, along)) = clip.branch_distance(c) {
        let hw = clip.branch.map_or(0.0, |b| b.half_width_px);
        let inside = smoothstep(hw, hw * 0.6, dist) * smoothstep(-0.1, 0.05, along);
        let lateral = mix(SUBMUCOSA, SUB_FIBRE, smoothstep(0.2, 0.7, fibre));
        colour = mix(colour, lateral, inside);
    }

    mix(mucosa, colour, pocket)
}

/// The clip's boundary (`v` and slope at `u`) tabulated at every pixel of `u` that the frame
/// covers, interpolated between: one sine and cosine per pixel of `u` instead of per pixel of the
/// frame (the boundary's wavelength is hundreds of pixels, so it is off by far less than 1e-3 px).
struct BoundaryTable {
    u0: f64,
    at: Vec<(f64, f64)>,
}

impl BoundaryTable {
    /// For the tissue points of image pixels in `[0, w] x [0, h]` (plus `margin` pixels).
    fn new(clip: &Clip, tissue_from_image: &Affine, w: f64, h: f64, margin: f64) -> BoundaryTable {
        let us = [
            [-margin, -margin],
            [w + margin, -margin],
            [-margin, h + margin],
            [w + margin, h + margin],
        ]
        .map(|p| clip.to_clip(tissue_from_image.apply(p))[0]);
        let lo = us.iter().copied().fold(f64::INFINITY, f64::min).floor() - 1.0;
        let hi = us.iter().copied().fold(f64::NEG_INFINITY, f64::max).ceil() + 1.0;
        let n = ((hi - lo).max(0.0) as usize + 2).min(1 << 20);
        BoundaryTable {
            u0: lo,
            at: (0..n).map(|i| clip.boundary(lo + i as f64)).collect(),
        }
    }

    /// [`Clip::distance_to_boundary`] with the boundary from the table (exact outside it).
    #[inline]
    fn distance(&self, clip: &Clip, c: [f64; 2]) -> f64 {
        let x = c[0] - self.u0;
        let i = x as usize;
        let at_u = match (x >= 0.0, self.at.get(i), self.at.get(i + 1)) {
            (true, Some(a), Some(b)) => {
                let t = x - i as f64;
                (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
            }
            _ => clip.boundary(c[0]),
        };
        Clip::distance_to_boundary(c, at_u)
    }
}

/// An instrument's outline in one frame: a tapered shaft, a thin tip part, optional jaws.
struct Shape {
    entry: [f64; 2],
    tip: [f64; 2],
    axis: [f64; 2],
    len: f64,
    radius_entry: f64,
    radius_tip: f64,
    tip_len: f64,
    body: Rgb,
    tip_colour: Rgb,
    /// Unit directions and length of the jaws (grasper only).
    jaws: Option<([[f64; 2]; 2], f64)>,
    /// Bounding box (min x, min y, max x, max y), pixels.
    bbox: [f64; 4],
}

impl Shape {
    fn new(inst: &Instrument, body: Rgb, tip_colour: Rgb, tip_len: f64) -> Shape {
        let (e, t) = (inst.entry_px, inst.tip_px);
        let axis = [t[0] - e[0], t[1] - e[1]];
        let len = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt().max(1e-6);
        let dir = [axis[0] / len, axis[1] / len];
        let jaw_len = 2.5 * inst.radius_tip_px;
        let jaws = (inst.opening_rad > 0.0).then(|| {
            let jaw = |sign: f64| {
                let (sn, cs) = (sign * inst.opening_rad).sin_cos();
                [dir[0] * cs - dir[1] * sn, dir[0] * sn + dir[1] * cs]
            };
            ([jaw(-1.0), jaw(1.0)], jaw_len)
        });
        let r = inst.radius_entry_px.max(inst.radius_tip_px) + jaw_len + 2.0;
        Shape {
            entry: e,
            tip: t,
            axis,
            len,
            radius_entry: inst.radius_entry_px,
            radius_tip: inst.radius_tip_px,
            tip_len,
            body,
            tip_colour,
            jaws,
            bbox: [
                e[0].min(t[0]) - r,
                e[1].min(t[1]) - r,
                e[0].max(t[0]) + r,
                e[1].max(t[1]) + r,
            ],
        }
    }

    /// The x interval of row `y` outside which the instrument covers nothing (empty: lo > hi):
    /// within the widest radius (plus the edge's pixel and one to spare) of the part of the axis
    /// near the row, or within reach of the jaws around the tip.
    fn row_span(&self, y: f64) -> (f64, f64) {
        let (e, t) = (self.entry, self.tip);
        let r = self.radius_entry.max(self.radius_tip) + 2.0;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let dy = t[1] - e[1];
        let (s0, s1) = if dy.abs() < 1e-9 {
            if (y - e[1]).abs() <= r {
                (0.0, 1.0)
            } else {
                (1.0, 0.0)
            }
        } else {
            let (a, b) = ((y - r - e[1]) / dy, (y + r - e[1]) / dy);
            (a.min(b).max(0.0), a.max(b).min(1.0))
        };
        if s0 <= s1 {
            let (xa, xb) = (e[0] + s0 * (t[0] - e[0]), e[0] + s1 * (t[0] - e[0]));
            lo = xa.min(xb) - r;
            hi = xa.max(xb) + r;
            // ... and within `r` of the axis's line: a band `r * len / |dy|` either side of where
            // the line crosses the row (tighter than the above for a slanted shaft).
            if dy.abs() >= 1e-9 {
                let x_line = e[0] + (y - e[1]) * (t[0] - e[0]) / dy;
                let half = r * self.len / dy.abs();
                lo = lo.max(x_line - half);
                hi = hi.min(x_line + half);
            }
        }
        if let Some((_, jaw_len)) = self.jaws {
            let rj = jaw_len + self.radius_tip + 2.0;
            if (y - t[1]).abs() <= rj {
                lo = lo.min(t[0] - rj);
                hi = hi.max(t[0] + rj);
            }
        }
        (lo, hi)
    }

    /// Distance from `p` to the nearest part, that part's radius and colour, if `p` is covered.
    #[inline]
    fn nearest(&self, p: [f64; 2]) -> Option<(f64, f64, Rgb)> {
        if p[0] < self.bbox[0] || p[0] > self.bbox[2] || p[1] < self.bbox[1] || p[1] > self.bbox[3]
        {
            return None;
        }
        let (e, a) = (self.entry, self.axis);
        let s =
            (((p[0] - e[0]) * a[0] + (p[1] - e[1]) * a[1]) / (self.len * self.len)).clamp(0.0, 1.0);
        let closest = [e[0] + s * a[0], e[1] + s * a[1]];
        let dist = ((p[0] - closest[0]).powi(2) + (p[1] - closest[1]).powi(2)).sqrt();
        let (radius, colour) = if (1.0 - s) * self.len < self.tip_len {
            (self.radius_tip * 0.35, self.tip_colour)
        } else {
            (
                self.radius_entry + (self.radius_tip - self.radius_entry) * s,
                self.body,
            )
        };
        let mut best = (dist, radius, colour);
        if let Some((dirs, jaw_len)) = self.jaws {
            let rel = [p[0] - self.tip[0], p[1] - self.tip[1]];
            let rj = self.radius_tip * 0.35;
            for jd in dirs {
                let along = (rel[0] * jd[0] + rel[1] * jd[1]).clamp(0.0, jaw_len);
                let dj =
                    ((rel[0] - along * jd[0]).powi(2) + (rel[1] - along * jd[1]).powi(2)).sqrt();
                if dj / rj < best.0 / best.1 {
                    best = (dj, rj, self.tip_colour);
                }
            }
        }
        (best.0 < best.1 + 1.0).then_some(best)
    }

    /// Whether the instrument covers pixel `p` (its shadow: no shading needed).
    #[inline]
    fn covers(&self, p: [f64; 2]) -> bool {
        self.nearest(p).is_some()
    }

    /// Coverage and shaded colour at pixel `p`, if the instrument covers it.
    #[inline]
    fn at(&self, p: [f64; 2]) -> Option<(f64, Rgb)> {
        let (dist, radius, colour) = self.nearest(p)?;
        let alpha = (radius + 0.5 - dist).clamp(0.0, 1.0);
        let n = (dist / radius).min(1.0);
        // Cylinder shading with a specular stripe.
        let shade = 0.35 + 0.65 * (1.0 - n * n).sqrt() + 0.6 * (-((n - 0.35) / 0.12).powi(2)).exp();
        Some((alpha, scale(colour, shade)))
    }
}

/// The lit tissue surface at a pixel, before the instruments: the colour that an instrument's
/// shadow scales (`[0..3]`), the gloss added on top as white (`[3]`), the smoke's weight (`[4]`).
type Surface = [f64; 5];

/// Largest second difference of the surface grid (any component, along x or y, over 2 pixels) at
/// the corners of a 2x2 block that is interpolated; a block where the surface bends more is
/// computed at every pixel. Interpolating halfway is then off by about an eighth of it: 0.1 keeps
/// that near 3/255 of full scale, below what the JPEG at quality 75 changes. Measured against
/// every pixel computed (1300x1024, seed 12, t = 0.5, 3, 5.5 s): 54.6-56.3 dB PSNR, 99.9% of
/// the values within 3-5 levels (0.03 gave 58.5-59.5 dB and cost ~20% more time).
pub const BEND_WITHIN: f64 = 0.1;

/// Renders the frame at `state` into `image` (its size is the scene's) on this thread: frames
/// are rendered in parallel, one per worker.
pub fn render(scene: &Scene, state: &SceneState, image: &mut RgbImage) {
    let (w, hh) = (image.width() as usize, image.height() as usize);
    let h = f64::from(scene.config.height);
    let (clip, tissue_from_image) = (&scene.clips[state.clip], state.image_from_tissue.inverse());
    let w_px = f64::from(scene.config.width);
    let frame = Frame {
        state,
        clip,
        boundary: BoundaryTable::new(clip, &tissue_from_image, w_px, h, 8.0),
        tissue_from_image,
        knife: Shape::new(&state.knife, SHEATH, ELECTRODE, 0.035 * h),
        grasper: Shape::new(&state.grasper, STEEL, STEEL, 0.0),
        w: w_px,
        h,
    };
    // The surface at every `step`-th pixel in x and y, to a grid point at or past the last pixel.
    let step = grid_step(scene.config.height);
    let (gw, gh) = ((w - 1) / step + 2, (hh - 1) / step + 2);
    let mut grid: Vec<Surface> = Vec::with_capacity(gw * gh);
    for j in 0..gh {
        let py = (step * j) as f64 + 0.5;
        let light_y = frame.light_y(py);
        for i in 0..gw {
            grid.push(frame.surface([(step * i) as f64 + 0.5, py], light_y));
        }
    }
    let bends = bends(&grid, gw, gh);
    let grid = Grid {
        step,
        gw,
        surface: &grid,
        bends: &bends,
    };
    let buffer: &mut [u8] = image;
    for (y, row) in buffer.chunks_mut(w * 3).enumerate() {
        render_row(&frame, &grid, y, row);
    }
}

/// Pixels between the surface's grid points: 4 from 768 rows up (the scene's features scale with
/// the height: the thinnest, the cut line and the layer edges, are then 4 to 6 pixels wide), else 2.
pub fn grid_step(height: u32) -> usize {
    if height >= 768 { 4 } else { 2 }
}

/// The surface on its grid, and where it bends.
struct Grid<'a> {
    step: usize,
    /// Grid points per row.
    gw: usize,
    surface: &'a [Surface],
    bends: &'a [bool],
}

/// What every row of one frame shares.
struct Frame<'a> {
    state: &'a SceneState,
    clip: &'a Clip,
    boundary: BoundaryTable,
    tissue_from_image: Affine,
    knife: Shape,
    grasper: Shape,
    w: f64,
    h: f64,
}

impl Frame<'_> {
    /// The part of the light's falloff that depends on the row.
    #[inline]
    fn light_y(&self, py: f64) -> f64 {
        ((py - self.h / 2.0) / (0.62 * self.h)).powi(2)
    }

    #[inline]
    fn light(&self, px: f64, light_y: f64) -> f64 {
        let r2 = ((px - self.w / 2.0) / (0.62 * self.w)).powi(2) + light_y;
        (1.08 - 0.75 * r2).max(0.05)
    }

    /// The lit tissue surface at pixel `p` (without the instruments and their shadows).
    #[inline]
    fn surface(&self, p: [f64; 2], light_y: f64) -> Surface {
        let (clip, state, h) = (self.clip, self.state, self.h);
        let q = self.tissue_from_image.apply(p);
        let f = &clip.fields;
        let mottle = f.mottle.sample(q);
        let colour = tissue(clip, &self.boundary, state, q, h, f64::from(mottle));
        let light = self.light(p[0], light_y);
        // Relief: light from the lens over the mottled surface, and wet specular highlights.
        let relief = f64::from(f.mottle.sample([q[0] + 0.02 * h, q[1] + 0.02 * h]) - mottle);
        let gloss = f64::from(f.gloss.sample(q));
        let highlight = smoothstep(0.62, 0.8, gloss) * (light * light * light).min(1.0);
        let white = 0.8 * highlight;
        let k = light * (1.0 - 1.5 * relief) * (1.0 - white);
        // Surgical smoke drifting upwards.
        let smoke = if state.smoke > 0.005 {
            let sq = [q[0], q[1] + 0.08 * h * state.t_s];
            let n = f64::from(f.smoke.sample(sq));
            (state.smoke * (0.6 + 0.8 * n)).clamp(0.0, 0.6)
        } else {
            0.0
        };
        [colour[0] * k, colour[1] * k, colour[2] * k, white, smoke]
    }
}

/// Whether the surface bends by more than [`BEND_WITHIN`] at each grid point: its largest second
/// difference along x or y (one-sided at the border), any component.
fn bends(grid: &[Surface], gw: usize, gh: usize) -> Vec<bool> {
    let at = |i: usize, j: usize| &grid[j * gw + i];
    let mut out = Vec::with_capacity(grid.len());
    for j in 0..gh {
        let (ju, jd) = (j.saturating_sub(1), (j + 1).min(gh - 1));
        for i in 0..gw {
            let (il, ir) = (i.saturating_sub(1), (i + 1).min(gw - 1));
            let (c, l, r, u, d) = (at(i, j), at(il, j), at(ir, j), at(i, ju), at(i, jd));
            out.push((0..5).any(|k| {
                (l[k] - 2.0 * c[k] + r[k]).abs() > BEND_WITHIN
                    || (u[k] - 2.0 * c[k] + d[k]).abs() > BEND_WITHIN
            }));
        }
    }
    out
}

fn render_row(frame: &Frame<'_>, grid: &Grid<'_>, y: usize, row: &mut [u8]) {
    let Frame {
        knife,
        grasper,
        w,
        h,
        ..
    } = frame;
    let (w, h) = (*w, *h);
    let py = y as f64 + 0.5;
    let light_y = frame.light_y(py);
    let corner = 0.2 * h;
    let dy = (corner - py).max(py - (h - corner)).max(0.0);
    let shadow_offset = [0.02 * h, 0.03 * h];
    let behind_y = py - shadow_offset[1];
    // Where on this row each instrument, and each one's shadow, can be.
    let (grasper_shadow, knife_shadow) = (grasper.row_span(behind_y), knife.row_span(behind_y));
    let (grasper_span, knife_span) = (grasper.row_span(py), knife.row_span(py));
    let within = |x: f64, (lo, hi): (f64, f64)| x >= lo && x <= hi;
    // The grid rows above and below this row, and the weight of the lower one.
    let (step, gw) = (grid.step, grid.gw);
    let (j, wy) = (y / step, (y % step) as f64 / step as f64);
    let rows = |v: usize| (j + v) * gw..(j + v + 1) * gw;
    let (top, bottom) = (&grid.surface[rows(0)], &grid.surface[rows(1)]);
    // Whether each block of the row pair is computed at every pixel.
    let (bent_top, bent_bottom) = (&grid.bends[rows(0)], &grid.bends[rows(1)]);
    let exact: Vec<bool> = (0..gw - 1)
        .map(|i| bent_top[i] || bent_top[i + 1] || bent_bottom[i] || bent_bottom[i + 1])
        .collect();
    // The surface interpolated down to this row at every grid column: a pixel then only
    // interpolates across.
    let at_row: Vec<Surface> = top
        .iter()
        .zip(bottom)
        .map(|(a, c)| std::array::from_fn(|k| a[k] + (c[k] - a[k]) * wy))
        .collect();
    // The pixel's block (`i`) and place in it (`k`), counted rather than divided.
    let (mut i, mut k) = (0usize, 0usize);
    let per_step = 1.0 / step as f64;
    for (x, out) in row.chunks_exact_mut(3).enumerate() {
        if k == step {
            (i, k) = (i + 1, 0);
        }
        // (A power of two: `k / step` exactly.)
        let wx = k as f64 * per_step;
        k += 1;
        let p = [x as f64 + 0.5, py];
        // The endoscope's rounded-rectangle field of view.
        let dx = (corner - p[0]).max(p[0] - (w - corner)).max(0.0);
        let outside = if dx == 0.0 && dy == 0.0 {
            -corner
        } else {
            (dx * dx + dy * dy).sqrt() - corner
        };
        if outside > 1.0 {
            out.copy_from_slice(&[0, 0, 0]);
            continue;
        }
        let s: Surface = if wx == 0.0 && wy == 0.0 {
            top[i]
        } else if exact[i] {
            frame.surface(p, light_y)
        } else {
            let (left, right) = (&at_row[i], &at_row[i + 1]);
            std::array::from_fn(|k| left[k] + (right[k] - left[k]) * wx)
        };
        // Instruments' shadows on the tissue, then the instruments.
        let behind = [p[0] - shadow_offset[0], behind_y];
        let shade = if (within(behind[0], grasper_shadow) && grasper.covers(behind))
            || (within(behind[0], knife_shadow) && knife.covers(behind))
        {
            0.7
        } else {
            1.0
        };
        let mut colour = [
            shade * s[0] + s[3],
            shade * s[1] + s[3],
            shade * s[2] + s[3],
        ];
        let (on_grasper, on_knife) = (within(p[0], grasper_span), within(p[0], knife_span));
        if on_grasper || on_knife {
            let light = frame.light(p[0], light_y);
            if let Some((a, c)) = on_grasper.then(|| grasper.at(p)).flatten() {
                colour = mix(colour, scale(c, light.max(0.4)), a);
            }
            if let Some((a, c)) = on_knife.then(|| knife.at(p)).flatten() {
                colour = mix(colour, scale(c, light.max(0.5)), a);
            }
        }
        if s[4] != 0.0 {
            colour = mix(colour, SMOKE, s[4]);
        }
        // (`smoothstep(1, -2, x)` is exactly 1 from x = -2 in.)
        let edge = if outside <= -2.0 {
            1.0
        } else {
            smoothstep(1.0, -2.0, outside)
        };
        for (o, c) in out.iter_mut().zip(colour) {
            *o = (c * edge * 255.0).clamp(0.0, 255.0) as u8;
        }
    }
}
