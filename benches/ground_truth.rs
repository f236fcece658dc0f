//! Ground-truth confidence map: time per 1300x1024 frame, fast generator vs brute-force oracle.
//!
//! Reproduce with `cargo bench --bench ground_truth` (options after `--`: `--runs N` fast runs,
//! default 20; `--oracle-runs N`, default 3, 0 to skip the oracle; `--vertices N` margin
//! vertices, default 48; `--traj-points N`, default 8). Single-threaded: the generator is
//! single-threaded inside. Two annotations like the paper's frames: a curved band around a curved
//! trajectory, a wide one (about 30% of the image) and a narrow one (about 18%). The oracle runs
//! on the full frame. Wall times are medians; CPU time is this thread's time on a CPU per run
//! (the steadier figure on a shared machine).

use std::hint::black_box;
use std::time::Instant;

use esd_core::annotation::{DissectionAnnotation, PointPx};
use esd_core::ground_truth::{self, ConfidenceGenerator, GtOptions, oracle};

const W: u32 = 1300;
const H: u32 = 1024;

/// A point of the centre curve at parameter s in [0, 1] (a gentle S across the frame).
fn centre(s: f64) -> PointPx {
    let x = 160.0 + 980.0 * s;
    let y = 520.0 + 230.0 * (std::f64::consts::PI * (1.6 * s - 0.3)).sin() - 120.0 * s;
    [x, y]
}

fn normal(s: f64) -> PointPx {
    let e = 1e-4;
    let (a, b) = (centre((s - e).max(0.0)), centre((s + e).min(1.0)));
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l = dx.hypot(dy);
    [-dy / l, dx / l]
}

/// Trajectory of `n_traj` points along the curve, margin of `n_margin` vertices: the curve
/// offset by ±half-width (varying along it) with rounded end caps.
fn band(n_traj: usize, n_margin: usize, width: f64) -> DissectionAnnotation {
    let traj: Vec<PointPx> = (0..n_traj)
        .map(|i| centre(0.04 + 0.92 * i as f64 / (n_traj - 1) as f64))
        .collect();
    let half = |s: f64| width * (115.0 + 35.0 * (std::f64::consts::PI * s).sin());
    let cap = 4; // vertices of each end cap, ends excluded
    let side = (n_margin - 2 * cap) / 2;
    let mut m = Vec::with_capacity(n_margin);
    for i in 0..side {
        let s = i as f64 / (side - 1) as f64;
        let (c, n, r) = (centre(s), normal(s), half(s));
        m.push([c[0] + r * n[0], c[1] + r * n[1]]);
    }
    let end_cap = |m: &mut Vec<PointPx>, s: f64, sign: f64| {
        let (c, n, r) = (centre(s), normal(s), half(s));
        let t = [n[1] * sign, -n[0] * sign]; // outward tangent
        for k in 1..=cap {
            let th = std::f64::consts::PI * k as f64 / (cap + 1) as f64;
            let (cs, sn) = (th.cos(), th.sin());
            let dir = [n[0] * cs + t[0] * sn, n[1] * cs + t[1] * sn];
            m.push([c[0] + r * dir[0], c[1] + r * dir[1]]);
        }
    };
    end_cap(&mut m, 1.0, 1.0);
    for i in (0..side).rev() {
        let s = i as f64 / (side - 1) as f64;
        let (c, n, r) = (centre(s), normal(s), half(s));
        m.push([c[0] - r * n[0], c[1] - r * n[1]]);
    }
    // the start cap turns from -n back to +n through the backward tangent
    let (c, n, r) = (centre(0.0), normal(0.0), half(0.0));
    let t = [-n[1], n[0]];
    for k in 1..=cap {
        let th = std::f64::consts::PI * k as f64 / (cap + 1) as f64;
        let (cs, sn) = (th.cos(), th.sin());
        let dir = [-n[0] * cs + t[0] * sn, -n[1] * cs + t[1] * sn];
        m.push([c[0] + r * dir[0], c[1] + r * dir[1]]);
    }
    DissectionAnnotation {
        image_timestamp_ns: 0,
        image_width: W,
        image_height: H,
        trajectories: vec![traj],
        safety_margins: vec![m],
        clip: None,
    }
}

