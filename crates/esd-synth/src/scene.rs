//! The synthetic procedure over time: clips, dissection geometry, instruments, camera drift, smoke.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use esd_core::annotation::{DissectionAnnotation, PointPx};
use esd_recording::messages::CameraModelMsg;

use super::field::{Field, Pattern};

/// What the scene is generated for.
#[derive(Debug, Clone)]
pub struct SceneConfig {
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    /// Length of one clip (one dissection line) in seconds.
    pub clip_duration_s: f64,
    /// Length of the whole recording in seconds.
    pub duration_s: f64,
}

/// The dissection cases the paper's algorithm has to handle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClipKind {
    /// A gently undulating submucosa/muscle boundary.
    Straight,
    /// A strongly curved band.
    Curved,
    /// A lateral incision branching off: two trajectories while the knife is before the branch.
    Branch,
}

/// A 2-D affine map `p = m · q + t`.
#[derive(Debug, Clone, Copy)]
pub struct Affine {
    pub m: [[f64; 2]; 2],
    pub t: [f64; 2],
}

impl Affine {
    #[inline]
    pub fn apply(&self, q: [f64; 2]) -> [f64; 2] {
        [
            self.m[0][0] * q[0] + self.m[0][1] * q[1] + self.t[0],
            self.m[1][0] * q[0] + self.m[1][1] * q[1] + self.t[1],
        ]
    }

    pub fn inverse(&self) -> Affine {
        let [[a, b], [c, d]] = self.m;
        let det = a * d - b * c;
        let m = [[d / det, -b / det], [-c / det, a / det]];
        let t = [
            -(m[0][0] * self.t[0] + m[0][1] * self.t[1]),
            -(m[1][0] * self.t[0] + m[1][1] * self.t[1]),
        ];
        Affine { m, t }
    }
}

/// The noise fields of one clip's tissue.
pub struct Fields {
    pub mottle: Field,
    pub vessels: Field,
    pub gloss: Field,
    pub smoke: Field,
    /// Sampled in clip coordinates (u along the cut, v across it).
    pub fibres: Field,
    pub burns: Field,
}

/// The lateral incision of a `Branch` clip.
#[derive(Debug, Clone, Copy)]
pub struct Branch {
    /// Where it leaves the boundary (clip u, pixels).
    pub u: f64,
    /// Its direction in clip coordinates (unit), pointing to the flap side (negative v).
    pub dir: [f64; 2],
    pub length_px: f64,
    pub half_width_px: f64,
}

/// One dissection line: geometry in tissue pixels, fixed for the clip.
pub struct Clip {
    pub index: usize,
    pub kind: ClipKind,
    pub start_s: f64,
    pub end_s: f64,
    origin: [f64; 2],
    dir: [f64; 2],
    amp_px: f64,
    freq_per_px: f64,
    phase: f64,
    curv_per_px: f64,
    pub u_start: f64,
    pub u_end: f64,
    u_stop: f64,
    /// Thickness of the submucosa being cut, above the boundary.
    pub band_top_px: f64,
    pub branch: Option<Branch>,
    knife_entry_px: [f64; 2],
    grasper_entry_px: [f64; 2],
    occlusion_at_s: f64,
    drift_phase: [f64; 4],
    /// Smoke density at 100 Hz over the clip.
    smoke: Vec<f32>,
    pub fields: Fields,
}

const STROKE_PERIOD_S: f64 = 1.8;
const STROKE_ON_S: f64 = 1.2;
const SMOKE_HZ: f64 = 100.0;

/// The cutting progress in "active seconds" after `tc` seconds of the clip.
fn active_time(tc: f64) -> f64 {
    let n = (tc / STROKE_PERIOD_S).floor();
    let r = tc - n * STROKE_PERIOD_S;
    let in_stroke = (r / STROKE_ON_S).min(1.0);
    let eased = in_stroke * in_stroke * (3.0 - 2.0 * in_stroke);
    n * STROKE_ON_S + eased * STROKE_ON_S
}

fn cautery_on(tc: f64) -> bool {
    tc.rem_euclid(STROKE_PERIOD_S) < STROKE_ON_S
}

