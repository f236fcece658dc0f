"""One procedure's work, run inside a Ray task: the ``esd-replay`` child, its outputs written to a
temporary folder and renamed to ``OUT/<id>/`` when complete, and the record (``done.json``) that
says which command, arguments and model files made them."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import uuid
from dataclasses import dataclass
from pathlib import Path

#: The report's file name in ``OUT/<id>/``.
REPORT = "report.json"
#: The record of a complete result in ``OUT/<id>/``.
DONE = "done.json"

#: esd-replay's exit codes (README, docs/design.md#exit-codes): 1 finished with problems in the
#: data, 2 bad arguments or cards, 3 the environment (I/O, a busy port, a missing library),
#: 4 an internal failure, 130 interrupted.
EXIT_PROBLEMS = 1
EXIT_USAGE = 2
EXIT_ENVIRONMENT = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130
#: What a Rust program that panicked exits with: an internal failure too.
EXIT_PANIC = 101


class ChildKilled(Exception):
    """The ``esd-replay`` child died of a signal (killed, out of memory): Ray retries the task."""


class ChildFailed(Exception):
    """The ``esd-replay`` child exited 3 (the environment) or 4 (an internal failure): the driver
    runs the procedure again, on another node where the cluster has one (``node_id``: where it
    failed, when it ran on Ray)."""

    def __init__(self, message: str, node_id: str | None = None):
        # Both in args, so that they survive the pickling that carries them to the driver.
        super().__init__(message, node_id)

    @property
    def node_id(self) -> str | None:
        return self.args[1]

    def __str__(self) -> str:
        return self.args[0]


@dataclass
class Job:
    """Everything a task needs to run one procedure."""

    id: str
    files: list[str]
    out_dir: str
    command: str
    bin: str
    workers: int
    #: The arguments after ``--`` on the driver's command line.
    extra_args: list[str]
    #: What a result must have been made with to be reused (see :func:`done_key`).
    key: dict
    #: The driver's working folder: relative paths in ``extra_args`` resolve against it.
    cwd: str | None = None
    use_gpu: bool = False


@dataclass
class Outcome:
    """What became of one procedure."""

    id: str
    files: list[str]
    #: ``done`` (a report, this run), ``skipped`` (a report made earlier with the same key) or
    #: ``failed``.
    status: str
    exit_code: int | None = None
    error: str | None = None
    #: The report, for ``done`` and ``skipped``.
    report: str | None = None


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def done_key(command: str, extra_args: list[str], files: list[str], models: dict[str, str],
             version: str) -> dict:
    """The identity of a result: the command, its arguments, the recordings, the model files'
    hashes and the binary's version."""
    return {
        "command": command,
        "args": list(extra_args),
        "files": list(files),
        "models": dict(models),
        "esd_replay": version,
    }


def is_done(result_dir: str | os.PathLike, key: dict) -> dict | None:
    """The record of a complete result in ``result_dir`` made with ``key``, else None (missing,
    made differently, or its report changed since)."""
    result_dir = Path(result_dir)
    try:
        done = json.loads((result_dir / DONE).read_text(encoding="utf-8"))
        if done.get("key") != key:
            return None
        if sha256_file(result_dir / REPORT) != done.get("report_sha256"):
            return None
    except (OSError, ValueError):
        return None
    return done


def _outputs_args(command: str, tmp: Path, job_id: str) -> list[str]:
    report = str(tmp / REPORT)
    if command == "replay":
        return ["-o", str(tmp / f"{job_id}.rrd"), "--report", report]
    return ["--json", report]


def _tail(path: Path, lines: int = 8) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""
    return "\n".join(text.strip().splitlines()[-lines:])


def _signal_name(n: int) -> str:
    try:
        return signal.Signals(n).name
    except ValueError:
        return f"signal {n}"