/// This thread's time on a CPU so far (Linux `/proc/thread-self/schedstat`), in ms; the machine
/// is shared, so CPU time is the steadier figure next to wall time.
fn thread_cpu_ms() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns / 1e6)
}

/// Runs `f` `runs` times: wall ms of each run, and CPU ms per run (total CPU time over the runs
/// divided by their number; the kernel's CPU clock is too coarse for single runs).
fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> (Vec<f64>, Option<f64>, T) {
    let runs = runs.max(1);
    let mut wall = Vec::with_capacity(runs);
    let mut last = None;
    let c0 = thread_cpu_ms();
    for _ in 0..runs {
        let t0 = Instant::now();
        let r = black_box(f());
        wall.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let cpu = match (c0, thread_cpu_ms()) {
        (Some(c0), Some(c1)) => Some((c1 - c0) / runs as f64),
        _ => None,
    };
    (wall, cpu, last.expect("at least one run"))
}

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

struct Args {
    n_margin: usize,
    n_traj: usize,
    fast_runs: usize,
    oracle_runs: usize,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: usize| -> usize {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let args = Args {
        n_margin: arg("--vertices", 48),
        n_traj: arg("--traj-points", 8),
        fast_runs: arg("--runs", 20),
        oracle_runs: arg("--oracle-runs", 3),
    };
    println!("ground-truth confidence map, {W}x{H}, one thread, kappa 2");
    run_case("wide band", &band(args.n_traj, args.n_margin, 1.0), &args);
    run_case("narrow band", &band(args.n_traj, args.n_margin, 0.6), &args);
}

fn run_case(name: &str, ann: &DissectionAnnotation, args: &Args) {
    let problems = esd_core::annotation::validate(ann);
    assert!(problems.is_empty(), "bench annotation: {problems:?}");
    let opts = GtOptions::default();

    // warm-up, and the figures of the frame
    let map = ground_truth::confidence_map(ann, W, H, &opts);
    let area = map.values.iter().filter(|v| **v > 0.0).count();
    println!(
        "\n{name}: trajectory {} points, margin {} vertices, dissection area {:.1}% of the image",
        ann.trajectories[0].len(),
        ann.safety_margins[0].len(),
        100.0 * area as f64 / f64::from(W * H)
    );

    let (fast, fast_cpu, _) = time(args.fast_runs, || {
        ground_truth::confidence_map(ann, W, H, &opts)
    });
    let fast_ms = median_ms(fast.clone());
    // rendering only, the annotation prepared once (what threads sharing one generator pay)
    let generator = ConfidenceGenerator::new(ann, W, H, &opts);
    let (render, render_cpu, _) = time(args.fast_runs, || generator.render());

    let cpu = |c: Option<f64>| c.map_or_else(|| "n/a".to_string(), |c| format!("{c:.2} ms"));
    println!(
        "  fast generator (confidence_map): median {fast_ms:.2} ms/frame wall (min {:.2}, max {:.2}), {} CPU, {} runs",
        fast.iter().copied().fold(f64::INFINITY, f64::min),
        fast.iter().copied().fold(0.0, f64::max),
        cpu(fast_cpu),
        fast.len()
    );
    println!(
        "  fast generator, prepared once (render): median {:.2} ms/frame wall, {} CPU",
        median_ms(render),
        cpu(render_cpu)
    );
    if args.oracle_runs == 0 {
        return;
    }
    let (slow, slow_cpu, reference) = time(args.oracle_runs, || {
        oracle::confidence_map(ann, W, H, &opts)
    });
    let oracle_ms = median_ms(slow.clone());
    let (a, b) = (map.to_u8(), reference.to_u8());
    let max_diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0);
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    println!(
        "  oracle (brute force, full frame): median {oracle_ms:.1} ms/frame wall, {} CPU, {} runs",
        cpu(slow_cpu),
        slow.len()
    );
    let ratio = match (slow_cpu, fast_cpu) {
        (Some(s), Some(f)) => format!(", {:.0}x by CPU time", s / f),
        _ => String::new(),
    };
    println!(
        "  speed-up: {:.0}x by wall time{ratio}",
        oracle_ms / fast_ms
    );
    println!("  8-bit maps: {differ} pixels differ, max difference {max_diff} levels");
}
