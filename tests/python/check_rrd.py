"""Checks an .rrd written by esd-replay against its `--report` JSON, with the official rerun-sdk.

    python tests/python/check_rrd.py OUT.rrd REPORT.json [--allow-missing ENTITY ...] [--index]

Checks (docs/design.md#rerun-layout, #seeing-the-output):
* `rerun rrd verify OUT.rrd` passes (the `rerun` CLI of the same environment);
* every entity of the layout is present (ground-truth entities, the safety margin and the metrics
  only where the report has annotated frames / values, `events` only where it has events);
* the timelines `frame` and `capture_time` exist; `endoscope/image` has exactly one row per logged
  frame on `frame` (the report's `logged_frames`, else the number of `frames`, decimated by
  `log_every`), and its `capture_time` is the frame's `log_time_ns` where the report gives it;
* each metric entity's (frame -> value) series equals the one of the report's `frames` (the same
  frame indices, values within 1e-9 relative, no NaN logged, one row per frame).

With `--index` (the index `OUT.rrd` of `--split`): the run's curves, events and summary only —
the metric series as above, and no view (`endoscope/...`, `kinematics/...`, `inputs/...`) at all.

Prints one JSON object of findings on stdout. Exit 0 when every check passes, 1 with the failures
on stderr otherwise (2 for bad usage or unreadable input).
"""

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

# The layout of docs/design.md#rerun-layout, without the leading slash the reader adds.
IMAGE = "endoscope/image"
IMAGE_ARCHETYPES = ("EncodedImage", "Image")  # recorded JPEG/PNG bytes, or raw frames
ALWAYS = [
    IMAGE,
    "endoscope/trajectory/predicted",
    "endoscope/confidence/predicted",
    "endoscope/tip/left",
    "endoscope/tip/right",
    "summary",
]
TRAJECTORY_GT = "endoscope/trajectory/ground_truth"
CONFIDENCE_GT = "endoscope/confidence/ground_truth"
MARGIN = "endoscope/safety_margin"
KINEMATICS_PREFIXES = ["kinematics/left/", "kinematics/right/"]
VIEW_PREFIXES = ("endoscope/", "kinematics/", "inputs/")

# The A/B delta curves' folder (docs/design.md#rerun-layout).
DELTA = "metrics/delta"


def metric_curves(table_path):
    """metric entity -> path of keys into one element of the report's `frames`, from the metric
    table (`esd_core::metrics::table_json`, written by the test): every metric with a curve."""
    table = json.loads(Path(table_path).read_text())
    curves = {m["series"]["path"]: tuple(m["frame_path"]) for m in table if m["series"]}
    if not curves:
        raise SystemExit(f"{table_path}: no metric has a curve")
    # the A/B delta curves: B − A of each A/B metric, in the frame's `compare.delta`
    deltas = {f"{DELTA}/{m['key']}": ("compare", "delta", m["key"]) for m in table if m["ab"]}
    return dict([*curves.items(), *deltas.items()])


SCALAR_COLUMN = "{entity}:Scalars:scalars"
REL_TOL = 1e-9
ABS_TOL = 1e-12


def strip(path):
    return path[1:] if path.startswith("/") else path


def dig(obj, keys):
    for k in keys:
        if not isinstance(obj, dict) or k not in obj or obj[k] is None:
            return None
        obj = obj[k]
    return obj


def close(a, b):
    return abs(a - b) <= max(REL_TOL * max(abs(a), abs(b)), ABS_TOL)


def expected_series(frames, keys):
    """frame -> value from the report; NaN, infinities and absent keys are not logged."""
    out = {}
    for f in frames:
        v = dig(f, keys)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if math.isfinite(v):
            out[int(f["frame"])] = float(v)
    return out


def scalar_of(cell):
    """A Scalars cell as read by to_pandas(): an array/list of one float, or None."""
    if cell is None:
        return None
    if isinstance(cell, float) and math.isnan(cell):
        return None  # pandas' missing value
    arr = np.asarray(cell, dtype=np.float64).ravel()
    if arr.size == 0:
        return None
    if arr.size != 1:
        raise ValueError(f"expected one scalar per row, got {arr.size}: {arr.tolist()}")
    return float(arr[0])


