#!/usr/bin/env bash
# Render a screenshot of the real Rerun Viewer showing an .rrd, headless, in software (docs/design.md#seeing-the-output).
#
#   tools/screenshot.sh [OPTIONS] OUT.rrd SHOT.png [WIDTHxHEIGHT]      (size default 1600x1000)
#
# The PNG is written at 2x: 3200x2000 pixels for the default 1600x1000 (logical points).
# Needs rerun-sdk (the repo's .venv) and a Vulkan driver; lavapipe draws in software:
#   apt-get install -y mesa-vulkan-drivers            (and xvfb xauth for --xvfb)
#
# Default: starts `rerun --headless` (no X server needed) on the recording and drives it with
# `rerun viewer-mcp` (the viewer's own control protocol, JSON-RPC over stdio): waits until the
# recording has finished loading (its timelines unchanged for --settle seconds), pauses it with the
# time cursor at --frame (default: the last frame), zooms to 2x and saves the picture. About 10 s
# for a small recording, 20 s for 270 MB, on 2 busy cores. The top bar shows the viewer's
# "Software rasterizer" / "Docker" warning chips.
#
# --quick: the viewer's own `--screenshot-to`, as docs/design.md#seeing-the-output writes it but headless. Styled for
# screenshots (no warning chips), 5-10 s, but the viewer takes the picture 10 UI frames after start-up,
# whatever has loaded by then (even a 6 MB recording shows half-empty views), and it has started
# *playing* the recording, so the time cursor is wherever playback got to.
#
# --xvfb: --quick with the windowed viewer under xvfb-run, exactly the command of docs/design.md#seeing-the-output. Slower
# (20-40 s on 2 busy cores); the X pointer sits at the screen's centre and raises a hover tooltip
# over whatever view is there; the viewer exits non-zero (a panic on quit) after the picture.
#
# Options:
#   --frame N|first|last   time to show on --timeline: a sequence index, or ns on a timestamp timeline
#                          (default: last)
#   --timeline NAME        timeline for --frame (default: frame)
#   --settle SECONDS       how long the loaded data must stay unchanged before the picture (default 2)
#   --timeout SECONDS      give up on a step (`rerun rrd verify`, the viewer) after this long
#                          (default 120)
#   --quick, --xvfb        see above
#   -h, --help
#
# Environment: RERUN=path/to/rerun (default: the repo's .venv/bin/rerun, else rerun on PATH);
# SCREENSHOT_GPU=1 lets Vulkan pick any driver (default: only the lavapipe software driver, so
# pictures come out the same everywhere).
#
# Succeeds iff SHOT.png was written and is non-empty and the viewer reported no load error;
# otherwise says why, with the tail of the viewer's output (kept in full next to SHOT, as .log).
set -euo pipefail

die() { echo "screenshot.sh: $*" >&2; exit 1; }
usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; }

frame="last" timeline="frame" settle=2 timeout_s=120 mode=drive
while [[ $# -gt 0 ]]; do
    case "$1" in
        --frame) [[ $# -ge 2 ]] || die "--frame needs a value"; frame="$2"; shift 2 ;;
        --timeline) [[ $# -ge 2 ]] || die "--timeline needs a value"; timeline="$2"; shift 2 ;;
        --settle) [[ $# -ge 2 ]] || die "--settle needs a value"; settle="$2"; shift 2 ;;
        --timeout) [[ $# -ge 2 ]] || die "--timeout needs a value"; timeout_s="$2"; shift 2 ;;
        --quick) mode=quick; shift ;;
        --xvfb) mode=xvfb; shift ;;
        -h|--help) usage; exit 0 ;;
        --) shift; break ;;
        -*) die "unknown option $1 (see --help)" ;;
        *) break ;;
    esac
