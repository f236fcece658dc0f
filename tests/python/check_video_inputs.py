"""Compares each frame's trajectory-model input (its current-frame planes, the last three of
`esd-replay eval --dump-inputs DIR`'s `trajectory/NNNNNN.npy`) with FFmpeg's picture of that
frame resized by PIL (`Image.resize(..., BILINEAR)` to the card's size).

argv: DIR REF.rgb WxH TRAJECTORY_CARD. REF.rgb: FFmpeg's decode, in presentation order, as
make_video.py writes it (picture i is frame i). Prints JSON: `frames` (files compared) and per
file in frame order `error`: the mean absolute difference in 0..255 levels from pictures i-1, i
and i+1 (null where there is none).
"""
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from model_inputs import levels

folder, reference, size, card_path = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
card = json.load(open(card_path))
w, h = (int(v) for v in size.split("x"))
pictures = np.fromfile(reference, np.uint8).reshape(-1, h, w, 3)
resized = [
    np.asarray(Image.fromarray(p).resize((card["width"], card["height"]), Image.BILINEAR),
               dtype=np.float64)
    for p in pictures
]
errors = []
for f in sorted((folder / "trajectory").glob("*.npy")):
    i = int(f.stem)
    current = np.load(f)[0][-3:]
    seen = levels(current, card).transpose(1, 2, 0)
    errors.append([
        round(float(np.abs(seen - resized[j]).mean()), 3) if 0 <= j < len(resized) else None
        for j in (i - 1, i, i + 1)
    ])
print(json.dumps({"frames": len(errors), "error": errors}))
