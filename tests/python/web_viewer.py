"""Opens esd-replay's web viewer in headless Chromium (Debian's, driven by Playwright), waits for
the recording to show, takes a screenshot and measures its pixels.

    python tests/python/web_viewer.py URL OUT.png [--chromium /usr/bin/chromium] [--wait-s 40]

Prints JSON: {"width", "height", "jet_fraction", "tissue_fraction", "jet_in_endoscope_px",
"distinct_colours", "console_errors"}: the JET overlay's cyan-to-yellow pixels (colours neither the
viewer's grey UI nor the synthetic scene has: the demo's recorded frames hold none), the tissue's
red pixels, the JET pixels inside the endoscope view (the box the tissue spans, so the plots'
legend dots do not count), and how many colours the screenshot holds.
"""

import argparse
import json
import time

import numpy as np
from PIL import Image
from playwright.sync_api import sync_playwright

ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def measure(path):
    rgb = np.asarray(Image.open(path).convert("RGB")).astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    spread = rgb.max(axis=2) - rgb.min(axis=2)
    # JET between cyan and yellow: green high and one of red or blue low
    jet = (g >= 140) & ((r <= 110) | (b <= 110)) & (spread >= 90)
    # the synthetic tissue: red well above green and blue
    tissue = (r >= 120) & (r >= g + 40) & (r >= b + 30)
    n = r.size
    colours = len(np.unique(rgb.reshape(-1, 3) // 8, axis=0))
    ys, xs = np.nonzero(tissue)
    jet_in_endoscope = 0
    if len(ys):
        y0, y1 = np.percentile(ys, [1, 99]).astype(int)
        x0, x1 = np.percentile(xs, [1, 99]).astype(int)
        jet_in_endoscope = int(jet[y0 : y1 + 1, x0 : x1 + 1].sum())
    return {
        "jet_in_endoscope_px": jet_in_endoscope,
        "width": int(rgb.shape[1]),
        "height": int(rgb.shape[0]),
        "jet_fraction": float(jet.sum()) / n,
        "tissue_fraction": float(tissue.sum()) / n,
        "distinct_colours": int(colours),
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("out")
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--wait-s", type=float, default=40.0)
    a = p.parse_args()
    errors = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=a.chromium, args=ARGS, headless=True)
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(a.url, wait_until="load", timeout=120_000)
        page.wait_for_selector("canvas", timeout=120_000)
        # the Wasm compiles and the data streams in, in software rendering: give it time
        deadline = time.time() + a.wait_s
        while time.time() < deadline:
            page.wait_for_timeout(2_000)
        page.screenshot(path=a.out)
        browser.close()
    stats = measure(a.out)
    stats["console_errors"] = errors[:20]
    print(json.dumps(stats))


if __name__ == "__main__":
    main()