def describe_diff(want, got, limit=8):
    missing = sorted(set(want) - set(got))
    extra = sorted(set(got) - set(want))
    differ = [(k, want[k], got[k]) for k in sorted(set(want) & set(got)) if not close(want[k], got[k])]
    parts = []
    if missing:
        parts.append(f"{len(missing)} frame(s) in the report but not in the rrd, first {missing[:limit]}")
    if extra:
        parts.append(f"{len(extra)} frame(s) in the rrd but not in the report, first {extra[:limit]}")
    if differ:
        shown = ", ".join(f"frame {k}: report {w!r} rrd {g!r}" for k, w, g in differ[:limit])
        parts.append(f"{len(differ)} value(s) differ ({shown})")
    return "; ".join(parts)


def entity_batches(chunks, entity):
    """The record batches of the non-static chunks of `entity` on the frame timeline. The copies of
    the worst frames' views logged on the `worst` timeline alone are left out (tests/review.rs
    checks them)."""
    for c in chunks:
        if strip(c.entity_path) == entity and not c.is_static:
            batch = c.to_record_batch()
            if "frame" in batch.schema.names or "worst" not in batch.schema.names:
                yield batch


def raw_rows(chunks, entity, timeline, archetypes):
    """The values on `timeline` (None where a row has none) of every non-static row of `entity` that
    holds data of one of `archetypes` (e.g. `Scalars`: a column `Scalars:scalars` not null; rows of
    other archetypes on the same entity, a `Clear` or a `Transform3D`, are not counted). Counted
    from the chunks themselves: the dataframe reader folds rows of the same index value into one."""
    prefixes = tuple(f"{a}:" for a in archetypes)
    values = []
    for batch in entity_batches(chunks, entity):
        names = batch.schema.names
        data_cols = [n for n in names if n.startswith(prefixes)]
        if not data_cols:
            continue
        mask = np.zeros(batch.num_rows, bool)
        for n in data_cols:
            mask |= ~np.asarray(batch.column(n).is_null().to_numpy(zero_copy_only=False), bool)
        if timeline in names:
            col = batch.column(timeline)
            if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
                col = col.cast(pa.int64())  # capture_time: nanoseconds since the epoch
            col = col.to_pylist()
        else:
            col = [None] * batch.num_rows
        values.extend(v for v, keep in zip(col, mask) if keep)
    return values


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("report", type=Path)
    ap.add_argument("--allow-missing", action="append", default=[], metavar="ENTITY",
                    help="an entity (or prefix ending in /) that may be absent, e.g. endoscope/tip/left")
    ap.add_argument("--metric-table", type=Path, required=True,
                    help="the metric table as JSON (esd_core::metrics::table_json)")
    ap.add_argument("--index", action="store_true",
                    help="the index of a --split run: curves, events and summary, no views")
    args = ap.parse_args()

    import rerun as rr
    from rerun.experimental import RrdReader

    failures = []
    findings = {"rrd": str(args.rrd), "report": str(args.report), "rerun_sdk": rr.__version__}

    try:
        report = json.loads(args.report.read_text())
    except (OSError, ValueError) as e:
        print(f"check_rrd: cannot read the report {args.report}: {e}", file=sys.stderr)
        return 2
    if not args.rrd.is_file():
        print(f"check_rrd: no such file {args.rrd}", file=sys.stderr)
        return 2
    frames = report.get("frames") or []
    for f in frames:
        if "frame" not in f:
            print("check_rrd: a report frame has no \"frame\" index", file=sys.stderr)
            return 2

    # 1. rerun rrd verify
    cli = Path(sys.executable).parent / "rerun"
    proc = subprocess.run([str(cli), "rrd", "verify", str(args.rrd)], capture_output=True, text=True)
    verify_tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
    findings["rrd_verify"] = {"rc": proc.returncode, "tail": verify_tail}
    if proc.returncode != 0:
        failures.append(f"`rerun rrd verify` exited {proc.returncode}: {' | '.join(verify_tail)}")

    # 2. load
    try:
        chunks = list(RrdReader(args.rrd).stream())
        store = RrdReader(args.rrd).stream().collect()
        schema = store.schema()
    except Exception as e:  # noqa: BLE001 - any load failure is a finding
        failures.append(f"rerun-sdk cannot read {args.rrd}: {type(e).__name__}: {e}")
        return finish(findings, failures)
    entities = sorted(strip(p) for p in schema.entity_paths())
    timelines = sorted(i.name for i in schema.index_columns())
    findings["entities"] = entities
    findings["timelines"] = timelines
    findings["chunks"] = len(chunks)

    # 3. timelines
    for tl in ("frame", "capture_time"):
        if tl not in timelines:
            failures.append(f"timeline {tl!r} missing (timelines: {timelines})")

    # 4. entities
    annotated_traj = any(dig(f, ("trajectory",)) is not None for f in frames)
    annotated_conf = any(dig(f, ("confidence",)) is not None for f in frames)
    has_events = any(f.get("events") for f in frames)
    required = ["summary"] if args.index else list(ALWAYS)
    if annotated_traj and not args.index:
        required.append(TRAJECTORY_GT)
    if annotated_conf and not args.index:
        required.append(CONFIDENCE_GT)
    if (annotated_traj or annotated_conf) and not args.index:
        required.append(MARGIN)
    if has_events:
        required.append("events")
    metric_expect = {e: expected_series(frames, keys) for e, keys in metric_curves(args.metric_table).items()}
    required += [e for e, s in metric_expect.items() if s]

    def allowed(e):
        return any(e == a.rstrip("/") or (a.endswith("/") and e.startswith(a)) for a in args.allow_missing)

    present = set(entities)
    missing = [e for e in required if e not in present and not allowed(e)]
    if args.index:
        # Views on the frame timeline; the worst frames' views are there on the `worst` timeline.
        views = [e for e in entities if e.startswith(VIEW_PREFIXES)
                 and any(True for _ in entity_batches(chunks, e))]
        if views:
            failures.append(f"the index holds views: {views[:8]}")
    for prefix in [] if args.index else KINEMATICS_PREFIXES:
        joints = [e for e in entities if e.startswith(prefix)]
        findings.setdefault("kinematics", {})[prefix.rstrip("/")] = len(joints)
        if not joints and not allowed(prefix):
            missing.append(prefix + "<joint>")
    findings["missing_entities"] = missing
    if missing:
        failures.append(f"{len(missing)} entit(y/ies) missing: {missing} (present: {entities})")

    # 5. image rows
    log_every = int(report.get("log_every") or 1)
    if report.get("logged_frames") is not None:
        want_rows = int(report["logged_frames"])
    else:
        want_rows = math.ceil(len(frames) / log_every) if log_every > 1 else len(frames)
    image_frames = raw_rows(chunks, IMAGE, "frame", IMAGE_ARCHETYPES)
    image_times = raw_rows(chunks, IMAGE, "capture_time", IMAGE_ARCHETYPES)
    findings["image_rows"] = {"expected": want_rows, "rows": len(image_frames),
                              "distinct_frames": len({f for f in image_frames if f is not None})}
    if IMAGE in present and not args.index:
        if len(image_frames) != want_rows:
            failures.append(f"{IMAGE}: {len(image_frames)} rows, expected {want_rows} (one per logged frame)")
        if any(f is None for f in image_frames):
            failures.append(f"{IMAGE}: rows without a `frame` time")
        if len({f for f in image_frames if f is not None}) != len(image_frames):
            failures.append(f"{IMAGE}: several rows on the same frame")
        if any(t is None for t in image_times):
            failures.append(f"{IMAGE}: rows without a `capture_time` time")
        report_frames = {int(f["frame"]) for f in frames}
        stray = sorted({f for f in image_frames if f is not None} - report_frames) if frames else []
        if stray:
            failures.append(f"{IMAGE}: frames not in the report, first {stray[:8]}")
        want_time = {int(f["frame"]): int(f["log_time_ns"]) for f in frames if f.get("log_time_ns") is not None}
        bad_time = [(fr, want_time[fr], t) for fr, t in zip(image_frames, image_times)
                    if fr in want_time and t is not None and t != want_time[fr]]
        if bad_time:
            shown = ", ".join(f"frame {fr}: report {w} rrd {t}" for fr, w, t in bad_time[:5])
            failures.append(f"{IMAGE}: capture_time differs from log_time_ns on {len(bad_time)} frame(s) ({shown})")

    # 6. metrics
    try:
        df = store.reader(index="frame", contents="/metrics/**").to_pandas()
    except Exception as e:  # noqa: BLE001
        failures.append(f"reading /metrics/** on `frame` failed: {type(e).__name__}: {e}")
        return finish(findings, failures)
    columns = [str(c) for c in df.columns]
    findings["metric_columns"] = columns
    logged = {f for f in image_frames if f is not None}
    metric_findings = {}
    for entity, want in metric_expect.items():
        col = SCALAR_COLUMN.format(entity="/" + entity)
        if col not in df.columns:
            if want:
                failures.append(f"{entity}: no column {col!r} (columns seen: {columns})")
            metric_findings[entity] = {"expected": len(want), "rows": 0}
            continue
        got = {}
        nan_frames = []
        try:
            for fr, cell in zip(df["frame"].tolist(), df[col].tolist()):
                v = scalar_of(cell)
                if v is None:
                    continue
                if not math.isfinite(v):
                    nan_frames.append(int(fr))
                    continue
                got[int(fr)] = v
        except ValueError as e:
            failures.append(f"{entity}: {e} (column {col!r})")
            continue
        rows = len(raw_rows(chunks, entity, "frame", ("Scalars",)))
        metric_findings[entity] = {"expected": len(want), "rows": rows, "frames": len(got) + len(nan_frames)}
        if nan_frames:
            failures.append(f"{entity}: non-finite values logged on {len(nan_frames)} frame(s), first {nan_frames[:8]}")
        if rows != len(got) + len(nan_frames):
            failures.append(f"{entity}: {rows} rows for {len(got) + len(nan_frames)} distinct frames (a frame logged twice?)")
        if log_every > 1 and set(got) != set(want):
            # decimated output: the metrics may be logged for every frame or for the logged ones only
            want = {k: v for k, v in want.items() if k in logged}
            metric_findings[entity]["restricted_to_logged_frames"] = True
        diff = describe_diff(want, got)
        if diff:
            failures.append(f"{entity} ({col}): {diff} (columns seen: {columns})")
    findings["metrics"] = metric_findings

    # 6b. the episode curves: per kind, 0 on the frame before each episode, 1 on its first and
    # last frame, 0 on the frame after (later rows win on a shared frame, as in the viewer)
    episodes = report.get("events") or []
    want_episodes = {}
    for ep in episodes:
        curve = want_episodes.setdefault(f"episodes/{ep['kind']}", {})
        if ep["start_frame"] > 0:
            curve[ep["start_frame"] - 1] = 0.0
        curve[ep["start_frame"]] = 1.0
        curve[ep["end_frame"]] = 1.0
        curve[ep["end_frame"] + 1] = 0.0
    if want_episodes and allowed("episodes/") and not any(e.startswith("episodes/") for e in entities):
        findings["episodes"] = "not in this recording (allowed)"
    elif want_episodes:
        try:
            edf = store.reader(index="frame", contents="/episodes/**").to_pandas()
        except Exception as e:  # noqa: BLE001
            failures.append(f"reading /episodes/** on `frame` failed: {type(e).__name__}: {e}")
            return finish(findings, failures)
        episode_findings = {}
        for entity, want in want_episodes.items():
            col = SCALAR_COLUMN.format(entity="/" + entity)
            if col not in edf.columns:
                failures.append(f"{entity}: no column {col!r} (columns: {list(edf.columns)})")
                continue
            got = {int(fr): scalar_of(c) for fr, c in zip(edf["frame"].tolist(), edf[col].tolist())
                   if scalar_of(c) is not None}
            episode_findings[entity] = {"expected": len(want), "frames": len(got)}
            diff = describe_diff(want, got)
            if diff:
                failures.append(f"{entity}: {diff}")
        findings["episodes"] = episode_findings

    # 7. ground truth where the metrics say a frame was annotated
    for gt_entity, metric, archetypes in ((TRAJECTORY_GT, "metrics/trajectory/ade", ("LineStrips2D", "Points2D")),
                                          (CONFIDENCE_GT, "metrics/confidence/mae", ("Image", "EncodedImage"))):
        if gt_entity not in present:
            continue
        gt_frames = {f for f in raw_rows(chunks, gt_entity, "frame", archetypes) if f is not None}
        need = set(metric_expect[metric])
        if log_every > 1:
            need &= logged
        lacking = sorted(need - gt_frames)
        findings.setdefault("ground_truth_rows", {})[gt_entity] = len(gt_frames)
        if lacking:
            failures.append(f"{gt_entity}: no row on {len(lacking)} frame(s) that have {metric}, first {lacking[:8]}")

    return finish(findings, failures)


def finish(findings, failures, script="check_rrd"):
    """Prints the findings as JSON and the failures on stderr; the exit status."""
    findings["ok"] = not failures
    findings["failures"] = failures
    print(json.dumps(findings, indent=1, default=str))
    if failures:
        print(f"{script}: FAILED", file=sys.stderr)
        for f in failures:
            print(f"  - {f}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
