"""Opens esd-replay's web viewer in headless Chromium (Debian's, driven by Playwright) on two pages:
a recording as replayed (WITH) and the same replay with `--opacity 0` (WITHOUT: the overlay's
entity, transform and so the view's zoom the same, nothing of it drawn). Each page is paused on
the same frame through the viewer's own handle (the Rerun web viewer's `WebHandle`), its
selection panel hidden (it shows the recording's id and time), and photographed once it has
settled: STABLE_SHOTS screenshots in a row the same, then the time cursor moved to frame 0 and
back and settled again, rounds repeated until two rounds give the same picture (every view drawn
afresh from all the data the viewer holds; all waits are polls, bounded by --timeout-s). The two
screenshots differ only where the overlay is drawn: those pixels are measured. The browser's
console errors are collected and sorted into the known offline ones (OFFLINE_HOSTS) and the rest.

    python tests/python/web_viewer.py WITH_URL WITHOUT_URL OUT_DIR [--frame 19]
        [--chromium /usr/bin/chromium] [--timeout-s 600]

Writes OUT_DIR/with.png, OUT_DIR/without.png, each round's picture (with.round1.png, ...) and
OUT_DIR/diff.png (the endoscope frame greyed, its JET-blended changes as on screen, any other
change magenta). Prints JSON:

* `pages`: for `with` and `without`: `ready` (settled before the timeout; else `note` says what
  happened), `waited_s`, `rounds` (screenshots taken, pixels changed since the round before and
  where), `frame_shown` (where the viewer's time cursor is), `recording` (its id),
  `tissue_fraction` (the synthetic tissue's red pixels: the frame is on screen),
  `distinct_colours`, `console_errors` (every console error and uncaught exception, first line,
  with the URL it names), `allowed_console_errors` (allow-list entry -> count),
  `unexpected_console_errors` (the rest, whole), `failed_requests`;
* `overlay`: inside the endoscope frame (`frame_box`: y0, y1, x0, x1 in WITHOUT), `changed_px`
  (pixels that differ by more than CHANGED in a channel), `jet_px` (those whose change is a JET
  colour blended over the pixel underneath, see `jet_fit`), `jet_share` = jet_px / changed_px,
  `visible_jet_px` (JET blends at an opacity of VISIBLE or more), `opacity_p50_p99` (of the JET
  blends: 0.55 at most with the default --opacity), `levels_p1_p50_p99` (their JET levels 0..255),
  `other_box` (where the changes that are no JET blend are), `changed_outside_px` (the rest of
  the page: the notification bell's colour may differ).

Exit 0 once both pages were looked at (whatever they showed); the caller asserts.
"""

import argparse
import json
import shutil
import time
from collections import Counter
from pathlib import Path
from urllib.parse import urlsplit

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

# The console errors allowed: the hosts on the Internet the viewer's page reaches for on its own,
# unreachable here (each failure is a console error "Failed to load resource:
# net::ERR_NAME_NOT_RESOLVED" naming the URL), and why losing each is benign: nothing the served
# recording needs comes from them. Any failure from this machine's server is not allowed.
OFFLINE_HOSTS = {
    "fonts.googleapis.com": "index.html's <link> to Google Fonts' Inter stylesheet: the viewer "
    "draws its UI with the fonts built into its Wasm",
    "tel.rerun.io": "the viewer's anonymous usage analytics (POST /api/pog): nothing comes back",
    "app.rerun.io": "the welcome screen's example recordings "
    "(/version/0.36.3/examples_manifest.json): the welcome screen is not shown with a recording",
}
# The viewer's Wasm logs each rejected fetch() once more, as the JavaScript error object without
# its URL ("TypeError: Failed to fetch" and a wasm stack): allowed as many times as fetch()es to
# the offline hosts failed.
FETCH_REJECTED = "TypeError: Failed to fetch"
FETCH_REJECTED_NAME = "TypeError: Failed to fetch (the Wasm's log of a fetch to an offline host)"

