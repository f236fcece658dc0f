"""Opens esd-replay's catalog (`esd-replay serve --catalog DIR`) in headless Chromium (Debian's,
driven by Playwright): the catalog page itself, and one of the worst-frame links the catalog
hands out. Through the viewer's own handle (web_viewer.py's KEEP_HANDLE_JS and STATE_JS) it
polls the link's page until a recording is active and its `frame` timeline's time cursor is at
--frame (or the timeout), and reads both; on the catalog page it records the gRPC-web requests the page made to the data
server (the server's port) and their statuses.

    python tests/python/catalog_page.py CATALOG_PAGE_URL LINK_URL OUT_DIR --grpc-port P --frame N
        [--chromium /usr/bin/chromium] [--timeout-s 300]

Writes OUT_DIR/catalog.png and OUT_DIR/link.png. Prints JSON: for `catalog` and `link`:
`waited_s`, `note` (what went wrong, if anything), `recording` and `frame_shown` (the active
recording's id and where its time cursor is on `frame`; the catalog page has none),
`server_requests` (path -> HTTP statuses of the page's requests to the data server, but for
TRACE_EXPORT),
`allowed_console_errors`, `unexpected_console_errors`. Exit 0 once both pages were looked at;
the caller asserts.
"""

import argparse
import json
import time
from collections import defaultdict
from urllib.parse import urlsplit

from playwright.sync_api import sync_playwright

from web_viewer import ARGS, KEEP_HANDLE_JS, STATE_JS, Console

# The one request to the data server allowed to fail, and why it is benign: the viewer exports its
# own traces (OpenTelemetry) to the server it is connected to, and `rerun server` does not
# implement that service (404); nothing the catalog shows comes from it.
TRACE_EXPORT = "/opentelemetry.proto.collector.trace.v1.TraceService/Export"


def look(browser, url, out, grpc_port, timeout_s, want_frame):
    start = time.time()
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.add_init_script(KEEP_HANDLE_JS)
    console = Console(page)
    requests = defaultdict(list)

    def on_response(r):
        if urlsplit(r.url).port == grpc_port:
            requests[urlsplit(r.url).path].append(r.status)

    page.on("response", on_response)
    state, note = None, ""
    try:
        page.goto(url, wait_until="load", timeout=int(timeout_s * 1000))
        deadline = start + timeout_s
        while time.time() < deadline:
            state = page.evaluate(STATE_JS, "frame")
            if state and "panicked" in state:
                note = f"the viewer panicked: {state['panicked']}"
                break
            if want_frame is not None and state and state.get("time") == want_frame:
                # kept a few seconds more: a cursor that moves on (playing) is read again below
                page.wait_for_timeout(3_000)
                state = page.evaluate(STATE_JS, "frame")
                break
            if want_frame is None and state is not None and requests:
                # the handle is up and the page has asked the server: let its answers come
                page.wait_for_timeout(5_000)
                break
            page.wait_for_timeout(1_000)
        else:
            note = f"nothing to read within {timeout_s} s: {state}"
        page.screenshot(path=out, timeout=60_000)
    except Exception as e:  # a timeout or a crashed page: reported, the caller asserts
        note = f"{type(e).__name__}: {e}"
    allowed, unexpected = console.sorted()
    trace_404 = f"the server responded with a status of 404 (Not Found) (http://"
    kept = [e for e in unexpected if not (trace_404 in e and e.endswith(f"{TRACE_EXPORT})"))]
    if len(kept) < len(unexpected):
        allowed["trace export (not served by rerun server)"] = len(unexpected) - len(kept)
    unexpected = kept
    requests.pop(TRACE_EXPORT, None)
    result = {
        "waited_s": round(time.time() - start, 1),
        "note": note,
        "recording": (state or {}).get("rec"),
        "frame_shown": (state or {}).get("time"),
        "server_requests": dict(requests),
        "allowed_console_errors": allowed,
        "unexpected_console_errors": unexpected,
    }
    page.close()
    return result


def main():
    p = argparse.ArgumentParser()
    p.add_argument("catalog_url")
    p.add_argument("link_url")
    p.add_argument("out_dir")
    p.add_argument("--grpc-port", type=int, required=True)
    p.add_argument("--frame", type=int, required=True, help="where the link's cursor should be")
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--timeout-s", type=float, default=300.0, help="per page")
    a = p.parse_args()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=a.chromium, args=ARGS, headless=True)
        pages = {
            "catalog": look(browser, a.catalog_url, f"{a.out_dir}/catalog.png", a.grpc_port,
                            a.timeout_s, want_frame=None),
            "link": look(browser, a.link_url, f"{a.out_dir}/link.png", a.grpc_port,
                         a.timeout_s, want_frame=a.frame),
        }
        browser.close()
    print(json.dumps(pages))


if __name__ == "__main__":
    main()