/// Hermite step from 0 at `e0` to 1 at `e1`.
#[inline]
pub(crate) fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Clip {
    /// Tissue point → clip coordinates (u along the cut, v across it, positive towards the muscle).
    #[inline]
    pub fn to_clip(&self, q: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (q[0] - self.origin[0], q[1] - self.origin[1]);
        [
            dx * self.dir[0] + dy * self.dir[1],
            -dx * self.dir[1] + dy * self.dir[0],
        ]
    }

    #[inline]
    pub fn from_clip(&self, c: [f64; 2]) -> [f64; 2] {
        [
            self.origin[0] + c[0] * self.dir[0] - c[1] * self.dir[1],
            self.origin[1] + c[0] * self.dir[1] + c[1] * self.dir[0],
        ]
    }

    /// The submucosa/muscle boundary: v at u, and its slope dv/du.
    #[inline]
    pub fn boundary(&self, u: f64) -> (f64, f64) {
        let a = self.freq_per_px * u + self.phase;
        (
            self.amp_px * a.sin() + self.curv_per_px * u * u,
            self.amp_px * self.freq_per_px * a.cos() + 2.0 * self.curv_per_px * u,
        )
    }

    /// Signed distance (approximately) from clip point `c` to the boundary; positive on the muscle
    /// side. `at_u` is [`Clip::boundary`] at `c`'s u (or a close approximation of it).
    #[inline]
    pub fn distance_to_boundary(c: [f64; 2], at_u: (f64, f64)) -> f64 {
        let (vb, slope) = at_u;
        (c[1] - vb) / (1.0 + slope * slope).sqrt()
    }

    /// Where the knife is along the cut (clip u), `tc` seconds into the clip.
    pub fn knife_u(&self, tc: f64) -> f64 {
        let total = active_time(self.end_s - self.start_s).max(1e-9);
        self.u_start + (self.u_stop - self.u_start) * (active_time(tc) / total).clamp(0.0, 1.0)
    }

    fn smoke_at(&self, tc: f64) -> f64 {
        let i = ((tc * SMOKE_HZ) as usize).min(self.smoke.len().saturating_sub(1));
        f64::from(self.smoke.get(i).copied().unwrap_or(0.0))
    }

    /// Distance from clip point `c` to the branch's centre line, and the position along it (0..1).
    pub fn branch_distance(&self, c: [f64; 2]) -> Option<(f64, f64)> {
        let b = self.branch?;
        let (vb, _) = self.boundary(b.u);
        let rel = [c[0] - b.u, c[1] - vb];
        let along = rel[0] * b.dir[0] + rel[1] * b.dir[1];
        let s = (along / b.length_px).clamp(0.0, 1.0);
        let closest = [s * b.length_px * b.dir[0], s * b.length_px * b.dir[1]];
        Some((
            ((rel[0] - closest[0]).powi(2) + (rel[1] - closest[1]).powi(2)).sqrt(),
            along / b.length_px,
        ))
    }
}

/// An instrument in the image at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Instrument {
    /// Where the shaft enters the image (may be outside it).
    pub entry_px: [f64; 2],
    /// The tip, in image pixels.
    pub tip_px: [f64; 2],
    /// Shaft radius at the entry and at the tip, pixels.
    pub radius_entry_px: f64,
    pub radius_tip_px: f64,
    /// Depth of the tip in the camera frame, metres.
    pub tip_depth_m: f64,
    /// Jaw opening (grasper) in radians; 0 for the knife.
    pub opening_rad: f64,
}

/// Everything that changes from one instant to the next.
#[derive(Debug, Clone, Copy)]
pub struct SceneState {
    pub t_s: f64,
    pub clip: usize,
    pub tc_s: f64,
    pub image_from_tissue: Affine,
    pub knife_u: f64,
    pub knife: Instrument,
    pub grasper: Instrument,
    pub cautery_on: bool,
    pub smoke: f64,
}

/// The whole synthetic procedure.
pub struct Scene {
    pub config: SceneConfig,
    pub clips: Vec<Clip>,
    pub camera: CameraModelMsg,
}

