"""Benchmark of the Ray path (distributed/README.md, "Benchmark"): the overhead per recording of
running `esd-replay eval` as a Ray task against running it directly, and the throughput with 1 and
2 Ray workers (a local cluster of 1 and 2 CPUs, one CPU per task).

    distributed/.venv/bin/python distributed/bench.py --bin target/release/esd-replay \
        [--recordings 8] [--frames 20] [--size 160x128] [--repeat 3]

Run it on a quiet machine (`uptime` load well under 1): it measures wall time. Prints a markdown
table and writes the figures as JSON (--json).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from esd_replay_ray.task import Job, ray_task

REPO = Path(__file__).resolve().parents[1]


def eval_args(bin_: str, rec: Path, out: Path) -> list[str]:
    return [bin_, "eval", str(rec), "--workers", "1", "--json", str(out),
            "--backend", "tract", "--models", str(REPO / "models")]


def direct(bin_: str, recs: list[Path], work: Path, parallel: int) -> float:
    """Seconds to eval every recording, `parallel` processes at a time."""
    def one(rec: Path) -> None:
        subprocess.run(eval_args(bin_, rec, work / f"{rec.stem}.json"), check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t = time.perf_counter()
    with ThreadPoolExecutor(parallel) as pool:
        list(pool.map(one, recs))
    return time.perf_counter() - t


def through_ray(bin_: str, recs: list[Path], work: Path, cpus: int, repeat: int) -> dict:
    """Starts a local cluster of `cpus` CPUs (timed apart), then runs the driver's task on every
    recording `repeat` times; seconds per round."""
    import ray

    t = time.perf_counter()
    ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=False,
             logging_level="WARNING", object_store_memory=256 * 1024 * 1024)
    start_s = time.perf_counter() - t
    task = ray.remote(ray_task).options(num_cpus=1)
    rounds = []
    for r in range(repeat):
        out = work / f"ray{cpus}-{r}"
        jobs = [Job(id=rec.stem, files=[str(rec)], out_dir=str(out), command="eval", bin=bin_,
                    workers=1, extra_args=["--backend", "tract", "--models", str(REPO / "models")],
                    key={}, cwd=str(REPO)) for rec in recs]
        t = time.perf_counter()
        outcomes = ray.get([task.remote(j) for j in jobs])
        rounds.append(time.perf_counter() - t)
        assert all(o.status == "done" for o in outcomes), outcomes
    ray.shutdown()
    return {"start_s": start_s, "rounds_s": rounds}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", required=True)
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--size", default="160x128")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # loopback only
    bin_ = os.path.abspath(args.bin)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        recs = []
        for i in range(args.recordings):
            rec = work / f"rec{i}.mcap"
            subprocess.run([bin_, "synth", "-o", str(rec), "--frames", str(args.frames),
                            "--size", args.size, "--seed", str(100 + i)], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            recs.append(rec)
        n = len(recs)
        direct(bin_, recs[:1], work, 1)  # warm the page cache
        d1 = statistics.median(direct(bin_, recs, work, 1) for _ in range(args.repeat))
        d2 = statistics.median(direct(bin_, recs, work, 2) for _ in range(args.repeat))
        r1 = through_ray(bin_, recs, work, 1, args.repeat)
        r2 = through_ray(bin_, recs, work, 2, args.repeat)
    ray1, ray2 = statistics.median(r1["rounds_s"]), statistics.median(r2["rounds_s"])
    figures = {
        "recordings": n, "frames": args.frames, "size": args.size, "load_1min": load,
        "direct_ms_per_recording": 1e3 * d1 / n,
        "direct_2_parallel_recordings_per_s": n / d2,
        "ray_1_worker_ms_per_recording": 1e3 * ray1 / n,
        "ray_overhead_ms_per_task": 1e3 * (ray1 - d1) / n,
        "ray_1_worker_recordings_per_s": n / ray1,
        "ray_2_workers_recordings_per_s": n / ray2,
        "ray_2_workers_overhead_ms_per_task": 1e3 * (ray2 - d2) / n * 2,
        "ray_start_s": statistics.median([r1["start_s"], r2["start_s"]]),
    }
    print(f"{n} recordings of {args.frames} frames at {args.size}, eval --workers 1 --backend "
          f"tract, median of {args.repeat}; load {load:.2f} at the start\n")
    print("| path | ms per recording | recordings/s |\n|---|---|---|")
    print(f"| esd-replay eval, one at a time | {figures['direct_ms_per_recording']:.0f} | "
          f"{1e3 / figures['direct_ms_per_recording']:.2f} |")
    print(f"| esd-replay eval, 2 at a time | {1e3 * d2 / n:.0f} | "
          f"{figures['direct_2_parallel_recordings_per_s']:.2f} |")
    print(f"| Ray, 1 worker | {figures['ray_1_worker_ms_per_recording']:.0f} | "
          f"{figures['ray_1_worker_recordings_per_s']:.2f} |")
    print(f"| Ray, 2 workers | {1e3 * ray2 / n:.0f} | "
          f"{figures['ray_2_workers_recordings_per_s']:.2f} |")
    print(f"\nRay overhead per task: {figures['ray_overhead_ms_per_task']:.0f} ms (1 worker), "
          f"{figures['ray_2_workers_overhead_ms_per_task']:.0f} ms (2 workers, per worker); "
          f"local cluster start: {figures['ray_start_s']:.1f} s (once per run)")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