def _publish(tmp: Path, final: Path) -> None:
    """Renames the complete ``tmp`` folder to ``final``, replacing an older result."""
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{uuid.uuid4().hex[:8]}")
        os.rename(final, old)
    os.rename(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _die_with_parent() -> None:
    """In the child: a SIGKILL when its parent (the Ray worker) dies, so that a lost or
    cancelled task leaves no orphan running (Linux; elsewhere nothing)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def run_job(job: Job, gpu_ids: list[str] | None = None) -> Outcome:
    """Runs ``esd-replay`` on one procedure.

    Returns the outcome for a report (exit 0, or 1: problems found in the data), for bad
    arguments (exit 2, never retried) and for an interrupted child; raises :class:`ChildKilled`
    when the child died of a signal, for Ray to retry, and :class:`ChildFailed` when it exited 3
    (the environment) or 4 (internal; or 101, a panic), for the driver to retry elsewhere.
    """
    out = Outcome(job.id, list(job.files), "failed")
    missing = [f for f in job.files if not os.path.isfile(f)]
    if missing:
        out.error = "not found: " + ", ".join(missing)
        return out
    out_dir = Path(job.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = out_dir / f".{job.id}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    argv = [job.bin, job.command, *job.files, "--workers", str(job.workers),
            *_outputs_args(job.command, tmp, job.id)]
    env = dict(os.environ)
    if job.use_gpu:
        argv += ["--device", "cuda"]
        if gpu_ids:
            env["CUDA_VISIBLE_DEVICES"] = ",".join(str(g) for g in gpu_ids)
    argv += job.extra_args
    cwd = job.cwd if job.cwd and os.path.isdir(job.cwd) else None
    try:
        with open(tmp / "stdout.txt", "wb") as so, open(tmp / "stderr.txt", "wb") as se:
            rc = subprocess.run(argv, stdout=so, stderr=se, stdin=subprocess.DEVNULL, cwd=cwd,
                                env=env, check=False, preexec_fn=_die_with_parent).returncode
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        out.error = f"cannot run {job.bin}: {e}"
        return out
    out.exit_code = rc
    stderr = _tail(tmp / "stderr.txt")
    if rc < 0:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ChildKilled(f"esd-replay was killed by {_signal_name(-rc)}: {stderr}".strip())
    report = tmp / REPORT
    if rc in (0, EXIT_PROBLEMS) and report.is_file():
        try:
            json.loads(report.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            shutil.rmtree(tmp, ignore_errors=True)
            out.error = f"esd-replay exited {rc} with an unreadable report: {e}"
            return out
        done = {
            "key": job.key,
            "exit_code": rc,
            "report_sha256": sha256_file(report),
            "outputs": sorted(p.name for p in tmp.iterdir()),
        }
        (tmp / DONE).write_text(json.dumps(done, indent=2) + "\n", encoding="utf-8")
        _publish(tmp, out_dir / job.id)
        out.status = "done"
        out.report = str(out_dir / job.id / REPORT)
        return out
    shutil.rmtree(tmp, ignore_errors=True)
    if rc == EXIT_USAGE:
        out.error = f"bad arguments (exit 2): {stderr}"
    elif rc == EXIT_INTERRUPTED:
        out.error = f"interrupted (exit 130): {stderr}"
    elif rc == EXIT_ENVIRONMENT:
        raise ChildFailed(f"esd-replay exited 3 (the environment): {stderr}".strip())
    elif rc in (EXIT_INTERNAL, EXIT_PANIC):
        raise ChildFailed(f"esd-replay exited {rc} (an internal failure): {stderr}".strip())
    else:
        out.error = f"esd-replay exited {rc} without a report: {stderr}"
    return out


def ray_task(job: Job) -> Outcome:
    """The body of the Ray task (``ray.remote(ray_task)``): the job on the GPUs Ray assigned."""
    import ray

    try:
        return run_job(job, [str(g) for g in ray.get_gpu_ids()] if job.use_gpu else None)
    except ChildFailed as e:
        raise ChildFailed(str(e), ray.get_runtime_context().get_node_id()) from None
