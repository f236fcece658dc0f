"""esd-replay-ray on a real local Ray cluster (127.0.0.1) with the real esd-replay binary
($ESD_REPLAY_BIN, set by `cargo test --release --test it distributed::`): four small synthetic
recordings, merged by the Ray run and by hand, checked against aggregates computed here with
numpy from every per-frame value; a SIGKILLed task; a damaged and a missing recording; resume.
Then on a two-node cluster started here (`ray start`, 127.0.0.1, one CPU each): a node lost
mid-run; bad arguments; resume after the models or the arguments changed."""

from __future__ import annotations

import ctypes
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
METRICS = {
    "ade": ("trajectory", "image_px", "ade"),
    "fde": ("trajectory", "image_px", "fde"),
    "frechet": ("trajectory", "image_px", "frechet"),
    "ade_128": ("trajectory", "model_128", "ade"),
    "fde_128": ("trajectory", "model_128", "fde"),
    "frechet_128": ("trajectory", "model_128", "frechet"),
    "mae": ("confidence", "mae"),
    "mse": ("confidence", "mse"),
    "iou": ("confidence", "iou"),
}
# The esd-replay arguments of every run: the embedded engine (no ONNX Runtime needed) and the
# checkout's models.
ESD_ARGS = ["--backend", "tract", "--models", str(REPO / "models")]


@pytest.fixture(scope="session")
def esd_bin() -> str:
    b = os.environ.get("ESD_REPLAY_BIN")
    if not b:
        pytest.fail("ESD_REPLAY_BIN is not set: run these via `cargo test --release --test it distributed::`")
    return b


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=REPO, **kw)


