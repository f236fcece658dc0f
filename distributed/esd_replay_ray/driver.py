"""The run: which procedures are done already, one Ray task for each of the others, the progress
bar, and ``esd-replay merge`` over the reports at the end."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from .manifest import Procedure
from .task import ChildFailed, ChildKilled, Job, Outcome, done_key, is_done, ray_task

#: What the driver writes in ``OUT/`` besides the per-procedure folders.
DATASET_JSON = "dataset.json"
DATASET_CSV = "dataset.csv"
DATASET_MD = "dataset.md"
FAILURES_JSON = "failures.json"
PROCEDURES_JSON = "procedures.json"
#: Every procedure's `.rrd` files side by side (hard links), for `rerun server -d OUT/recordings`
#: (which does not look into sub-folders).
RECORDINGS = "recordings"


@dataclass
class RunOptions:
    manifest: str
    out_dir: str
    command: str
    address: str
    bin: str
    cpus_per_task: int
    gpus_per_task: float
    retries: int
    #: The CPUs of a local cluster (None: all).
    num_cpus: int | None
    extra_args: list[str]
    #: The model files (absolute) and their SHA-256.
    models: dict[str, str]
    version: str


def _task_error(e: BaseException, retries: int) -> str:
    """What a task that raised is recorded with: a child killed or a worker lost on every attempt
    (what Ray retries), or the task's own error (not retried)."""
    from ray.exceptions import RayTaskError

    cause = getattr(e, "cause", None) or e
    text = str(cause).strip() or type(cause).__name__
    if isinstance(cause, ChildKilled) or not isinstance(e, RayTaskError):
        return f"failed {retries + 1} attempts: {text.splitlines()[0]}"
    return f"task failed: {' '.join(text.split())[:500]}"


def _elsewhere(nodes: list[str | None]):
    """A scheduling strategy that prefers (soft: where the cluster has no other node, the same
    one) any node but those in ``nodes``."""
    from ray.util.scheduling_strategies import NodeLabelSchedulingStrategy, NotIn

    avoid = [n for n in nodes if n]
    if not avoid:
        return "DEFAULT"
    return NodeLabelSchedulingStrategy(hard={}, soft={"ray.io/node-id": NotIn(*avoid)})


def _start_ray(opts: RunOptions):
    import ray

    if opts.address == "local":
        ray.init(
            address="local",
            num_cpus=opts.num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            logging_level="WARNING",
            # The tasks pass small objects only: keep the shared-memory store small.
            object_store_memory=256 * 1024 * 1024,
        )
    else:
        # The package travels to the cluster's workers; the binary and the models must be on
        # every node (or on shared storage) at the same paths.
        package = str(Path(__file__).resolve().parent)
        ray.init(
            address=opts.address,
            log_to_driver=False,
            logging_level="WARNING",
            runtime_env={"py_modules": [package]},
        )
    return ray


def _run_jobs(jobs: list[Job], opts: RunOptions, outcomes: dict[str, Outcome], total: int) -> None:
    from tqdm import tqdm

    ray = _start_ray(opts)
    remote = ray.remote(ray_task)
    placement = dict(
        num_cpus=opts.cpus_per_task,
        num_gpus=opts.gpus_per_task,
        max_retries=opts.retries,
        retry_exceptions=[ChildKilled],
    )
    task = remote.options(**placement)
    bar = tqdm(total=total, initial=total - len(jobs), desc="recordings", unit="rec",
               disable=None, file=sys.stderr)
    failed = sum(o.status == "failed" for o in outcomes.values())
    bar.set_postfix(failed=failed)
    refs = {task.remote(job): job for job in jobs}
    pending = list(refs)
    # Exit 3 (the environment) or 4 (internal) on a node: the driver runs the procedure again,
    # preferring the nodes where it has not failed yet (Ray's own retries, of a child killed or a
    # worker lost, may land anywhere). Exit 2 (bad arguments) is never retried.
    failed_on: dict[str, list[str]] = {}
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                job = refs.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    cause = getattr(e, "cause", None)
                    if not isinstance(cause, ChildFailed):
                        outcome = Outcome(job.id, job.files, "failed",
                                          error=_task_error(e, opts.retries))
                    else:
                        nodes = failed_on.setdefault(job.id, [])
                        nodes.append(cause.node_id)
                        if len(nodes) <= opts.retries:
                            retry = remote.options(**placement,
                                                   scheduling_strategy=_elsewhere(nodes))
                            ref = retry.remote(job)
                            refs[ref] = job
                            pending.append(ref)
                            continue
                        outcome = Outcome(job.id, job.files, "failed", exit_code=None,
                                          error=f"failed {len(nodes)} attempts: "
                                                f"{str(cause).splitlines()[0]}")
                except ray.exceptions.RayError as e:
                    outcome = Outcome(job.id, job.files, "failed",
                                      error=_task_error(e, opts.retries))
                outcomes[job.id] = outcome
                failed += outcome.status == "failed"
                bar.update(1)
                bar.set_postfix(failed=failed)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        bar.close()
        ray.shutdown()


