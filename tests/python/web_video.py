"""Whether esd-replay's web viewer draws a video recording's endoscope view at a frame: headless
Chromium opens each page (web_viewer.py's `show`: paused on --frame through the viewer's handle,
photographed once settled with a picture in the endoscope frame's box, `view_shown`, its console
errors sorted), the endoscope frame is found on the screenshot (web_viewer.py's `frame_box`), scaled to the reference pictures' size and compared
with every one of them (REF.rgb: FFmpeg's decode of the recorded samples, in presentation order,
as make_video.py writes it; picture i is frame i).

    python tests/python/web_video.py OUT_DIR REF.rgb WxH --frame N URL [URL ...]
        [--chromium /usr/bin/chromium] [--timeout-s 600]

Writes OUT_DIR/pageK.png (the screenshot of the K-th URL, 0-based), each round's picture beside
it (web_viewer.show), and OUT_DIR/pageK.view.png (the endoscope frame as cut out and scaled).
Prints JSON: `pages`, one per URL in order: web_viewer.show's result, with `view` (absent when no
frame was found on the screenshot): `frame_box` (y0, y1, x0, x1 on the screenshot), `error` (per
reference picture, the view's difference from it: the mean over the view of each pixel's largest
channel difference, in levels, the view's worst ERROR_TRIM share of pixels left out: the
trajectories, margin and tips drawn over the frame), `best_frame` (the picture closest to the
view) and `frame_error`, `neighbour_error` (the closest of frames N-1 and N+1).

Exit 0 once every page was looked at (whatever it showed); the caller asserts.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image
from playwright.sync_api import sync_playwright

from web_viewer import ARGS, frame_box, rgb_of, show

# A picture in the endoscope frame's box: its grey levels spread by this much (standard deviation,
# levels; the synthetic frames' is about 45, a black or uniform view's near 0).
PICTURE_SPREAD = 20.0
# The share of the view's pixels, the most different, left out of its difference from a picture:
# what the replay draws over the frame (thin lines and points; the confidence overlay is off with
# --opacity 0).
ERROR_TRIM = 0.10


def view_shown(rgb):
    """Whether a screenshot shows a picture in the endoscope frame's box (not the tissue-colour
    rule of web_viewer.py: small or pale frames show little of the synthetic tissue's red)."""
    box = frame_box(rgb)
    if box is None:
        return False
    y0, y1, x0, x1 = box
    return float(rgb[y0 : y1 + 1, x0 : x1 + 1].mean(axis=2).std()) >= PICTURE_SPREAD


def view_error(view, picture):
    """`view`'s difference from `picture` (same size, int RGB): the mean of each pixel's largest
    channel difference over all but the ERROR_TRIM most different pixels."""
    d = np.sort(np.abs(view - picture).max(axis=2).ravel())
    return float(d[: int(len(d) * (1.0 - ERROR_TRIM))].mean())


def measure(shot, pictures, frame, view_png):
    """The endoscope frame on `shot` compared with every picture (see the module's doc)."""
    rgb = rgb_of(shot)
    box = frame_box(rgb)
    if box is None:
        return None
    y0, y1, x0, x1 = box
    h, w = pictures[0].shape[:2]
    cut = Image.fromarray(rgb[y0 : y1 + 1, x0 : x1 + 1].astype(np.uint8))
    view_img = cut.resize((w, h), Image.BOX)
    view_img.save(view_png)
    view = np.asarray(view_img).astype(np.int32)
    error = [round(view_error(view, p), 2) for p in pictures]
    neighbours = [error[i] for i in (frame - 1, frame + 1) if 0 <= i < len(error)]
    return {
        "frame_box": list(box),
        "error": error,
        "best_frame": int(np.argmin(error)),
        "frame_error": error[frame],
        "neighbour_error": min(neighbours),
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out_dir", type=Path)
    p.add_argument("reference", type=Path)
    p.add_argument("size", help="WxH of the reference pictures")
    p.add_argument("urls", nargs="+")
    p.add_argument("--frame", type=int, required=True)
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--timeout-s", type=float, default=600.0, help="per page")
    a = p.parse_args()
    a.out_dir.mkdir(parents=True, exist_ok=True)
    w, h = (int(v) for v in a.size.split("x"))
    pictures = np.fromfile(a.reference, np.uint8).reshape(-1, h, w, 3).astype(np.int32)
    pages = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=a.chromium, args=ARGS, headless=True)
        for k, url in enumerate(a.urls):
            shot = a.out_dir / f"page{k}.png"
            page = show(browser, url, str(shot), a.frame, a.timeout_s, shown=view_shown)
            if shot.exists():
                view = measure(shot, pictures, a.frame, a.out_dir / f"page{k}.view.png")
                if view is not None:
                    page["view"] = view
            pages.append(page)
        browser.close()
    print(json.dumps({"pages": pages}))


if __name__ == "__main__":
    main()