impl Scene {
    pub fn new(config: SceneConfig) -> Scene {
        let (w, h) = (f64::from(config.width), f64::from(config.height));
        // A wide-angle endoscope: about 110 degrees horizontal field of view.
        let fx = w / (2.0 * (55f64).to_radians().tan());
        let camera = CameraModelMsg::pinhole(
            config.width,
            config.height,
            fx,
            fx,
            w / 2.0 - 0.5,
            h / 2.0 - 0.5,
        );
        let count = (config.duration_s / config.clip_duration_s).ceil().max(1.0) as usize;
        let clips = (0..count).map(|i| Clip::generate(&config, i)).collect();
        Scene {
            config,
            clips,
            camera,
        }
    }

    pub fn clip_id(&self, clip: usize) -> String {
        format!("synth_{:04}/clip_{clip:04}", self.config.seed % 10_000)
    }

    pub fn state_at(&self, t_s: f64) -> SceneState {
        let (w, h) = (f64::from(self.config.width), f64::from(self.config.height));
        let index = ((t_s / self.config.clip_duration_s).floor().max(0.0) as usize)
            .min(self.clips.len() - 1);
        let clip = &self.clips[index];
        let tc = t_s - clip.start_s;
        let ph = clip.drift_phase;
        // Slow camera drift: rotation, zoom and translation about the image centre.
        let angle = 0.03 * (0.21 * t_s + ph[0]).sin();
        let scale = 1.0 + 0.03 * (0.13 * t_s + ph[1]).sin();
        let shift = [
            0.025 * w * (0.17 * t_s + ph[2]).sin(),
            0.02 * h * (0.23 * t_s + ph[3]).sin(),
        ];
        let (s, c) = angle.sin_cos();
        let m = [[scale * c, -scale * s], [scale * s, scale * c]];
        let centre = [w / 2.0, h / 2.0];
        let image_from_tissue = Affine {
            m,
            t: [
                centre[0] - (m[0][0] * centre[0] + m[0][1] * centre[1]) + shift[0],
                centre[1] - (m[1][0] * centre[0] + m[1][1] * centre[1]) + shift[1],
            ],
        };

        let knife_u = clip.knife_u(tc);
        let (vb, _) = clip.boundary(knife_u);
        let tremor = [
            0.0015 * h * (2.0 * std::f64::consts::PI * 3.7 * t_s).sin(),
            0.0015 * h * (2.0 * std::f64::consts::PI * 4.3 * t_s + 1.0).sin(),
        ];
        let knife_tip = image_from_tissue.apply(clip.from_clip([knife_u, vb - 0.012 * h]));
        let knife = Instrument {
            entry_px: [
                clip.knife_entry_px[0] + 0.02 * w * (0.4 * t_s).sin(),
                clip.knife_entry_px[1],
            ],
            tip_px: [knife_tip[0] + tremor[0], knife_tip[1] + tremor[1]],
            radius_entry_px: 0.075 * h,
            radius_tip_px: 0.016 * h,
            tip_depth_m: 0.032 + 0.004 * (0.5 * t_s + ph[1]).sin(),
            opening_rad: 0.0,
        };

        // The grasper holds the flap behind the knife, and now and then swings across the view.
        let hold_u = knife_u - 0.12 * w;
        let (vb_hold, _) = clip.boundary(hold_u);
        let hold = image_from_tissue
            .apply(clip.from_clip([hold_u, vb_hold - clip.band_top_px - 0.06 * h]));
        let occ = {
            let x = (tc - clip.occlusion_at_s) / 0.9;
            (-x * x).exp()
        };
        let swing = [0.5 * w + 0.05 * w, 0.55 * h];
        let grasper = Instrument {
            entry_px: clip.grasper_entry_px,
            tip_px: [
                hold[0] + (swing[0] - hold[0]) * occ,
                hold[1] + (swing[1] - hold[1]) * occ,
            ],
            radius_entry_px: 0.07 * h * (1.0 + 0.8 * occ),
            radius_tip_px: 0.02 * h * (1.0 + 1.2 * occ),
            tip_depth_m: 0.04 - 0.02 * occ,
            opening_rad: 0.12 + 0.5 * occ,
        };
        SceneState {
            t_s,
            clip: index,
            tc_s: tc,
            image_from_tissue,
            knife_u,
            knife,
            grasper,
            cautery_on: cautery_on(tc),
            smoke: clip.smoke_at(tc),
        }
    }