def ray_run(manifest: Path, out: Path, bin_: str, *extra: str,
            esd_extra: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """One `esd-replay-ray run` with a local cluster of 2 CPUs (`esd_extra`: more arguments for
    every esd-replay run)."""
    cmd = [Path(sys.executable).parent / "esd-replay-ray", "run", manifest, "--out", out,
           "--num-cpus", "2", "--bin", bin_, *extra, "--", *ESD_ARGS, *esd_extra]
    r = run(cmd, timeout=300)
    print(f"$ {' '.join(map(str, cmd))}\n-> {r.returncode}\n{r.stdout}\n{r.stderr}")
    return r


@pytest.fixture(scope="session")
def data(tmp_path_factory, esd_bin) -> dict:
    """Four synthetic recordings (different seeds, so different scenes and clip ids) and their
    manifest, with relative paths."""
    d = tmp_path_factory.mktemp("recordings")
    recs = []
    for i in range(4):
        rec = d / f"rec{i}.mcap"
        r = run([esd_bin, "synth", "-o", rec, "--frames", "20", "--size", "160x128",
                 "--fps", "2", "--seed", str(11 + i)])
        assert r.returncode == 0, r.stderr
        recs.append(rec)
    manifest = d / "manifest.txt"
    manifest.write_text("# four procedures\n" + "".join(f"{r.name}\n" for r in recs))
    return {"dir": d, "recordings": recs, "manifest": manifest}


@pytest.fixture(scope="session")
def baseline(tmp_path_factory, data, esd_bin) -> dict:
    """The fault-free Ray run."""
    out = tmp_path_factory.mktemp("ray") / "out"
    r = ray_run(data["manifest"], out, esd_bin)
    assert r.returncode == 0, r.stderr
    return {"out": out, "dataset": load(out / "dataset.json"), "stdout": r.stdout}


@pytest.fixture(scope="session")
def sequential(tmp_path_factory, data, esd_bin) -> dict:
    """The four recordings without Ray: `eval --json` on each, one after the other, and
    `esd-replay merge` of the four reports."""
    seq = tmp_path_factory.mktemp("seq")
    reports = []
    for rec in data["recordings"]:
        rep = seq / f"{rec.stem}.json"
        r = run([esd_bin, "eval", rec, "--workers", "1", "--json", rep, *ESD_ARGS])
        assert r.returncode == 0, r.stderr
        reports.append(rep)
    r = run([esd_bin, "merge", *reports, "--json", seq / "dataset.json"])
    assert r.returncode == 0, r.stderr
    return {"reports": reports, "dataset": load(seq / "dataset.json")}


def load(path: Path):
    return json.loads(Path(path).read_text())


def without_report_paths(dataset: dict) -> dict:
    """The dataset less where each report was read from (the only field that names the run's
    folders) and the recordings' Rerun ids (a replay's reports name the .rrd it wrote; eval
    writes none)."""
    d = json.loads(json.dumps(dataset))
    for r in d["recordings"]:
        r.pop("report")
        r.pop("recording_id", None)
    for w in d["worst"]:
        w.pop("recording_id", None)
    return d


def value(frame: dict, path: tuple) -> float | None:
    """A frame's metric: None when the frame has no such metric, NaN when it was written as
    null (JSON has no NaN)."""
    v = frame.get(path[0])
    if v is None:
        return None
    for k in path[1:]:
        v = v[k]
    return math.nan if v is None else float(v)


def summary(values: list[float]) -> dict:
    v = np.array(values, dtype=float)
    finite = v[np.isfinite(v)]
    out = {"count": int(finite.size), "skipped": int(v.size - finite.size)}
    if finite.size:
        out.update(mean=float(np.mean(finite)), median=float(np.median(finite)),
                   p90=float(np.percentile(finite, 90)), max=float(np.max(finite)))
    return out


def assert_summaries(got: dict, frames: list[dict], what: str) -> None:
    for name, path in METRICS.items():
        values = [x for f in frames if (x := value(f, path)) is not None]
        if not values:
            assert name not in got, f"{what}: {name} without values"
            continue
        want = summary(values)
        have = got[name]
        assert have["count"] == want["count"] and have["skipped"] == want["skipped"], (what, name)
        for k in ("mean", "median", "p90", "max"):
            assert math.isclose(have[k], want[k], rel_tol=1e-12, abs_tol=1e-12), \
                f"{what} {name} {k}: {have[k]} != numpy's {want[k]}"


def test_ray_run_equals_sequential_eval_and_numpy(data, baseline, sequential):
    """Catches: a dataset figure computed as a mean of per-recording means (or a median of
    medians), frames lost or counted twice on the way through Ray, a per-clip table that mixes
    recordings, worst frames ranked per recording instead of across the dataset."""
    reports = sequential["reports"]
    by_hand = sequential["dataset"]
    ray = baseline["dataset"]
    assert without_report_paths(ray) == without_report_paths(by_hand)

    # Against numpy over every frame of every recording.
    per_rec = {";".join(load(p)["recordings"]): load(p)["frames"] for p in reports}
    scored = {k: [f for f in v if "trajectory" in f or "confidence" in f]
              for k, v in per_rec.items()}
    every = [f for frames in scored.values() for f in frames]
    assert len(every) > 20, "the recordings must have annotated frames for this test to mean anything"
    assert ray["frames"] == len(every)
    assert ray["frames_total"] == sum(len(v) for v in per_rec.values())
    assert_summaries(ray["metrics"], every, "dataset")
    assert [r["recording"] for r in ray["recordings"]] == [str(p) for p in data["recordings"]]
    for entry in ray["recordings"]:
        assert_summaries(entry["metrics"], scored[entry["recording"]], entry["recording"])
    clips = {}
    for rec, frames in scored.items():
        for f in frames:
            clips.setdefault((rec, f.get("clip")), []).append(f)
    assert {(c["recording"], c.get("clip")) for c in ray["clips"]} == set(clips)
    for c in ray["clips"]:
        assert_summaries(c["metrics"], clips[(c["recording"], c.get("clip"))], str(c["clip"]))
    ade = [(-v, i, f["frame"], rec) for i, (rec, frames) in enumerate(scored.items())
           for f in frames if (v := value(f, METRICS["ade_128"])) is not None and math.isfinite(v)]
    ranked = sorted(ade)[:10]
    assert [(w["recording"], w["frame"], w["value"]) for w in ray["worst"]] == \
        [(rec, frame, -v) for v, _, frame, rec in ranked]
    # The driver printed the dataset table.
    assert "Mean per recording and over the dataset" in baseline["stdout"]


def test_robustness_through_ray_equals_merge_by_hand_and_numpy(data, esd_bin, tmp_path):
    """Catches: the robustness tables of a Ray run not merged (listed as failures), or merged as
    means of the tables' means; a cell of the merged table not summarised from the frames of
    every recording under that condition together."""
    robustness = ("--corruptions", "fog", "--severities", "1,5")
    recs = data["recordings"][:2]
    manifest = tmp_path / "manifest.txt"
    manifest.write_text("".join(f"{r}\n" for r in recs))
    out = tmp_path / "out"
    r = ray_run(manifest, out, esd_bin, "--command", "robustness", esd_extra=robustness)
    assert r.returncode == 0, r.stderr
    assert "mae by severity" in r.stdout, "the driver printed the merged robustness table"
    merged = load(out / "dataset.json")

    tables = []
    for rec in recs:
        t = tmp_path / f"{rec.stem}.json"
        r = run([esd_bin, "robustness", rec, "--workers", "1", "--json", t, *ESD_ARGS,
                 *robustness])
        assert r.returncode == 0, r.stderr
        tables.append(t)
    r = run([esd_bin, "merge", *tables, "--json", tmp_path / "by-hand.json"])
    assert r.returncode == 0, r.stderr
    by_hand = load(tmp_path / "by-hand.json")
    # Less where the tables were read from and how long the runs took.
    strip = lambda d: {k: v for k, v in d.items() if k not in ("reports", "elapsed_s")}
    assert strip(merged) == strip(by_hand)
    assert merged["failures"] == [] and len(merged["reports"]) == 2

    def cells(t):
        return [t["clean"], *(c for row in t["corruptions"] for c in row["per_severity"])]
    per_table = [cells(load(t)) for t in tables]
    for i, cell in enumerate(cells(merged)):
        frames = [f for t in per_table for f in t[i]["per_frame"]]
        assert cell["frames"] == len(frames) > 0
        assert_summaries(cell["metrics"], frames, f"{cell.get('corruption')} {cell['severity']}")


def test_sigkilled_task_is_retried(data, baseline, esd_bin, tmp_path):
    """Catches: a task whose esd-replay was SIGKILLed recorded as failed (not retried), its
    half-written outputs left in the results, or a procedure run or merged twice. The run is a
    replay (the same per-frame metrics as eval, so the same dataset): also catches a replay's
    .rrd missing from its folder or from OUT/recordings/ (what `rerun server -d` serves)."""
    log = tmp_path / "invocations.log"
    armed = tmp_path / "armed"
    wrapper = tmp_path / "esd-replay"
    # The real binary (the wrapper's PID is the binary's after exec), SIGKILLed on its first run
    # on rec2 as soon as it has the recording open (mapped or as a file descriptor): mid-run.
    wrapper.write_text(f"""#!/usr/bin/env bash
if [ "$1" = replay ] && [[ " $* " == *"/rec2.mcap "* ]] && mkdir {armed} 2>/dev/null; then
  ( for i in $(seq 1000); do
      if grep -qs rec2.mcap /proc/$$/maps || ls -l /proc/$$/fd 2>/dev/null | grep -q rec2.mcap; then
        kill -9 $$ && echo "killed $$" >> {log}; exit
      fi
      sleep 0.01
    done; echo "missed $$" >> {log} ) &
fi
echo "run $$ $1 $*" >> {log}
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    out = tmp_path / "out"
    r = ray_run(data["manifest"], out, str(wrapper), "--command", "replay")
    assert r.returncode == 0, r.stderr
    lines = log.read_text().splitlines()
    assert any(line.startswith("killed") for line in lines), f"the kill did not happen: {lines}"
    replays = [line for line in lines if line.startswith("run ") and line.split()[2] == "replay"]
    for rec in data["recordings"]:
        runs = [line for line in replays if f"{rec} " in line + " "]
        assert len(runs) == (2 if rec.name == "rec2.mcap" else 1), (rec, runs)
    dataset = load(out / "dataset.json")
    assert without_report_paths(dataset) == without_report_paths(baseline["dataset"])
    # the replays' .rrd ids, each named beside its recording and its worst frames
    ids = {r["recording"]: r.get("recording_id") for r in dataset["recordings"]}
    assert all(i and i.startswith("rec_") for i in ids.values()), ids
    assert all(w["recording_id"] == ids[w["recording"]] for w in dataset["worst"]), dataset["worst"]
    procedures = load(out / "procedures.json")
    assert [p["status"] for p in procedures] == ["done"] * 4
    ids = sorted(p["id"] for p in procedures)
    assert sorted(p.name for p in out.iterdir() if p.is_dir() and p.name != "recordings") == ids
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "temporary folders left"
    for i in ids:
        rrd = out / i / f"{i}.rrd"
        assert rrd.stat().st_size > 0
        assert (out / "recordings" / rrd.name).stat().st_ino == rrd.stat().st_ino


def test_a_task_killed_on_every_attempt_is_a_failure_and_the_run_goes_on(data, esd_bin, tmp_path):
    """Catches: a procedure whose child dies on every retry stopping the run, retried without
    end, or recorded without its error; an exit code of 0 when it failed."""
    log = tmp_path / "invocations.log"
    wrapper = tmp_path / "esd-replay"
    # Every run on rec1 SIGKILLs the real binary (the wrapper's PID is the binary's after exec).
    wrapper.write_text(f"""#!/usr/bin/env bash
if [ "$1" = eval ] && [[ " $* " == *"/rec1.mcap "* ]]; then
  echo "run $$" >> {log}; ( kill -9 $$ ) &
fi
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    manifest = tmp_path / "manifest.txt"
    manifest.write_text("".join(f"{r}\n" for r in data["recordings"][:3]))
    out = tmp_path / "out"
    r = ray_run(manifest, out, str(wrapper), "--retries", "1")
    assert r.returncode == 1, r.stderr
    assert len(log.read_text().splitlines()) == 2, "one run and one retry"
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "failed", "done"]
    failures = load(out / "failures.json")
    assert [f["recordings"] for f in failures] == [[str(data["recordings"][1])]]
    assert failures[0]["error"].startswith("failed 2 attempts: esd-replay was killed by SIGKILL"), \
        failures
    dataset = load(out / "dataset.json")
    assert [e["recording"] for e in dataset["recordings"]] == \
        [str(data["recordings"][0]), str(data["recordings"][2])]
    assert dataset["failures"] == failures


@pytest.mark.parametrize("code", [3, 4])
def test_an_environment_or_internal_failure_is_retried(data, baseline, esd_bin, tmp_path, code):
    """Catches: a procedure whose esd-replay exited 3 (the environment: I/O, a busy port, a
    missing library) or 4 (an internal failure) on one attempt recorded as failed instead of run
    again, or a half-written result of that attempt left or counted."""
    log = tmp_path / "invocations.log"
    armed = tmp_path / "armed"
    wrapper = tmp_path / "esd-replay"
    # The first run on rec2 writes a partial output and exits `code`; every other run is real.
    wrapper.write_text(f"""#!/usr/bin/env bash
echo "run $$ $1 $*" >> {log}
if [ "$1" = eval ] && [[ " $* " == *"/rec2.mcap "* ]] && mkdir {armed} 2>/dev/null; then
  for a in "$@"; do case "$prev" in --json) echo '{{"partial":' > "$a";; esac; prev=$a; done
  echo "error: a failure of class {code}" >&2; exit {code}
fi
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    out = tmp_path / "out"
    r = ray_run(data["manifest"], out, str(wrapper))
    assert r.returncode == 0, r.stderr
    runs = [line for line in log.read_text().splitlines() if "/rec2.mcap" in line]
    assert len(runs) == 2, f"one failed attempt and one retry: {runs}"
    assert [p["status"] for p in load(out / "procedures.json")] == ["done"] * 4
    assert without_report_paths(load(out / "dataset.json")) == \
        without_report_paths(baseline["dataset"])
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "temporary folders left"


def test_bad_arguments_are_never_retried_and_failures_on_every_attempt_end(data, esd_bin, tmp_path):
    """Catches: a run with bad arguments (exit 2) retried (it can never succeed), or an exit 3
    on every attempt retried without end or recorded without its error."""
    log = tmp_path / "invocations.log"
    wrapper = tmp_path / "esd-replay"
    wrapper.write_text(f"""#!/usr/bin/env bash
echo "run $$ $1 $*" >> {log}
if [ "$1" = eval ] && [[ " $* " == *"/rec1.mcap "* ]]; then echo "error: bad" >&2; exit 2; fi
if [ "$1" = eval ] && [[ " $* " == *"/rec2.mcap "* ]]; then echo "error: no disk" >&2; exit 3; fi
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    manifest = tmp_path / "manifest.txt"
    manifest.write_text("".join(f"{r}\n" for r in data["recordings"][:3]))
    out = tmp_path / "out"
    r = ray_run(manifest, out, str(wrapper), "--retries", "2")
    assert r.returncode == 1, r.stderr
    lines = log.read_text().splitlines()
    assert len([x for x in lines if "/rec1.mcap" in x]) == 1, "exit 2 is not retried"
    assert len([x for x in lines if "/rec2.mcap" in x]) == 3, "exit 3: one run and two retries"
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "failed", "failed"]
    errors = [f["error"] for f in load(out / "failures.json")]
    assert errors[0].startswith("bad arguments (exit 2)"), errors
    assert errors[1].startswith("failed 3 attempts: esd-replay exited 3 (the environment)"), errors


def test_damaged_and_missing_recordings_are_failures(data, esd_bin, tmp_path):
    """Catches: a procedure that cannot run stopping the whole run, or vanishing from the
    dataset without its error; an exit code of 0 when some failed."""
    # Not an MCAP file: esd-replay refuses it (exit 1, no report): a failure with its error.
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(b"this is not an MCAP file\n" * 100)
    # Cut short: the frames before the cut are recovered, the damage is listed.
    truncated = tmp_path / "truncated.mcap"
    whole = data["recordings"][2].read_bytes()
    truncated.write_bytes(whole[: len(whole) * 2 // 3])
    manifest = tmp_path / "manifest.txt"
    manifest.write_text(f"{data['recordings'][0]}\n{damaged.name}\nmissing.mcap\n"
                        f"{truncated.name}\n{data['recordings'][1]}\n")
    out = tmp_path / "out"
    r = ray_run(manifest, out, esd_bin)
    assert r.returncode == 1, r.stderr
    # The driver's failures: the unreadable file and the missing one, each with its error.
    failures = load(out / "failures.json")
    assert [f["source"] for f in failures] == [f"{manifest}:2", f"{manifest}:3"], failures
    assert failures[0]["recordings"] == [str(damaged)]
    assert "is not an MCAP file" in failures[0]["error"], failures[0]
    assert failures[1] == {"source": f"{manifest}:3", "recordings": [str(tmp_path / "missing.mcap")],
                           "error": f"not found: {tmp_path / 'missing.mcap'}"}
    procedures = load(out / "procedures.json")
    assert [p["status"] for p in procedures] == ["done", "failed", "failed", "done", "done"]
    # The dataset: every recording with a report, the two failures with their errors, the
    # truncated one among the damaged.
    dataset = load(out / "dataset.json")
    assert [r["recording"] for r in dataset["recordings"]] == \
        [str(data["recordings"][0]), str(truncated), str(data["recordings"][1])]
    assert dataset["failures"] == failures
    assert dataset["damaged"] == [str(truncated)]
    by_name = {r["recording"]: r for r in dataset["recordings"]}
    assert by_name[str(truncated)]["frames_total"] > 0
    assert all(by_name[str(data["recordings"][i])]["frames"] == 10 for i in (0, 1))
    assert "failed: " in r.stdout


def test_resume_does_no_work_and_redoes_what_changed(data, baseline, esd_bin):
    """Catches: a rerun that recomputes everything, or one that trusts a result folder whose
    report is gone or changed since."""
    out = baseline["out"]
    first = {p: (out / p / "report.json").stat().st_mtime_ns
             for p in [d.name for d in out.iterdir() if d.is_dir()]}
    r = ray_run(data["manifest"], out, esd_bin)
    assert r.returncode == 0, r.stderr
    assert [p["status"] for p in load(out / "procedures.json")] == ["skipped"] * 4
    assert {p: (out / p / "report.json").stat().st_mtime_ns for p in first} == first
    assert load(out / "dataset.json") == baseline["dataset"]

    # One result gone, one report edited since: those two are redone, the others kept.
    ids = [p["id"] for p in load(out / "procedures.json")]
    shutil.rmtree(out / ids[0])
    edited = out / ids[3] / "report.json"
    edited.write_text(edited.read_text().replace('"frames_total"', '"frames_total" ', 1))
    r = ray_run(data["manifest"], out, esd_bin)
    assert r.returncode == 0, r.stderr
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "skipped", "skipped", "done"]
    assert load(out / "dataset.json") == baseline["dataset"]


# On a cluster of two nodes on this machine: `ray start --head` and `ray start --address`, one
# CPU each, with their own ports and temporary folders, on 127.0.0.1 (as in the README's "On a
# cluster"); the driver joins it with `--address auto` (RAY_ADDRESS names the head).

#: The longest wait for a node to start, a node to go, a process to end (no test waits on a
#: timing, only up to these bounds).
WAIT_S = 120


def wait_for(condition, timeout: float = WAIT_S, every: float = 0.1) -> bool:
    """Polls `condition` until it holds (True) or `timeout` seconds have passed (False)."""
    end = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if time.monotonic() > end:
            return False
        time.sleep(every)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _proc_stat(pid: int) -> tuple[str, str, int] | None:
    """(name, state, parent) of a process, None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    name = stat[stat.index("(") + 1:stat.rindex(")")]
    state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
    return name, state, int(ppid)


def alive(pid: int) -> bool:
    stat = _proc_stat(pid)
    return stat is not None and stat[1] != "Z"


def children(pid: int) -> dict[int, str]:
    """The processes whose parent is `pid`: pid -> name."""
    found = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (stat := _proc_stat(int(d.name))) and stat[2] == pid:
            found[int(d.name)] = stat[0]
    return found


def _term_with_parent() -> None:
    """In a `ray start` child: SIGTERM (it then stops its node) when the test process dies, so
    that a killed test leaves no cluster behind."""
    ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class RayNode:
    """One `ray start --block` (its own session: the node's processes are its children and its
    process group), stopped by its own pid and process group, never `ray stop`."""

    def __init__(self, name: str, args: list[str], root: Path):
        self.name = name
        self.log = root / f"{name}.log"
        ray = Path(sys.executable).parent / "ray"
        cmd = [ray, "start", *args, "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
               "--temp-dir", root / name, "--object-store-memory", str(100 * 1024 * 1024),
               "--dashboard-agent-listen-port", str(_free_port()), "--disable-usage-stats",
               "--block"]
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen([str(c) for c in cmd], stdout=log,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True, preexec_fn=_term_with_parent,
                                         env=dict(os.environ, RAY_USAGE_STATS_ENABLED="0"))
        started = wait_for(lambda: self.proc.poll() is not None
                           or "block forever" in self.log.read_text(errors="replace"))
        if not started or self.proc.poll() is not None:
            self.stop()
            pytest.fail(f"ray start ({name}) did not start:\n{self.log.read_text()[-3000:]}")

    def raylet_pid(self) -> int:
        found: list[int] = []

        def look() -> bool:
            found[:] = [p for p, n in children(self.proc.pid).items() if n == "raylet"]
            return bool(found)

        assert wait_for(look), f"no raylet under ray start ({self.name})"
        return found[0]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()  # `ray start --block` stops its node's processes
            try:
                self.proc.wait(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                pass
        try:  # what is left of the node's process group
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


class TwoNodes:
    """A head and a second node, one CPU each; the second is started again when it was lost."""

    def __init__(self, root: Path):
        self.root = root
        port = _free_port()
        self.address = f"127.0.0.1:{port}"
        self.nodes: list[RayNode] = []
        self.head = self._start("head", ["--head", "--port", str(port), "--include-dashboard",
                                         "false", "--dashboard-port", str(_free_port())])
        self.second: RayNode | None = None

    def _start(self, name: str, args: list[str]) -> RayNode:
        node = RayNode(name, args, self.root)
        self.nodes.append(node)
        return node

    def ensure_second(self) -> RayNode:
        if self.second is None or self.second.proc.poll() is not None:
            self.second = self._start(f"second-{len(self.nodes)}", ["--address", self.address])
        return self.second

    def stop(self) -> None:
        for node in reversed(self.nodes):
            node.stop()


@pytest.fixture(scope="module")
def cluster():
    # A short folder: Ray's sockets live under it (a Unix socket's path has at most 107 bytes).
    root = Path(tempfile.mkdtemp(prefix="esd-ray-", dir="/tmp"))
    nodes = None
    try:
        nodes = TwoNodes(root)
        yield nodes
    finally:
        if nodes is not None:
            nodes.stop()
        shutil.rmtree(root, ignore_errors=True)


def cluster_run(cluster: TwoNodes, manifest: Path, out: Path, bin_: str, *extra: str,
                esd_args: tuple[str, ...] | list[str] = tuple(ESD_ARGS)) -> subprocess.CompletedProcess:
    """One `esd-replay-ray run --address auto` on `cluster` (`esd_args`: the arguments of every
    esd-replay run)."""
    cmd = [Path(sys.executable).parent / "esd-replay-ray", "run", manifest, "--out", out,
           "--address", "auto", "--bin", bin_, *extra, "--", *esd_args]
    r = run(cmd, timeout=300, env=dict(os.environ, RAY_ADDRESS=cluster.address))
    print(f"$ RAY_ADDRESS={cluster.address} {' '.join(map(str, cmd))}\n-> {r.returncode}\n"
          f"{r.stdout}\n{r.stderr}")
    return r


def test_on_a_cluster_bad_arguments_are_not_retried(data, cluster, esd_bin, tmp_path):
    """Catches, on a two-node cluster: a run with bad arguments (exit 2) retried, on its node or
    on the other one (it can never succeed; the driver's retries elsewhere are for exits 3 and
    4), or recorded without its error; the others not merged."""
    cluster.ensure_second()
    log = tmp_path / "invocations.log"
    wrapper = tmp_path / "esd-replay"
    wrapper.write_text(f"""#!/usr/bin/env bash
echo "run $$ ${{RAY_RAYLET_PID:-none}} $*" >> {log}
if [ "$1" = eval ] && [[ " $* " == *"/rec1.mcap "* ]]; then echo "error: bad" >&2; exit 2; fi
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    manifest = tmp_path / "manifest.txt"
    manifest.write_text("".join(f"{r}\n" for r in data["recordings"][:3]))
    out = tmp_path / "out"
    r = cluster_run(cluster, manifest, out, str(wrapper), "--retries", "2")
    assert r.returncode == 1, r.stderr
    lines = log.read_text().splitlines()
    assert len([x for x in lines if "/rec1.mcap" in x]) == 1, f"exit 2 is not retried: {lines}"
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "failed", "done"]
    failures = load(out / "failures.json")
    assert [f["recordings"] for f in failures] == [[str(data["recordings"][1])]]
    assert failures[0]["error"].startswith("bad arguments (exit 2): error: bad"), failures
    dataset = load(out / "dataset.json")
    assert [e["recording"] for e in dataset["recordings"]] == \
        [str(data["recordings"][0]), str(data["recordings"][2])]
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "temporary folders left"


def test_resume_redoes_runs_made_with_other_models_or_arguments(data, cluster, esd_bin, tmp_path):
    """Catches: a rerun that keeps results made with another model file (the card changed
    since) or with other esd-replay arguments (`--every 2`), instead of redoing them with
    this run's."""
    models = tmp_path / "models"
    shutil.copytree(REPO / "models", models)
    args = ["--backend", "tract", "--models", str(models)]
    manifest = tmp_path / "manifest.txt"
    manifest.write_text("".join(f"{r}\n" for r in data["recordings"][:2]))
    out = tmp_path / "out"
    r = cluster_run(cluster, manifest, out, esd_bin, esd_args=args)
    assert r.returncode == 0, r.stderr
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "done"]
    first = load(out / "dataset.json")

    # A model file changed (its card, one more newline: the same model in another file):
    # both redone, to the same numbers.
    card = models / "trajectory.json"
    card.write_text(card.read_text() + "\n")
    r = cluster_run(cluster, manifest, out, esd_bin, esd_args=args)
    assert r.returncode == 0, r.stderr
    assert [p["status"] for p in load(out / "procedures.json")] == ["done", "done"], \
        "a result made with another model file was kept"
    assert load(out / "dataset.json") == first

    # Other arguments: both redone, with them (every second frame).
    every = [*args, "--every", "2"]
    r = cluster_run(cluster, manifest, out, esd_bin, esd_args=every)
    assert r.returncode == 0, r.stderr
    procedures = load(out / "procedures.json")
    assert [p["status"] for p in procedures] == ["done", "done"], \
        "a result made with other arguments was kept"
    halved = load(out / "dataset.json")
    assert halved["frames_total"] * 2 == first["frames_total"] == 40, (halved, first)
    for p in procedures:
        assert load(out / p["id"] / "done.json")["key"]["args"] == every