def _failure(opts: RunOptions, p: Procedure, o: Outcome) -> dict:
    return {
        "source": f"{opts.manifest}:{p.line_no}",
        "recordings": list(p.files) or [p.line],
        "error": o.error or "failed",
    }


def _write_json(path: Path, value) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(value, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _link_recordings(out_dir: Path, ids: list[str]) -> None:
    """Hard-links the `.rrd` files of the results `ids` into `OUT/recordings/` (a copy where the
    file system has no hard links)."""
    rrds = [rrd for i in ids for rrd in sorted((out_dir / i).glob("*.rrd"))]
    if not rrds:
        return
    folder = out_dir / RECORDINGS
    folder.mkdir(exist_ok=True)
    for rrd in rrds:
        tmp = folder / f".{rrd.name}.tmp"
        tmp.unlink(missing_ok=True)
        try:
            os.link(rrd, tmp)
        except OSError:
            shutil.copy2(rrd, tmp)
        os.replace(tmp, folder / rrd.name)


def _remove_partial(out_dir: Path) -> None:
    """Removes what tasks left half-done in ``OUT``: the temporary folder of a task whose worker
    or node was lost (its process died before it could remove it; the task itself removes it
    on every other way out) and an older result that a lost task was replacing."""
    for stale in [*out_dir.glob(".*.tmp-*"), *out_dir.glob(".*.old-*")]:
        shutil.rmtree(stale, ignore_errors=True)


def run(procedures: list[Procedure], opts: RunOptions) -> int:
    """Runs every procedure not done yet, merges, prints the dataset table; the exit code is 0
    when every procedure gave a report without problems, 1 when some failed or found problems
    in their data."""
    out_dir = Path(opts.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # Left by an earlier run that was stopped (one run per OUT at a time).
    _remove_partial(out_dir)

    outcomes: dict[str, Outcome] = {}
    jobs: list[Job] = []
    for p in procedures:
        if p.error:
            outcomes[p.id] = Outcome(p.id, list(p.files), "failed", error=p.error)
            continue
        key = done_key(opts.command, opts.extra_args, list(p.files), opts.models, opts.version)
        done = is_done(out_dir / p.id, key)
        if done is not None:
            outcomes[p.id] = Outcome(p.id, list(p.files), "skipped", exit_code=done["exit_code"],
                                     report=str(out_dir / p.id / "report.json"))
            continue
        jobs.append(Job(
            id=p.id,
            files=list(p.files),
            out_dir=str(out_dir),
            command=opts.command,
            bin=opts.bin,
            workers=opts.cpus_per_task,
            extra_args=opts.extra_args,
            key=key,
            cwd=os.getcwd(),
            use_gpu=opts.gpus_per_task > 0,
        ))
    if jobs:
        _run_jobs(jobs, opts, outcomes, len(procedures))
        # Every task has ended: what a lost attempt left is no result (its retry's is).
        _remove_partial(out_dir)

    ordered = [(p, outcomes[p.id]) for p in procedures]
    _link_recordings(out_dir, [o.id for _, o in ordered if o.report])
    failures = [_failure(opts, p, o) for p, o in ordered if o.status == "failed"]
    _write_json(out_dir / FAILURES_JSON, failures)
    _write_json(out_dir / PROCEDURES_JSON, [asdict(o) for _, o in ordered])
    for f in failures:
        print(f"failed: {f['source']} ({'; '.join(f['recordings'])}): {f['error']}",
              file=sys.stderr)
    counts = {s: sum(o.status == s for _, o in ordered) for s in ("done", "skipped", "failed")}
    print(f"esd-replay-ray: {len(procedures)} procedures: {counts['done']} done, "
          f"{counts['skipped']} done before (skipped), {counts['failed']} failed",
          file=sys.stderr)

    reports = [o.report for _, o in ordered if o.report]
    if not reports:
        print("esd-replay-ray: no report to merge", file=sys.stderr)
        return 1
    merge = [opts.bin, "merge", *reports,
             "--json", str(out_dir / DATASET_JSON),
             "--csv", str(out_dir / DATASET_CSV),
             "--markdown", str(out_dir / DATASET_MD),
             "--failures", str(out_dir / FAILURES_JSON)]
    sys.stdout.flush()
    rc = subprocess.run(merge, check=False).returncode
    print(f"esd-replay-ray: dataset in {out_dir / DATASET_JSON}", file=sys.stderr)
    if rc not in (0, 1):
        return rc if rc > 0 else 1
    return 1 if (failures or rc == 1) else 0
