"""Compares the confidence model's dumped input with what PIL (libjpeg-turbo) gives for the frame.

argv: JPEG NPY CARD. PIL decodes the JPEG twice: with `draft("RGB", (w, h))` (libjpeg's DCT
scaling, at the largest reduction whose size still covers the card's input, as the replay is
meant to decode) and in full; each is resized with `Image.resize(..., BILINEAR)` and compared,
in 0..255 levels, with the de-normalised tensor. Prints JSON: the draft size, and the max and
mean absolute difference from each.
"""
import json
import sys

import numpy as np
from PIL import Image

from model_inputs import levels as levels_of

jpeg, npy, card_path = sys.argv[1], sys.argv[2], sys.argv[3]
card = json.load(open(card_path))
w, h = card["width"], card["height"]
tensor = np.load(npy)[0]
levels = np.rint(levels_of(tensor, card))
seen = levels.transpose(1, 2, 0)

out = {}
for name, draft in [("reduced", True), ("full", False)]:
    im = Image.open(jpeg)
    if draft:
        im.draft("RGB", (w, h))
        out["draft_size"] = list(im.size)
    pil = np.asarray(im.convert("RGB").resize((w, h), Image.BILINEAR), dtype=np.float64)
    d = np.abs(pil - seen)
    out[name] = {"max": float(d.max()), "mean": float(d.mean())}
print(json.dumps(out))