def test_a_lost_node_is_retried_on_another(data, cluster, sequential, esd_bin, tmp_path):
    """Catches: a procedure whose node was lost mid-run (the second node's raylet SIGKILLed
    while its esd-replay runs there) recorded as failed instead of retried by Ray, run or
    merged twice, the lost attempt's temporary folder left in OUT, or its esd-replay left
    running on the lost node (the child must die with its Ray worker)."""
    second = cluster.ensure_second()
    raylet = second.raylet_pid()
    log = tmp_path / "invocations.log"
    armed = tmp_path / "armed"
    lost = tmp_path / "lost"
    wrapper = tmp_path / "esd-replay"
    # The first eval on the second node (its workers carry RAY_RAYLET_PID) stops the real
    # binary once it has the recording open (mapped or as a file descriptor) and SIGKILLs the
    # node's raylet and the Ray worker running the task (the wrapper's parent), as a node
    # that loses its power would: the run is lost mid-way and can never finish, and nothing
    # of the node cleans up after it. Evals on the head wait (bounded) until then, so that
    # the head's one CPU is busy and a task must go to the second node.
    wrapper.write_text(f"""#!/usr/bin/env bash
echo "run $$ ${{RAY_RAYLET_PID:-none}} $*" >> {log}
worker=$PPID
if [ "$1" = eval ] && [ "$RAY_RAYLET_PID" = {raylet} ]; then
  if mkdir {armed} 2>/dev/null; then
    ( for i in $(seq 3000); do
        if grep -qs '[.]mcap' /proc/$$/maps || ls -l /proc/$$/fd 2>/dev/null | grep -q '[.]mcap'; then
          kill -STOP $$; kill -9 {raylet} $worker && echo "killed $$" >> {log}; touch {lost}; exit
        fi
        sleep 0.01
      done; echo "missed $$" >> {log}; touch {lost} ) &
  fi
elif [ "$1" = eval ]; then
  for i in $(seq 1200); do [ -e {lost} ] && break; sleep 0.1; done
fi
exec {esd_bin} "$@"
""")
    wrapper.chmod(0o755)
    out = tmp_path / "out"
    killed_pid = None
    try:
        r = cluster_run(cluster, data["manifest"], out, str(wrapper))
        lines = log.read_text().splitlines()
        killed = [int(x.split()[1]) for x in lines if x.startswith("killed ")]
        assert len(killed) == 1, f"the second node was not lost mid-run: {lines}"
        killed_pid = killed[0]
        evals = [x.split() for x in lines if x.startswith("run ") and x.split()[3] == "eval"]
        on_lost = [e for e in evals if e[2] == str(raylet)]
        assert int(on_lost[0][1]) == killed_pid, lines
        lost_rec = on_lost[0][4]
        assert r.returncode == 0, r.stderr
        # The lost run is run again. The head loses nothing: no procedure runs twice there
        # (a task that already gave its result is not run again). A worker of the lost node
        # may still be handed a task by its owner before it exits (Ray reuses a worker's lease
        # without its raylet): such a run is lost too, and run again on the head.
        head = str(cluster.head.raylet_pid())
        assert {e[2] for e in evals} <= {head, str(raylet)}, lines
        assert [e[4] for e in evals[evals.index(on_lost[0]) + 1:]].count(lost_rec) >= 1, \
            f"the lost run was not run again: {lines}"
        for rec in data["recordings"]:
            on_head = [e for e in evals if e[4] == str(rec) and e[2] == head]
            assert len(on_head) <= 1 and any(e[4] == str(rec) for e in evals), (rec, lines)
        # The node is gone (its `ray start` stopped what was left of it), and so is the lost
        # run's esd-replay (stopped, it could only end by the SIGKILL of its worker's death).
        second.proc.wait(timeout=WAIT_S)
        assert wait_for(lambda: not alive(killed_pid)), \
            f"the lost run's esd-replay (pid {killed_pid}) is still running"

        procedures = load(out / "procedures.json")
        assert [p["status"] for p in procedures] == ["done"] * 4, procedures
        assert without_report_paths(load(out / "dataset.json")) == \
            without_report_paths(sequential["dataset"])
        assert load(out / "failures.json") == []
        left = [p.name for p in out.iterdir() if p.name.startswith(".")]
        assert not left, f"temporary folders left: {left}"
        ids = sorted(p["id"] for p in procedures)
        assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ids
    finally:
        # A stopped esd-replay that outlived its node (when the test fails) is ended here.
        try:
            if killed_pid is not None and alive(killed_pid) and \
                    b"esd-replay" in Path(f"/proc/{killed_pid}/cmdline").read_bytes():
                os.kill(killed_pid, signal.SIGKILL)
        except OSError:
            pass
