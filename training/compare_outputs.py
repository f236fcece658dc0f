#!/usr/bin/env python3
"""How far a quantised model's outputs are from its float32 original's, on dumped model inputs.

Runs both models with ONNX Runtime (one thread each) on the `.npy` tensors that
`esd-replay eval REC --dump-inputs DIR` writes (DIR/confidence or DIR/trajectory, as the float
model's card says) and prints, as JSON: the number of inputs, the max and mean absolute
difference of the outputs in the model's output units (0..255 for a confidence model), the float
outputs' own spread (std, min, max) to read them against, and the median time per run of each.

Use inputs the quantised model was not calibrated on (another part of the recording, or
another recording), or the figure is optimistic.

Usage:
    python training/compare_outputs.py FLOAT.onnx INT8.onnx --inputs DIR [--max-inputs 32]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort


def session(path: Path) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("float_model", type=Path)
    p.add_argument("quantized_model", type=Path)
    p.add_argument("--inputs", type=Path, required=True, help="the folder of `eval --dump-inputs`")
    p.add_argument("--max-inputs", type=int, default=32, help="inputs used (spread evenly)")
    args = p.parse_args()

    card = json.loads(args.float_model.with_suffix(".json").read_text())
    files = sorted((args.inputs / card["task"]).glob("*.npy"))
    if not files:
        sys.exit(f"{args.inputs / card['task']}: no .npy inputs")
    if len(files) > args.max_inputs:
        picks = np.linspace(0, len(files) - 1, args.max_inputs).round().astype(int)
        files = [files[i] for i in sorted(set(picks.tolist()))]

    sessions = [session(args.float_model), session(args.quantized_model)]
    names = [s.get_inputs()[0].name for s in sessions]
    diffs, floats, times = [], [], [[], []]
    for f in files:
        x = np.load(f).astype(np.float32)
        outs = []
        for k, (s, name) in enumerate(zip(sessions, names)):
            t = time.perf_counter()
            outs.append(s.run(None, {name: x})[0].astype(np.float64))
            times[k].append(time.perf_counter() - t)
        diffs.append(np.abs(outs[0] - outs[1]).ravel())
        floats.append(outs[0].ravel())
    d, y = np.concatenate(diffs), np.concatenate(floats)
    print(json.dumps({
        "inputs": len(files),
        "max_abs_diff": float(d.max()),
        "mean_abs_diff": float(d.mean()),
        "float_output": {"std": float(y.std()), "min": float(y.min()), "max": float(y.max())},
        "ms_per_run": {
            "float": 1e3 * float(np.median(times[0])),
            "quantized": 1e3 * float(np.median(times[1])),
        },
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
