"""The command line of ``esd-replay-ray``: ``run MANIFEST --out DIR [options] [-- esd-replay args]``."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from .manifest import ManifestError, read_manifest
from .task import EXIT_INTERRUPTED, EXIT_USAGE, sha256_file

COMMANDS = ("eval", "replay", "robustness")

#: Options the driver sets itself (outputs per procedure, workers per task, the device).
DRIVER_OPTIONS = ("--json", "--report", "-o", "--output", "--csv", "--markdown", "--rrd",
                  "--spawn", "--connect", "--workers")


class UsageError(Exception):
    """A bad argument (exit 2)."""


def _at_least(minimum, cast, what: str):
    """An argparse type: ``cast`` of the argument, refused below ``minimum`` (or not a number)."""

    def parse(s: str):
        try:
            v = cast(s)
        except ValueError:
            v = None
        if v is None or not v >= minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}")
        return v

    return parse


_positive_int = _at_least(1, int, "a positive integer")
_non_negative_int = _at_least(0, int, "0 or more")
_non_negative_float = _at_least(0.0, float, "0 or more")


def _address(s: str) -> str:
    if s in ("auto", "local") or s.startswith("ray://"):
        return s
    raise argparse.ArgumentTypeError(f"expected auto, local or ray://HOST:PORT, got {s!r}")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="esd-replay-ray",
        description="Runs esd-replay over many recorded procedures on a Ray cluster (one task "
                    "per procedure) and merges the reports into one dataset.",
    )
    sub = p.add_subparsers(dest="action", required=True)
    run = sub.add_parser(
        "run",
        help="run every procedure of a manifest, then merge",
        description="MANIFEST: one procedure a line, a path or a glob (its matches are that "
                    "procedure's files), or several files of one procedure separated by ';', "
                    "relative to the manifest's folder; '#' starts a comment. Results land in "
                    "OUT/<id>/; a rerun skips the procedures done with the same command, "
                    "arguments and model files. Arguments after '--' go to esd-replay.",
    )
    run.add_argument("manifest")
    run.add_argument("--out", required=True, metavar="DIR",
                     help="results: OUT/<id>/ per procedure, OUT/dataset.{json,csv,md}")
    run.add_argument("--command", choices=COMMANDS, default="eval",
                     help="the esd-replay command run on each procedure (default: eval)")
    run.add_argument("--address", type=_address, default="local",
                     help="local (start Ray here, the default), auto (the cluster this node "
                          "belongs to) or ray://HOST:PORT (Ray Client)")
    run.add_argument("--num-cpus", type=_positive_int, metavar="N",
                     help="with --address local: the CPUs Ray may use (default: all)")
    run.add_argument("--cpus-per-task", type=_positive_int, default=1, metavar="N",
                     help="CPUs per procedure, and esd-replay's --workers (default: 1)")
    run.add_argument("--gpus-per-task", type=_non_negative_float, default=0.0, metavar="G",
                     help="GPUs per procedure: esd-replay runs with --device cuda on the "
                          "GPU Ray assigns (default: 0)")
    run.add_argument("--retries", type=_non_negative_int, default=3,
                     help="retries of a procedure whose esd-replay died of a signal, exited 3 "
                          "(the environment) or 4 (internal), or whose "
                          "Ray worker was lost (default: 3)")
    run.add_argument("--bin", default="esd-replay",
                     help="the esd-replay binary (default: the one on PATH)")
    return p


def _split_extra(argv: list[str]) -> tuple[list[str], list[str]]:
    if "--" in argv:
        i = argv.index("--")
        return argv[:i], argv[i + 1:]
    return argv, []


def _option_values(args: list[str], name: str) -> list[str]:
    """The values given to ``name`` (``--name V`` or ``--name=V``), in order."""
    values = []
    for i, a in enumerate(args):
        if a == name and i + 1 < len(args):
            values.append(args[i + 1])
        elif a.startswith(name + "="):
            values.append(a[len(name) + 1:])
    return values


def _model_files(extra: list[str]) -> tuple[list[str], list[str]]:
    """The model cards and ONNX files a run uses (absolute), and the extra arguments with
    ``--models`` made explicit when it was left to the default (``models/`` here)."""
    def last(name: str) -> str | None:
        values = _option_values(extra, name)
        return values[-1] if values else None

    models = last("--models")
    added: list[str] = []
    if models is None:
        here = Path("models")
        if (here / "trajectory.json").is_file():
            models = str(here.resolve())
            added = ["--models", models]
        elif last("--trajectory-model") is None or last("--confidence-model") is None:
            raise UsageError("no models/ here: pass the models after '--' (--models DIR, or "
                             "--trajectory-model F --confidence-model F)")
    cards = []
    for task, option in (("trajectory", "--trajectory-model"),
                         ("confidence", "--confidence-model")):
        given = last(option)
        card = Path(given).with_suffix(".json") if given else Path(models) / f"{task}.json"
        cards.append(card.resolve())
    files = []
    for card in cards:
        for f in (card, card.with_suffix(".onnx")):
            if not f.is_file():
                raise UsageError(f"model file not found: {f}")
            files.append(str(f))
    return files, added + extra


def _binary(name: str) -> tuple[str, str]:
    """The binary to run (absolute when given as a path or found on PATH) and its version."""
    path = os.path.abspath(name) if os.sep in name else (shutil.which(name) or name)
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    except OSError as e:
        raise UsageError(f"cannot run {name}: {e} (pass --bin PATH)") from e
    if out.returncode != 0:
        raise UsageError(f"{name} --version failed: {out.stderr.strip()}")
    return path, out.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, extra = _split_extra(argv)
    args = parser().parse_args(own)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if args.address == "local":
        # A local cluster lives on the loopback interface only (Ray's single-machine mode).
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    try:
        for a in extra:
            if a.split("=", 1)[0] in DRIVER_OPTIONS:
                raise UsageError(f"{a.split('=', 1)[0]} is set by esd-replay-ray itself")
        if args.gpus_per_task > 0 and _option_values(extra, "--device"):
            raise UsageError("--device is set by esd-replay-ray with --gpus-per-task")
        procedures = read_manifest(args.manifest)
        if not procedures:
            raise UsageError(f"{args.manifest}: no procedure")
        models, extra = _model_files(extra)
        binary, version = _binary(args.bin)
    except (UsageError, ManifestError) as e:
        print(f"esd-replay-ray: error: {e}", file=sys.stderr)
        return EXIT_USAGE

    from . import driver  # imports Ray, after its environment is set

    opts = driver.RunOptions(
        manifest=args.manifest,
        out_dir=os.path.abspath(args.out),
        command=args.command,
        address=args.address,
        bin=binary,
        cpus_per_task=args.cpus_per_task,
        gpus_per_task=args.gpus_per_task,
        retries=args.retries,
        num_cpus=args.num_cpus,
        extra_args=extra,
        models={f: sha256_file(f) for f in models},
        version=version,
    )
    try:
        return driver.run(procedures, opts)
    except KeyboardInterrupt:
        print("esd-replay-ray: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