    /// The expert annotation of the frame at `state`: the trajectory ahead of the knife along the
    /// boundary, and the safety margin around it (plus the branch's, before the knife reaches it).
    pub fn annotation(&self, state: &SceneState, image_timestamp_ns: u64) -> DissectionAnnotation {
        let clip = &self.clips[state.clip];
        let (w, h) = (f64::from(self.config.width), f64::from(self.config.height));
        let to_image = |c: [f64; 2]| -> PointPx {
            let p = state.image_from_tissue.apply(clip.from_clip(c));
            [round2(p[0]), round2(p[1])]
        };
        let start = state.knife_u;
        let end = (start + 0.32 * w).min(clip.u_end);
        let above_boundary = 0.012 * h;
        let along = |n: usize, from: f64, to: f64, offset: &dyn Fn(f64) -> f64| -> Vec<PointPx> {
            (0..n)
                .map(|i| {
                    let u = from + (to - from) * i as f64 / (n - 1) as f64;
                    let (vb, _) = clip.boundary(u);
                    to_image([u, vb + offset(u)])
                })
                .collect()
        };
        let trajectory = along(8, start, end, &|_| -above_boundary);
        let margin_up = |u: f64| -(clip.band_top_px * (0.75 + 0.15 * (u / (0.2 * w)).sin()));
        let margin_down = |_u: f64| 0.008 * h;
        let (m0, m1) = (start - 0.03 * w, end + 0.03 * w);
        let mut margin = along(16, m0, m1, &margin_up);
        let mut lower = along(16, m0, m1, &margin_down);
        lower.reverse();
        margin.extend(lower);
        let mut trajectories = vec![trajectory];
        let mut margins = vec![margin];
        if let Some(b) = clip.branch
            && start < b.u - 0.02 * w
        {
            // Along the boundary to the branch point, then up the lateral incision.
            let mut second = along(4, start, b.u, &|_| -above_boundary);
            let (vb, _) = clip.boundary(b.u);
            for i in 1..=4 {
                let s = b.length_px * 0.8 * i as f64 / 4.0;
                second.push(to_image([
                    b.u + s * b.dir[0],
                    vb - above_boundary + s * b.dir[1],
                ]));
            }
            trajectories.push(second);
            let normal = [-b.dir[1], b.dir[0]];
            let hw = b.half_width_px;
            let len = b.length_px * 0.85;
            let corner = |s: f64, side: f64| {
                to_image([
                    b.u + s * b.dir[0] + side * hw * normal[0],
                    vb - above_boundary + s * b.dir[1] + side * hw * normal[1],
                ])
            };
            margins.push(vec![
                corner(-0.3 * hw, -1.0),
                corner(len, -1.0),
                corner(len, 1.0),
                corner(-0.3 * hw, 1.0),
            ]);
        }
        DissectionAnnotation {
            image_timestamp_ns,
            image_width: self.config.width,
            image_height: self.config.height,
            trajectories,
            safety_margins: margins,
            clip: Some(self.clip_id(state.clip)),
        }
    }
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

impl Clip {
    fn generate(config: &SceneConfig, index: usize) -> Clip {
        let mut rng = ChaCha8Rng::seed_from_u64(
            config.seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(index as u64 + 1)),
        );
        let (w, h) = (f64::from(config.width), f64::from(config.height));
        // The first three clips show each case once; later ones are drawn at random.
        let kind = match index {
            0 => ClipKind::Straight,
            1 => ClipKind::Curved,
            2 => ClipKind::Branch,
            _ => [ClipKind::Straight, ClipKind::Curved, ClipKind::Branch][rng.random_range(0..3)],
        };
        let angle: f64 = rng.random_range(-0.35..0.35);
        let origin = [
            w * rng.random_range(0.45..0.55),
            h * rng.random_range(0.5..0.6),
        ];
        let curv_per_px = match kind {
            ClipKind::Curved => {
                rng.random_range(0.9..1.3) / h * if rng.random_bool(0.5) { 1.0 } else { -1.0 }
            }
            _ => rng.random_range(-0.15..0.15) / h,
        };
        let amp_px = h * rng.random_range(0.01..0.035);
        let freq_per_px = rng.random_range(2.0..5.0) / w;
        let phase = rng.random_range(0.0..std::f64::consts::TAU);
        let u_start = -0.32 * w;
        let u_end = 0.36 * w;
        let u_stop = u_start + rng.random_range(0.45..0.6) * (u_end - u_start);
        let band_top_px = h * rng.random_range(0.07..0.1);
        let branch = (kind == ClipKind::Branch).then(|| {
            let a: f64 = rng.random_range(-2.1..-1.7);
            Branch {
                u: u_start + 0.45 * (u_end - u_start),
                dir: [a.cos(), a.sin()],
                length_px: h * rng.random_range(0.25..0.32),
                half_width_px: h * 0.05,
            }
        });
        let knife_entry_px = [w * rng.random_range(0.7..0.9), h * 1.08];
        let grasper_entry_px = [-0.06 * w, h * rng.random_range(0.05..0.3)];
        let duration = config.clip_duration_s;
        let start_s = index as f64 * duration;
        let end_s = ((index + 1) as f64 * duration).min(config.duration_s.max(start_s + 1e-3));
        let occlusion_at_s = rng.random_range(0.35..0.75) * (end_s - start_s);
        let drift_phase = [
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
        ];
        // Smoke: rises while the knife cauterises, clears with a 1.5 s time constant.
        let steps = ((end_s - start_s) * SMOKE_HZ).ceil() as usize + 1;
        let mut smoke = Vec::with_capacity(steps);
        let mut density = 0.0f64;
        for i in 0..steps {
            let tc = i as f64 / SMOKE_HZ;
            if cautery_on(tc) {
                density += (0.55 - density) * 0.9 / SMOKE_HZ;
            } else {
                density -= density / (1.5 * SMOKE_HZ);
            }
            smoke.push(density as f32);
        }
        let seed = rng.random::<u32>();
        let margin = 0.2 * w.max(h);
        let origin_t = [-margin, -margin];
        let size_t = [w + 2.0 * margin, h + 2.0 * margin];
        let cell = (h / 512.0).max(1.0);
        let half = 1.2 * w.max(h);
        let fields = Fields {
            mottle: Field::new(
                Pattern::Fbm { octaves: 3 },
                seed,
                origin_t,
                size_t,
                cell * 2.0,
                0.3 * h,
            ),
            vessels: Field::new(
                Pattern::Fbm { octaves: 2 },
                seed.wrapping_add(1),
                origin_t,
                size_t,
                cell,
                0.35 * h,
            ),
            gloss: Field::new(
                Pattern::Fbm { octaves: 2 },
                seed.wrapping_add(2),
                origin_t,
                size_t,
                cell * 2.0,
                0.05 * h,
            ),
            smoke: Field::new(
                Pattern::Fbm { octaves: 3 },
                seed.wrapping_add(3),
                [-margin, -margin - h],
                [size_t[0], size_t[1] + 2.0 * h],
                cell * 4.0,
                0.4 * h,
            ),
            fibres: Field::new(
                Pattern::Streaks { anisotropy: 10.0 },
                seed.wrapping_add(4),
                [-half, -half],
                [2.0 * half, 2.0 * half],
                cell * 2.0,
                0.025 * h,
            ),
            burns: Field::new(
                Pattern::Fbm { octaves: 2 },
                seed.wrapping_add(5),
                [-half, -half],
                [2.0 * half, 2.0 * half],
                cell * 2.0,
                0.02 * h,
            ),
        };
        Clip {
            index,
            kind,
            start_s,
            end_s,
            origin,
            dir: [angle.cos(), angle.sin()],
            amp_px,
            freq_per_px,
            phase,
            curv_per_px,
            u_start,
            u_end,
            u_stop,
            band_top_px,
            branch,
            knife_entry_px,
            grasper_entry_px,
            occlusion_at_s,
            drift_phase,
            smoke,
            fields,
        }
    }
}
