"""Reads `esd-replay eval --dump-inputs DIR` back with numpy and prints what the test checks.

argv: DIR TRAJECTORY_CARD CONFIDENCE_CARD CONTEXT_STEP (frames between context frames).
Prints JSON: per task the file count, shapes and dtypes, the largest distance of the
de-normalised values from whole 0..255 levels, and for the trajectory inputs how far each
frame's context planes are from the current-frame planes of the frames they are.
"""
import json
import sys
from pathlib import Path

import numpy as np

from model_inputs import levels as levels_of

folder, traj_card, conf_card, step = Path(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])
cards = {"trajectory": json.load(open(traj_card)), "confidence": json.load(open(conf_card))}
out = {}
for task, card in cards.items():
    files = sorted((folder / task).glob("*.npy"))
    arrays = {int(f.stem): np.load(f) for f in files}
    worst = 0.0
    for a in arrays.values():
        planes = a.reshape(-1, 3, a.shape[2], a.shape[3])
        levels = levels_of(planes, card)
        worst = max(worst, float(np.abs(levels - np.round(levels)).max()))
        worst = max(worst, float(max(-levels.min(), levels.max() - 255.0, 0.0)))
    entry = {
        "files": len(files),
        "shapes": sorted({str(list(a.shape)) for a in arrays.values()}),
        "dtypes": sorted({str(a.dtype) for a in arrays.values()}),
        "off_level": worst,
    }
    if task == "trajectory":
        n = card["frames"]
        checked, context_diff = 0, 0.0
        for frame, a in arrays.items():
            for k in range(n - 1):
                back = (n - 1 - k) * step
                if frame - back in arrays:
                    current = arrays[frame - back][0, 3 * (n - 1):]
                    context_diff = max(context_diff, float(np.abs(a[0, 3 * k:3 * k + 3] - current).max()))
                    checked += 1
        entry["context_checked"] = checked
        entry["context_diff"] = context_diff
    out[task] = entry
print(json.dumps(out))
