#!/usr/bin/env python3
"""How far the replay's model inputs are from the training-time preprocessing (issue 15).

The replay decodes JPEGs at a reduced DCT scale (jpeg-decoder, 1/2 or 1/4) before the bilinear
resize; training (and the replay before) decoded in full. This reads the tensors of
`esd-replay eval REC --dump-inputs DIR`, de-normalises them to 0..255 levels, and compares the
current-frame planes with PIL's full decode + `Image.resize(..., BILINEAR)` of the same frames
(read from the recording with the official `mcap` reader).

Usage: python benches/input_levels.py REC.mcap DIR models/trajectory.json models/confidence.json
Prints, per model, the share of values that differ and the distribution of |difference| in levels.
"""
import io
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from PIL import Image

rec, folder = sys.argv[1], Path(sys.argv[2])
cards = {"trajectory": json.load(open(sys.argv[3])), "confidence": json.load(open(sys.argv[4]))}

frames = []
with open(rec, "rb") as f:
    for _, channel, message in make_reader(f).iter_messages():
        if channel.topic.endswith("image/compressed"):
            start = message.data.find(b"\xff\xd8\xff")
            frames.append(Image.open(io.BytesIO(message.data[start:])).convert("RGB"))

for task, card in cards.items():
    norm = card["normalization"]
    mean, std = np.array(norm["mean"]), np.array(norm["std"])
    diffs = []
    for f in sorted((folder / task).glob("*.npy")):
        a = np.load(f)[0, -3:]  # the current frame's planes
        levels = np.round((a * std[:, None, None] + mean[:, None, None]) / norm["scale"])
        ref = frames[int(f.stem)].resize((card["width"], card["height"]), Image.BILINEAR)
        ref = np.asarray(ref, dtype=np.float64).transpose(2, 0, 1)
        diffs.append(np.abs(levels - ref).ravel())
    d = np.concatenate(diffs)
    print(f"{task} ({card['width']}x{card['height']}, {len(diffs)} frames): "
          f"{(d > 0).mean() * 100:.1f}% of values differ; |diff| mean {d.mean():.2f}, "
          f"p99 {np.percentile(d, 99):.0f}, max {d.max():.0f} levels; "
          f"share > 2 levels {(d > 2).mean() * 100:.2f}%")