# The viewer's handle (`wasm_bindgen.WebHandle`, the object the Rerun web viewer's JavaScript API
# wraps), kept as `window.__esdHandle` when the page starts it: the page's own `window._handle` is
# the value `start()` resolves to, undefined in 0.36.3. Patched when the Wasm is instantiated: by
# then re_viewer.js has defined the class, and the page creates the handle only afterwards.
KEEP_HANDLE_JS = """(() => {
    const keep = () => {
        const cls = typeof wasm_bindgen !== "undefined" ? wasm_bindgen.WebHandle : undefined;
        if (!cls || cls.prototype.__esdKept) return;
        const start = cls.prototype.start;
        cls.prototype.start = function (canvas) {
            window.__esdHandle = this;
            return start.call(this, canvas);
        };
        cls.prototype.__esdKept = true;
    };
    for (const name of ["instantiate", "instantiateStreaming"]) {
        const original = WebAssembly[name];
        WebAssembly[name] = function (...args) {
            keep();
            return original.apply(this, args);
        };
    }
})();"""
# Through the handle: the active recording, its frame range, where its time cursor is.
STATE_JS = """(timeline) => {
    const h = window.__esdHandle;
    if (!h) return null;
    if (h.has_panicked()) return {panicked: h.panic_message()};
    const rec = h.get_active_recording_id();
    if (!rec) return {rec: null};
    return {rec, range: h.get_timeline_time_range(rec, timeline) ?? null,
            time: h.get_time_for_timeline(rec, timeline) ?? null,
            playing: h.get_playing(rec) ?? null};
}"""
PAUSE_AT_JS = """([rec, timeline, frame]) => {
    const h = window.__esdHandle;
    h.override_panel_state("selection", "hidden");
    h.set_active_timeline(rec, timeline);
    h.set_playing(rec, false);
    h.set_time_for_timeline(rec, timeline, frame);
}"""


# Screenshots in a row that must be the same for a page to have settled.
STABLE_SHOTS = 3
# A pixel changed: more than this in a channel (0..255).
CHANGED = 8
# A change is a JET blend when the closest blend lands within this (sRGB levels, Euclidean).
TOLERANCE = 8.0
# A JET blend is plainly visible from this opacity on (confidence 0.28 at --opacity 0.55).
VISIBLE = 0.25


def rgb_of(path):
    return np.asarray(Image.open(path).convert("RGB")).astype(np.int32)


def tissue_mask(rgb):
    """The synthetic tissue: red well above green and blue."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r >= 120) & (r >= g + 40) & (r >= b + 30)


def longest_run(flags, gap=3):
    """The longest run of True in `flags` (gaps of up to `gap` bridged), as (first, last)."""
    best, start, last = None, None, None
    for i in np.nonzero(flags)[0]:
        if start is None or i - last > gap + 1:
            start = i
        last = i
        if best is None or last - start > best[1] - best[0]:
            best = (start, last)
    return best


def frame_box(rgb):
    """Where the endoscope frame is drawn: the longest runs of rows and of columns with at least
    200 pixels unlike the viewer's UI (coloured or near black; the UI is light grey with thin
    text and the plots' curves are thin), as (y0, y1, x0, x1) inclusive, or None."""
    image_like = (rgb.max(axis=2) - rgb.min(axis=2) >= 12) | (rgb.max(axis=2) < 60)
    rows = longest_run(image_like.sum(axis=1) >= 200)
    cols = longest_run(image_like.sum(axis=0) >= 200)
    if rows is None or cols is None:
        return None
    return int(rows[0]), int(rows[1]), int(cols[0]), int(cols[1])