done
[[ $# -ge 2 && $# -le 3 ]] || { usage >&2; exit 2; }
rrd="$1" shot="$2" size="${3:-1600x1000}"

[[ "$size" =~ ^([0-9]+)x([0-9]+)$ ]] || die "size must be WIDTHxHEIGHT, got '$size'"
width="${BASH_REMATCH[1]}" height="${BASH_REMATCH[2]}"
(( width >= 200 && height >= 200 && width <= 4000 && height <= 4000 )) \
    || die "size $size out of range (200..4000 on each side)"
[[ "$timeout_s" =~ ^[0-9]+$ && "$timeout_s" -gt 0 ]] || die "--timeout must be a positive integer"
[[ "$frame" =~ ^(first|last|-?[0-9]+)$ ]] || die "--frame must be an integer, first or last"
[[ "$settle" =~ ^[0-9]+(\.[0-9]+)?$ ]] || die "--settle must be a number of seconds"
[[ -f "$rrd" && -r "$rrd" ]] || die "no readable recording at '$rrd'"
[[ -s "$rrd" ]] || die "'$rrd' is empty"
shot_dir="$(dirname -- "$shot")"
[[ -d "$shot_dir" && -w "$shot_dir" ]] || die "cannot write into '$shot_dir'"
[[ "$shot" == *.png || "$shot" == *.PNG ]] || die "SHOT must end in .png (the viewer picks the format from the name)"
rrd_abs="$(cd -- "$(dirname -- "$rrd")" && pwd)/$(basename -- "$rrd")"

# --- the viewer -------------------------------------------------------------------------------
repo="$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)"
rerun="${RERUN:-}"
if [[ -z "$rerun" ]]; then
    if [[ -x "$repo/.venv/bin/rerun" ]]; then rerun="$repo/.venv/bin/rerun"
    elif command -v rerun >/dev/null 2>&1; then rerun="$(command -v rerun)"
    else die "no rerun viewer: pip install \"rerun-sdk==0.36.3\" into $repo/.venv (or put rerun on PATH, or set RERUN=)"
    fi
fi
[[ -x "$rerun" ]] || die "RERUN=$rerun is not executable"
command -v timeout >/dev/null 2>&1 || die "needs coreutils timeout"

# Vulkan: lavapipe (software) unless told otherwise; with no Vulkan driver at all the viewer panics
# ("Failed to get render context" / "No graphics adapter was found").
if [[ "${SCREENSHOT_GPU:-0}" != 1 ]]; then
    lvp=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
    [[ -f "$lvp" ]] || lvp="$(ls /usr/share/vulkan/icd.d/lvp_icd.*.json 2>/dev/null | head -n1 || true)"
    [[ -n "$lvp" && -f "$lvp" ]] \
        || die "no lavapipe Vulkan driver: apt-get install -y mesa-vulkan-drivers (or SCREENSHOT_GPU=1 to use another driver)"
    export VK_ICD_FILENAMES="$lvp" VK_DRIVER_FILES="$lvp"
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# Error level only: the viewer turns its info/warn log lines into toasts drawn over the picture.
export RUST_LOG=error
work="$(mktemp -d "${TMPDIR:-/tmp}/esd-shot.XXXXXX")"
mkdir -m 700 "$work/xdg" "$work/data"
export XDG_RUNTIME_DIR="$work/xdg"   # else winit/wgpu complain on every start
# A fresh viewer state: the windowed viewer saves its state, with the last layout of each
# application id, in ~/.local/share/rerun (about every 30 s, --persist-state or not), and a saved
# layout wins over the blueprint in the recording. (~/.config/rerun, the analytics opt-in, stays.)
export XDG_DATA_HOME="$work/data"
trap 'rm -rf -- "$work"' EXIT
log="$work/viewer.log"
: >"$log"
tmp_png="$work/shot.png"

keep_log() { sed 's/\x1b\[[0-9;]*m//g' "$log" >"${shot%.*}.log" 2>/dev/null || true; }
fail() {
    echo "screenshot.sh: $*" >&2
    if [[ -s "$log" ]]; then
        keep_log
        echo "--- viewer output, last 30 lines (all of it in ${shot%.*}.log) ---" >&2
        # no colours, no panic backtrace frames
        sed 's/\x1b\[[0-9;]*m//g' "$log" | grep -v '^ *[0-9]*: ' | tail -n 30 >&2 || true
    fi
    exit 1
}

# The viewer draws a picture even when the recording failed to load (an empty viewer), so a PNG
# alone proves nothing: look for the loader's errors too.
load_errors='Failed to open data source|Data source failed|Failed to import data|No graphics adapter|Failed to get render context'
load_error() { sed 's/\x1b\[[0-9;]*m//g' "$log" | grep -m1 -E "$load_errors" || true; }

start=$SECONDS
rm -f -- "$shot"

# A recording the viewer can only partly read (e.g. a writer killed before the footer) still renders:
# say so, but go on.
if [[ "$rrd" == *.rrd ]]; then
    vrc=0
    timeout "$timeout_s" "$rerun" rrd verify "$rrd_abs" >"$work/verify.log" 2>&1 || vrc=$?
    if (( vrc == 124 || vrc == 137 )); then
        die "\`rerun rrd verify\` did not finish within ${timeout_s}s (--timeout)"
    elif (( vrc != 0 )); then
        echo "screenshot.sh: warning: \`rerun rrd verify\` fails on $rrd; the picture may miss data:" >&2
        sed 's/\x1b\[[0-9;]*m//g' "$work/verify.log" | tail -n 3 | cut -c1-300 | sed 's/^/  /' >&2
    fi
fi

if [[ "$mode" != drive ]]; then
    args=(--bind 127.0.0.1 --port auto --window-size "${width}x${height}" --hide-welcome-screen
          --screenshot-to "$tmp_png" "$rrd_abs")
    rc=0
    if [[ "$mode" == xvfb ]]; then
        command -v xvfb-run >/dev/null 2>&1 || die "no xvfb-run: apt-get install -y xvfb xauth"
        # GNU timeout signals its whole process group: xvfb-run, Xvfb, the rerun shim and the viewer.
        timeout -k 10 "$timeout_s" xvfb-run -a -s "-screen 0 ${width}x${height}x24" \
            "$rerun" "${args[@]}" >"$log" 2>&1 </dev/null || rc=$?
    else
        timeout -k 10 "$timeout_s" "$rerun" --headless "${args[@]}" >"$log" 2>&1 </dev/null || rc=$?
    fi
    # (--xvfb: after saving, the windowed viewer panics on quit, "Failed to take store hub", rc 102.)
    (( rc == 124 || rc == 137 )) && fail "the viewer did not write a screenshot within ${timeout_s}s (--timeout)"
    err="$(load_error)"
    [[ -z "$err" ]] || fail "the viewer could not load $rrd: $err"
    [[ -s "$tmp_png" ]] || fail "the viewer exited ($rc) without writing a screenshot"
else
    py=""
    for c in "$(dirname -- "$rerun")/python3" "$repo/.venv/bin/python3" python3; do
        if command -v "$c" >/dev/null 2>&1; then py="$c"; break; fi
    done
    [[ -n "$py" ]] || die "needs python3 (to drive \`rerun viewer-mcp\`)"
    rc=0
    LOAD_ERRORS="$load_errors" timeout -k 10 "$timeout_s" "$py" - "$rerun" "$rrd_abs" "$tmp_png" \
        "$width" "$height" "$timeline" "$frame" "$settle" "$log" <<'PY' || rc=$?
# Drives a headless viewer through `rerun viewer-mcp` (MCP: JSON-RPC over stdio). Standard library only.
import json, os, re, signal, socket, subprocess, sys, time

rerun, rrd, png, width, height, timeline, frame, settle, log_path = sys.argv[1:]
width, height, settle = int(width), int(height), float(settle)
log = open(log_path, "ab", buffering=0)
procs = []

def cleanup():
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except OSError:
            pass
    for p in procs:
        try:
            p.wait(timeout=3)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except OSError:
                pass

def on_term(*_):
    cleanup()
    sys.exit(124)

signal.signal(signal.SIGTERM, on_term)

def die(msg):
    print(f"screenshot.sh: {msg}", file=sys.stderr)
    cleanup()
    sys.exit(1)

load_errors = re.compile(f".*({os.environ['LOAD_ERRORS']}|panicked).*")

def load_error():
    try:
        text = re.sub(r"\x1b\[[0-9;]*m", "", open(log_path, errors="replace").read())
    except OSError:
        return None
    m = load_errors.search(text)
    return m.group(0) if m else None

s = socket.socket()
s.bind(("127.0.0.1", 0))
port = s.getsockname()[1]
s.close()

# Each in its own session, so that cleanup takes down the python shim `rerun` and the binary it runs.
viewer = subprocess.Popen(
    [rerun, "--headless", "--bind", "127.0.0.1", "--port", str(port),
     "--window-size", f"{width}x{height}", "--hide-welcome-screen", rrd],
    stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True)
procs.append(viewer)
mcp = subprocess.Popen([rerun, "viewer-mcp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log,
                       start_new_session=True)
procs.append(mcp)
next_id = 0

def send(msg):
    mcp.stdin.write((json.dumps(msg) + "\n").encode())
    mcp.stdin.flush()

def rpc(method, params):
    global next_id
    next_id += 1
    send({"jsonrpc": "2.0", "id": next_id, "method": method, "params": params})
    while True:
        line = mcp.stdout.readline()
        if not line:
            die("`rerun viewer-mcp` exited")
        msg = json.loads(line)
        if msg.get("id") == next_id:
            if "error" in msg:
                raise RuntimeError(f"{method}: {msg['error']}")
            return msg["result"]

def tool(name, **args):
    res = rpc("tools/call", {"name": name, "arguments": args})
    texts = [c.get("text", "") for c in res.get("content", []) if c.get("type") == "text"]
    if res.get("isError"):
        raise RuntimeError(f"{name}: {' '.join(texts)}")
    return json.loads(texts[0]) if texts and texts[0].lstrip().startswith("{") else texts

def right_edge():
    # The top bar's buttons (panel toggles at its right end), in logical points; tab buttons
    # further down may overflow their view and are clipped, so they do not count.
    nodes = tool("query_tree", role="Button", limit=500).get("nodes", [])
    return max((n["bounds"]["x"] + n["bounds"]["w"] for n in nodes
                if n.get("bounds") and n["bounds"]["y"] < 30), default=None)

try:
    rpc("initialize", {"protocolVersion": "2024-11-05", "capabilities": {},
                       "clientInfo": {"name": "esd-replay tools/screenshot.sh", "version": "1"}})
    send({"jsonrpc": "2.0", "method": "notifications/initialized"})

    # The viewer takes a moment to start its gRPC server.
    while True:
        if viewer.poll() is not None:
            die(f"the viewer exited ({viewer.returncode}) before it could be driven")
        try:
            tool("connect", endpoint=f"http://127.0.0.1:{port}")
            break
        except RuntimeError:
            time.sleep(0.3)

    # Loaded once the recording's timelines (their ranges) stop changing for `settle` seconds.
    last, since = None, time.monotonic()
    while True:
        if viewer.poll() is not None:
            die(f"the viewer exited ({viewer.returncode}) while loading")
        err = load_error()
        if err:
            die(f"the viewer could not load {rrd}: {err}")
        state = tool("viewer_state")
        recs = state.get("recordings") or []
        key = json.dumps([r.get("timelines") for r in recs], sort_keys=True)
        now = time.monotonic()
        if key != last:
            last, since = key, now
        elif recs and now - since >= settle:
            break
        time.sleep(0.25)

    active = state.get("active_store_id")
    rec = next((r for r in recs if r.get("store_id") == active), recs[0])
    tls = {t["timeline"]: t for t in rec.get("timelines", [])}
    if timeline not in tls:
        die(f"the recording has no timeline {timeline!r}; it has {', '.join(sorted(tls)) or 'none'}")
    tl = tls[timeline]
    t = tl["max"] if frame == "last" else tl["min"] if frame == "first" else int(frame)
    if not tl["min"] <= t <= tl["max"]:
        print(f"screenshot.sh: note: {timeline}={t} is outside the recording's {tl['min']}..{tl['max']}",
              file=sys.stderr)
    tool("set_time", time=t, timeline=timeline, store_id=rec["store_id"], play=False)  # also pauses

    # 2x, as `--screenshot-to` does it: twice the logical size, UI zoom 2.0 (egui's zoom-in steps 0.1).
    scale = 2.0
    tool("resize", width=2 * width, height=2 * height)
    for _ in range(10):
        tool("press_key", key="Equals", modifiers={"command": True})
    tool("wait_for", min_steps=5, timeout_secs=10)
    edge = right_edge()
    if edge is None or edge > width * 1.05:
        print(f"screenshot.sh: note: the 2x zoom did not take (widgets reach x={edge} of {width}); "
              "writing the picture at 1x", file=sys.stderr)
        for _ in range(10):
            tool("press_key", key="Minus", modifiers={"command": True})
        tool("resize", width=width, height=height)
        scale = 1.0

    # Let the views catch up (images decode asynchronously), then once more.
    tool("wait_for", min_steps=10, timeout_secs=10)
    time.sleep(1.0)
    tool("wait_for", min_steps=5, timeout_secs=10)
    tool("screenshot", pixels_per_point=scale, save_path=png)
    print(f"screenshot.sh: {timeline}={t}, {timeline} range {tl['min']}..{tl['max']}", file=sys.stderr)
except RuntimeError as e:
    die(str(e))
finally:
    cleanup()
PY
    (( rc == 124 || rc == 137 )) && fail "no screenshot within ${timeout_s}s (--timeout)"
    (( rc == 0 )) || fail "could not take the screenshot"
    [[ -s "$tmp_png" ]] || fail "the viewer did not write a screenshot"
fi

# (Under --xvfb the viewer's 2x resize for the picture always trips one harmless
# "Surface::configure ... (20000, 20000)" validation error; only the others matter.)
bad_gpu="$(sed 's/\x1b\[[0-9;]*m//g' "$log" | grep -A3 'Wgpu validation error' | grep -E '^ +In ' \
    | grep -vc 'Surface::configure' || true)"
if (( ${bad_gpu:-0} > 0 )); then
    keep_log
    echo "screenshot.sh: warning: the renderer reported wgpu validation errors; views may be missing (see ${shot%.*}.log)" >&2
fi
mv -f -- "$tmp_png" "$shot"
dims=""
if command -v file >/dev/null 2>&1; then
    dims="$(file -b -- "$shot" | grep -oE '[0-9]+ x [0-9]+' | head -n1 || true)"
fi
echo "screenshot.sh: wrote $shot${dims:+ ($dims)} in $((SECONDS - start)) s"
