"""A model's input tensor back in 0..255 levels, by its card's normalisation (docs/design.md,
*Model contract*): `levels = (tensor * std + mean) / scale`, per channel; the one place the
tests' scripts undo it."""

import numpy as np


def levels(planes, card):
    """`planes` (..., 3, H, W: channel-first RGB planes, any leading axes) de-normalised by
    `card["normalization"]`, in 0..255 levels (floats, not rounded)."""
    norm = card["normalization"]
    mean = np.array(norm["mean"])[:, None, None]
    std = np.array(norm["std"])[:, None, None]
    return (planes * std + mean) / norm["scale"]