def page_stats(rgb):
    return {
        "tissue_fraction": float(tissue_mask(rgb).mean()),
        "distinct_colours": int(len(np.unique(rgb.reshape(-1, 3) // 8, axis=0))),
    }


class Console:
    """A page's console errors, uncaught exceptions and failed requests."""

    def __init__(self, page):
        self.errors = []
        self.failed = []
        page.on("console", self.on_console)
        page.on("pageerror", lambda e: self.errors.append({"text": f"uncaught: {e}", "url": ""}))
        page.on("requestfailed", self.on_failed)

    def on_console(self, m):
        if m.type == "error":
            self.errors.append({"text": m.text, "url": (m.location or {}).get("url", "")})

    def on_failed(self, r):
        self.failed.append({"url": r.url, "type": r.resource_type, "failure": r.failure})

    def sorted(self):
        """(allowed: name -> count, unexpected: texts)."""
        allowed = Counter()
        unexpected = []
        offline_fetches = sum(
            urlsplit(f["url"]).hostname in OFFLINE_HOSTS and f["type"] == "fetch"
            for f in self.failed
        )
        for e in self.errors:
            host = urlsplit(e["url"]).hostname
            first = e["text"].split("\n", 1)[0]
            if first.startswith("Failed to load resource: net::ERR_") and host in OFFLINE_HOSTS:
                allowed[host] += 1
            elif first == FETCH_REJECTED and offline_fetches > 0:
                offline_fetches -= 1
                allowed[FETCH_REJECTED_NAME] += 1
            else:
                unexpected.append(f"{e['text']} ({e['url']})" if e["url"] else e["text"])
        return dict(allowed), unexpected


def tissue_shown(rgb):
    """Whether the frame's image is on screen: the synthetic tissue on 1% of the page or more."""
    return tissue_mask(rgb).mean() >= 0.01


def settle(page, out, deadline, shots, shown, unlike=None):
    """Screenshots (a second apart) until the page differs from `unlike` (when given: the viewer
    has drawn what it was told to show since), then until STABLE_SHOTS in a row are the same with
    the frame's image on screen (`shown` of the screenshot's pixels) or `deadline`: the viewer has
    drawn everything it holds for where its time cursor is. Each screenshot is appended to
    `shots` ([seconds, changed, image shown]).
    Returns the last screenshot's pixels, or None at the deadline."""
    previous, same = None, 0
    t0 = time.time()
    while time.time() < deadline:
        page.wait_for_timeout(1_000)
        page.screenshot(path=out, timeout=max(1_000, int((deadline - time.time()) * 1000)))
        rgb = rgb_of(out)
        on_screen = shown(rgb)
        changed = previous is None or not np.array_equal(previous, rgb)
        shots.append([round(time.time() - t0, 1), bool(changed), bool(on_screen)])
        previous = rgb
        if unlike is not None:
            if not (np.abs(rgb - unlike).max(axis=2) > CHANGED).any():
                continue  # not drawn anew yet
            unlike = None
        same = 0 if changed or not on_screen else same + 1
        if same >= STABLE_SHOTS - 1:
            return rgb
    return None


def show(browser, url, out, frame, timeout_s, shown=tissue_shown):
    """Opens `url`, waits until the recording's frame timeline reaches `frame`, pauses the viewer
    there and lets it settle (`shown`: whether a screenshot's pixels show the frame's image);
    then moves the time cursor to frame 0 and back and lets it settle again (every view queried
    afresh, with all the data the viewer holds by then), until two such rounds give the same
    picture (or the timeout). The last screenshot is `out`."""
    start = time.time()
    deadline = start + timeout_s
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.add_init_script(KEEP_HANDLE_JS)
    console = Console(page)
    state = None
    ready = False
    note = ""
    rounds = []
    try:
        page.goto(url, wait_until="load", timeout=int(timeout_s * 1000))
        # the Wasm compiles and the data streams in (software rendering, shared cores): poll
        while time.time() < deadline:
            state = page.evaluate(STATE_JS, "frame")
            if state and "panicked" in state:
                note = f"the viewer panicked: {state['panicked']}"
                break
            if state and state.get("range") and state["range"]["max"] >= frame:
                break
            page.wait_for_timeout(1_000)
        else:
            note = f"the recording's frame timeline never reached frame {frame}: {state}"
        previous = None
        while not note and time.time() < deadline:
            shots = []
            if previous is None:
                page.evaluate(PAUSE_AT_JS, [state["rec"], "frame", frame])
                rgb = settle(page, out, deadline, shots, shown)
            else:
                # away and back, each waited for until drawn: the views drawn afresh at `frame`
                page.evaluate(PAUSE_AT_JS, [state["rec"], "frame", 0])
                away = settle(page, out, deadline, shots, shown, unlike=previous)
                page.evaluate(PAUSE_AT_JS, [state["rec"], "frame", frame])
                rgb = (
                    None
                    if away is None
                    else settle(page, out, deadline, shots, shown, unlike=away)
                )
            if rgb is None:
                note = f"the frame's image did not show, or kept changing, within {timeout_s} s"
                break
            differs = None if previous is None else int(
                (np.abs(rgb - previous).max(axis=2) > CHANGED).sum()
            )
            rounds.append({"screenshots": len(shots), "px_changed_since_last_round": differs})
            if differs:
                ys, xs = np.nonzero(np.abs(rgb - previous).max(axis=2) > CHANGED)
                rounds[-1]["changed_box"] = [
                    int(ys.min()), int(ys.max()), int(xs.min()), int(xs.max())
                ]
            # each round's picture kept beside `out` (NAME.round1.png, ...): what changed between
            shutil.copy(out, f"{out[:-4]}.round{len(rounds)}.png")
            if differs == 0:
                ready = True
                break
            previous = rgb
        if not ready and not note:
            note = f"two rounds never gave the same picture within {timeout_s} s: {rounds}"
        state = page.evaluate(STATE_JS, "frame")
    except Exception as e:  # a timeout or a crashed page: reported, the caller asserts
        note = f"{type(e).__name__}: {e}"
        try:
            page.screenshot(path=out, timeout=30_000)
        except Exception:
            pass
    allowed, unexpected = console.sorted()
    result = {
        "ready": ready,
        "note": note,
        "waited_s": round(time.time() - start, 1),
        "rounds": rounds,
        "frame_shown": (state or {}).get("time"),
        "recording": (state or {}).get("rec"),
        "console_errors": [e["text"].split("\n", 1)[0] + f" ({e['url']})" for e in console.errors],
        "allowed_console_errors": allowed,
        "unexpected_console_errors": unexpected,
        "failed_requests": [f"{f['url']} {f['failure']}" for f in console.failed],
    }
    if Path(out).exists():
        result.update(page_stats(rgb_of(out)))
    page.close()
    return result


def jet_palette():
    """JET of every level 0..255 (esd-core's colormap::jet), float RGB 0..255."""
    v = np.arange(256) / 255.0
    def c(x):
        return np.clip(1.5 - np.abs(x), 0.0, 1.0) * 255.0

    return np.stack([c(4 * v - 3), c(4 * v - 2), c(4 * v - 1)], axis=1)


def linear(srgb):
    """sRGB 0..255 to linear light 0..1 (the viewer blends in linear light)."""
    c = np.asarray(srgb, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def srgb(light):
    """Linear light 0..1 to sRGB 0..255."""
    c = np.clip(light, 0.0, 1.0)
    return 255.0 * np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def jet_fit(with_px, without_px):
    """Each changed pixel (n x 3, sRGB) as a JET level blended over the pixel underneath, in
    linear light: WITH = WITHOUT + a (JET(level) - WITHOUT), for each level the opacity a by least
    squares (clipped to 0..1), the level whose blend lands closest. Returns (residual in sRGB
    levels, a, level), each n long."""
    jet = linear(jet_palette())  # 256 x 3
    residual = np.zeros(len(with_px))
    alpha = np.zeros(len(with_px))
    level = np.zeros(len(with_px), int)
    for i in range(0, len(with_px), 2048):
        w, wo = with_px[i : i + 2048], linear(without_px[i : i + 2048])
        delta = linear(w) - wo  # n x 3
        toward = jet[None, :, :] - wo[:, None, :]  # n x 256 x 3
        norm = np.maximum((toward**2).sum(axis=2), 1e-12)
        a = np.clip((toward * delta[:, None, :]).sum(axis=2) / norm, 0.0, 1.0)
        blended = srgb(wo[:, None, :] + a[..., None] * toward)
        r = np.sqrt(((blended - w[:, None, :]) ** 2).sum(axis=2))
        best = r.argmin(axis=1)
        rows = np.arange(len(best))
        residual[i : i + 2048] = r[rows, best]
        alpha[i : i + 2048] = a[rows, best]
        level[i : i + 2048] = best
    return residual, alpha, level


def percentiles(values, q):
    return [round(float(x), 3) for x in np.percentile(values, q)] if len(values) else None


def compare(with_png, without_png, diff_png):
    w, wo = rgb_of(with_png), rgb_of(without_png)
    if w.shape != wo.shape:
        return {"error": f"screenshots of different sizes {w.shape} {wo.shape}"}
    box = frame_box(wo)
    if box is None:
        return {"error": "no endoscope frame in the screenshot without the overlay"}
    y0, y1, x0, x1 = box
    changed = np.abs(w - wo).max(axis=2) > CHANGED
    outside = int(changed.sum())
    changed[:y0] = changed[y1 + 1 :] = False
    changed[:, :x0] = changed[:, x1 + 1 :] = False
    outside -= int(changed.sum())
    ys, xs = np.nonzero(changed)
    residual, alpha, level = jet_fit(w[ys, xs], wo[ys, xs])
    jet = (residual <= TOLERANCE) & (alpha > 0.0)
    visible = jet & (alpha >= VISIBLE)
    # the picture of it: the frame greyed and darkened, the JET blends as on screen, the rest
    # magenta
    picture = wo.mean(axis=2, keepdims=True).repeat(3, axis=2) * 0.4
    picture[ys[jet], xs[jet]] = w[ys[jet], xs[jet]]
    picture[ys[~jet], xs[~jet]] = [255, 0, 255]
    Image.fromarray(picture[y0 : y1 + 1, x0 : x1 + 1].astype(np.uint8)).save(diff_png)
    n = int(len(ys))
    return {
        "frame_box": list(box),
        "changed_px": n,
        "jet_px": int(jet.sum()),
        "jet_share": float(jet.sum()) / n if n else 0.0,
        "visible_jet_px": int(visible.sum()),
        "opacity_p50_p99": percentiles(alpha[jet], [50, 99]),
        "levels_p1_p50_p99": percentiles(level[visible], [1, 50, 99]),
        "other_box": (
            [int(ys[~jet].min()), int(ys[~jet].max()), int(xs[~jet].min()), int(xs[~jet].max())]
            if (~jet).any()
            else None
        ),
        "changed_outside_px": outside,
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("with_url")
    p.add_argument("without_url")
    p.add_argument("out_dir", type=Path)
    p.add_argument("--frame", type=int, default=19)
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--timeout-s", type=float, default=600.0, help="per page")
    a = p.parse_args()
    a.out_dir.mkdir(parents=True, exist_ok=True)
    shots = {"with": a.out_dir / "with.png", "without": a.out_dir / "without.png"}
    pages = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=a.chromium, args=ARGS, headless=True)
        for name, url in [("with", a.with_url), ("without", a.without_url)]:
            pages[name] = show(browser, url, str(shots[name]), a.frame, a.timeout_s)
        browser.close()
    overlay = None
    if all(s.exists() for s in shots.values()):
        overlay = compare(shots["with"], shots["without"], a.out_dir / "diff.png")
    print(json.dumps({"pages": pages, "overlay": overlay}))


if __name__ == "__main__":
    main()
