"""The equivalent Python pipeline of `esd-replay replay`, for the speed comparison of docs/design.md#performance-rules.

    python benches/python_baseline.py REC.mcap --models models -o OUT.rrd [--frames N] [--threads T]
                                      [--report OUT.json]

A benchmark, not a test. Per frame it does the work of the Rust replay with the usual Python tools:
read the MCAP with `mcap` + `mcap-protobuf-support` (JSON channels with `json`), decode the JPEG with
PIL, build the trajectory input (the frames nearest t-2 s, t-1 s among those at or before t, and t,
oldest first; resized once per frame with PIL BILINEAR and cached, as the Rust context cache does),
the confidence input, run both ONNX models with onnxruntime (CPU, `--threads` intra-op threads),
render the ground-truth confidence map of annotated frames at the confidence model's resolution
with the angular-difference algorithm (docs/design.md#ground-truth, vectorised in numpy over pixels x segments),
compute the metrics of docs/design.md#metrics, and log the layout of docs/design.md#rerun-layout to Rerun with rerun-sdk into OUT.rrd.

Single process, single thread outside onnxruntime. Prints one line of JSON at the end:
{"frames", "elapsed_s", "frames_per_s", "stages_s": {read, decode, preprocess, infer, gt, log}}.
`--report` also writes the per-frame metrics in the shape of esd-replay's `--report` (so
tests/python/check_rrd.py can check this file too).
"""

import argparse
import io
import json
import math
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import onnxruntime as ort
import rerun as rr
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

IMAGE_TOPICS = ("/endoscope/image/compressed",)
JOINTS = {"/robot/left/joint_states": "left", "/robot/right/joint_states": "right"}
TIPS = {"/robot/left/tip": "left", "/robot/right/tip": "right"}
CAMERA = "/endoscope/camera_info"
ANNOTATION = "/annotations/dissection"
KAPPA = 2.0
ON_TRAJECTORY_PX = 1e-9
IOU_THRESHOLD = 0.5
TIP_MIN_CONFIDENCE = 0.2


class Stages:
    NAMES = ("read", "decode", "preprocess", "infer", "gt", "log")

    def __init__(self):
        self.s = dict.fromkeys(self.NAMES, 0.0)


# ---------------------------------------------------------------------------------------------
# Reading: log-time order, one protobuf decoder per schema, JSON by hand; each image with the
# latest kinematics / camera at or before it (messages at the image's own time included).
# ---------------------------------------------------------------------------------------------

def frames_of(path, stages, limit=None):
    factory = DecoderFactory()
    decoders = {}
    latest_joints = {"left": None, "right": None}
    latest_tips = {"left": None, "right": None}
    camera = None
    annotations = {}
    pending = None
    delivered = 0
    topics = list(IMAGE_TOPICS) + list(JOINTS) + list(TIPS) + [CAMERA, ANNOTATION]

    def decode(schema, channel, message):
        if channel.message_encoding == "json":
            return json.loads(message.data)
        dec = decoders.get(schema.id)
        if dec is None:
            dec = decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
        return dec(message.data)

    def release(frame):
        frame["annotation"] = annotations.pop(frame["log_time_ns"], None)
        return frame

    with open(path, "rb") as f:
        it = make_reader(f).iter_messages(topics=topics, log_time_order=True)
        while True:
            t0 = time.perf_counter()
            item = next(it, None)
            if item is None:
                stages.s["read"] += time.perf_counter() - t0
                break
            schema, channel, message = item
            topic, t = channel.topic, message.log_time
            m = decode(schema, channel, message)
            same = pending is not None and pending["log_time_ns"] == t
            if topic in JOINTS:
                side = JOINTS[topic]
                latest_joints[side] = (list(m["name"]), list(m["position"]))
                if same:
                    pending["joints"][side] = latest_joints[side]
            elif topic in TIPS:
                side = TIPS[topic]
                p = m.pose.position
                latest_tips[side] = (p.x, p.y, p.z)
                if same:
                    pending["tips"][side] = latest_tips[side]
            elif topic == CAMERA:
                camera = tuple(m.K)
                if same:
                    pending["camera"] = camera
            elif topic == ANNOTATION:
                annotations[int(m["image_timestamp_ns"])] = m
            else:  # an image
                data = bytes(m.data)
                fmt = m.format
                previous, pending = pending, {
                    "log_time_ns": t, "data": data, "format": fmt,
                    "joints": dict(latest_joints), "tips": dict(latest_tips), "camera": camera,
                }
                if previous is not None:
                    stages.s["read"] += time.perf_counter() - t0
                    yield release(previous)
                    delivered += 1
                    if limit is not None and delivered >= limit:
                        return
                    continue
            stages.s["read"] += time.perf_counter() - t0
    if pending is not None and (limit is None or delivered < limit):
        yield release(pending)


# ---------------------------------------------------------------------------------------------
# Preprocessing
# ---------------------------------------------------------------------------------------------

class Normalizer:
    def __init__(self, card):
        n = card["normalization"]
        std = np.asarray(n["std"], np.float32)
        self.k = (np.float32(n["scale"]) / std).reshape(3, 1, 1)
        self.o = (np.asarray(n["mean"], np.float32) / std).reshape(3, 1, 1)

    def __call__(self, img):
        """PIL RGB image -> float32 CHW, x*scale/std - mean/std."""
        chw = np.ascontiguousarray(np.asarray(img).transpose(2, 0, 1), dtype=np.float32)
        chw *= self.k
        chw -= self.o
        return chw


# ---------------------------------------------------------------------------------------------
# Ground truth (docs/design.md#ground-truth), the oracle's algorithm vectorised over (pixels x segments)
# ---------------------------------------------------------------------------------------------

def segments(lines, closed):
    ps, qs = [], []
    for line in lines:
        pts = np.asarray(line, np.float64).reshape(-1, 2)
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            continue
        if closed:
            if len(pts) < 3:
                continue
            ps.append(pts)
            qs.append(np.roll(pts, -1, axis=0))
        elif len(pts) == 1:
            ps.append(pts)
            qs.append(pts)
        else:
            ps.append(pts[:-1])
            qs.append(pts[1:])
    if not ps:
        return None
    p, q = np.concatenate(ps), np.concatenate(qs)
    d = q - p
    dd = (d * d).sum(1)
    degenerate = ~(dd > 0) | ~np.isfinite(1.0 / np.where(dd > 0, dd, 1.0))
    d[degenerate] = 0.0
    dd[degenerate] = 0.0
    inv_dd = np.where(degenerate, 0.0, 1.0 / np.where(degenerate, 1.0, dd))
    return {"p": p, "d": d, "dd": dd, "inv_dd": inv_dd,
            "lo": np.minimum(p, q), "hi": np.maximum(p, q)}


def nearest(ax, ay, s):
    """(N,S) squared distances and nearest points of the pixel centres to the segments."""
    wx = ax[:, None] - s["p"][None, :, 0]
    wy = ay[:, None] - s["p"][None, :, 1]
    t = np.clip((wx * s["d"][:, 0] + wy * s["d"][:, 1]) * s["inv_dd"], 0.0, 1.0)
    nx = s["p"][:, 0] + t * s["d"][:, 0]
    ny = s["p"][:, 1] + t * s["d"][:, 1]
    ex, ey = ax[:, None] - nx, ay[:, None] - ny
    return ex * ex + ey * ey, nx, ny


def angle_key(ex, ey, vx, vy):
    c = np.abs(ex * vy - ey * vx)
    d = ex * vx + ey * vy
    s = c + d
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = np.where(s > 0, c / np.where(s > 0, s, 1.0), 0.0)
        neg = 1.0 + (-d) / (c - d)
    return np.where(d >= 0, pos, neg)


def confidence_map(ann, width, height, kappa=KAPPA):
    """float32 [height, width] in [0, 1]."""
    sx = width / max(ann["image_width"], 1)
    sy = height / max(ann["image_height"], 1)
    scale = np.array([sx, sy])
    trajs = [np.asarray(t, np.float64).reshape(-1, 2) * scale for t in ann["trajectories"]]
    polys = [np.asarray(p, np.float64).reshape(-1, 2) * scale for p in ann["safety_margins"]]
    out = np.zeros((height, width), np.float32)
    tr = segments(trajs, closed=False)
    polys = [p for p in polys if len(p) >= 3 and np.all(np.isfinite(p))]
    bd = segments(polys, closed=True)
    if tr is None or bd is None:
        return out

    # 1. the dissection area: even-odd rule per polygon on the pixel-centre rows, union
    xc = np.arange(width) + 0.5
    yc = np.arange(height) + 0.5
    area = np.zeros((height, width), bool)
    for poly in polys:
        vi, vj = poly, np.roll(poly, 1, axis=0)
        crosses = (vi[None, :, 1] > yc[:, None]) != (vj[None, :, 1] > yc[:, None])  # (H,E)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (vj[:, 0] - vi[:, 0]) * (yc[:, None] - vi[:, 1]) / (vj[:, 1] - vi[:, 1]) + vi[:, 0]
        x = np.where(crosses, x, -np.inf)  # no crossing: never to the right
        area |= ((xc[None, :, None] < x[:, None, :]).sum(2) & 1).astype(bool)
    iy, ix = np.nonzero(area)
    if iy.size == 0:
        return out
    ax, ay = ix + 0.5, iy + 0.5

    # 2. the calibration point t: nearest point of any trajectory segment (first on a tie)
    d2, nx, ny = nearest(ax, ay, tr)
    k = np.argmin(d2, axis=1)
    rows = np.arange(ax.size)
    dt2 = d2[rows, k]
    vx, vy = ax - nx[rows, k], ay - ny[rows, k]
    dt = np.sqrt(dt2)

    # 3. distance to the boundary
    bd2, _, _ = nearest(ax, ay, bd)
    d_min = np.sqrt(bd2.min(axis=1))
    r2 = (kappa * d_min) ** 2

    # 4. per boundary segment, the best candidate within the disc (angle key, then distance)
    p, d, dd, inv_dd = bd["p"], bd["d"], bd["dd"], bd["inv_dd"]
    vxs, vys, r2s = vx[:, None], vy[:, None], r2[:, None]
    bx = np.maximum(np.maximum(bd["lo"][:, 0] - ax[:, None], ax[:, None] - bd["hi"][:, 0]), 0.0)
    by = np.maximum(np.maximum(bd["lo"][:, 1] - ay[:, None], ay[:, None] - bd["hi"][:, 1]), 0.0)
    inbox = bx * bx + by * by <= r2s
    wx, wy = p[:, 0] - ax[:, None], p[:, 1] - ay[:, None]
    den = vxs * d[:, 1] - vys * d[:, 0]
    rn = wx * d[:, 1] - wy * d[:, 0]
    tn = wx * vys - wy * vxs
    sgn = np.where(den > 0, 1.0, -1.0)
    rn, tn, aden = rn * sgn, tn * sgn, den * sgn
    with np.errstate(divide="ignore", invalid="ignore"):
        th = tn / aden
    hx, hy = wx + th * d[:, 0], wy + th * d[:, 1]
    hd2 = hx * hx + hy * hy
    hit = inbox & (den != 0) & (rn >= 0) & (tn >= 0) & (tn <= aden) & (hx * vxs + hy * vys > 0) & (hd2 <= r2s)

    # ends of the sub-segment inside the disc (or the point of a degenerate segment)
    b = wx * d[:, 0] + wy * d[:, 1]
    ww = wx * wx + wy * wy
    disc = b * b - dd * (ww - r2s)
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
    t0 = np.maximum((-b - sq) * inv_dd, 0.0)
    t1 = np.minimum((-b + sq) * inv_dd, 1.0)
    ok = inbox & (disc >= 0) & (t0 <= t1)
    e0x, e0y = wx + t0 * d[:, 0], wy + t0 * d[:, 1]
    e1x, e1y = wx + t1 * d[:, 0], wy + t1 * d[:, 1]
    k0, k1 = angle_key(e0x, e0y, vxs, vys), angle_key(e1x, e1y, vxs, vys)
    q0, q1 = e0x * e0x + e0y * e0y, e1x * e1x + e1y * e1y
    take1 = (k1 < k0) | ((k1 == k0) & (q1 < q0))
    key = np.where(take1, k1, k0)
    cd2 = np.where(take1, q1, q0)
    point = dd == 0
    if point.any():
        pk = angle_key(wx, wy, vxs, vys)
        pok = inbox & (ww <= r2s)
        key = np.where(point, pk, key)
        cd2 = np.where(point, ww, cd2)
        ok = np.where(point, pok, ok)
    key = np.where(hit, 0.0, np.where(ok, key, np.inf))
    cd2 = np.where(hit, hd2, np.where(ok, cd2, np.inf))

    kmin = key.min(axis=1)
    dbest = np.sqrt(np.where(key == kmin[:, None], cd2, np.inf).min(axis=1))
    de = np.where(np.isfinite(kmin), dbest, d_min)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = de / (dt + de)
    c = np.where(np.isfinite(c), np.clip(c, 0.0, 1.0), 0.0)
    c = np.where(d_min <= 0, 0.0, c)
    c = np.where(dt <= ON_TRAJECTORY_PX, 1.0, c)
    out[iy, ix] = c.astype(np.float32)
    return out


# ---------------------------------------------------------------------------------------------
# Metrics (docs/design.md#metrics)
# ---------------------------------------------------------------------------------------------

def resample_by_arc_length(line, n):
    pts = [p for p in (tuple(map(float, q)) for q in line) if math.isfinite(p[0]) and math.isfinite(p[1])]
    if not pts or n == 0:
        return []
    cum = [0.0]
    for a, b in zip(pts, pts[1:]):
        cum.append(cum[-1] + math.hypot(a[0] - b[0], a[1] - b[1]))
    total = cum[-1]
    if n == 1 or total <= 0 or not math.isfinite(total):
        return [pts[0]] * n
    out, seg = [], 0
    for k in range(n):
        if k == n - 1:
            out.append(pts[-1])
            break
        target = total * k / (n - 1)
        while seg + 1 < len(pts) - 1 and cum[seg + 1] < target:
            seg += 1
        length = cum[seg + 1] - cum[seg]
        f = min(max((target - cum[seg]) / length, 0.0), 1.0) if length > 0 else 0.0
        a, b = pts[seg], pts[seg + 1]
        out.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])))
    return out


def frechet(p, q):
    dist = np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1])
    n, m = dist.shape
    ca = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            d = dist[i, j]
            if i == 0 and j == 0:
                ca[i, j] = d
            elif i == 0:
                ca[i, j] = max(ca[i, j - 1], d)
            elif j == 0:
                ca[i, j] = max(ca[i - 1, j], d)
            else:
                ca[i, j] = max(min(ca[i - 1, j], ca[i - 1, j - 1], ca[i, j - 1]), d)
    return float(ca[-1, -1])


def trajectory_errors(pred, gt):
    if not (np.all(np.isfinite(pred)) and np.all(np.isfinite(gt))):
        return {"ade": math.nan, "fde": math.nan, "frechet": math.nan}
    d = np.hypot(pred[:, 0] - gt[:, 0], pred[:, 1] - gt[:, 1])
    return {"ade": float(d.sum() / len(d)), "fde": float(d[-1]), "frechet": frechet(pred, gt)}


def trajectory_metrics(pred, trajectories, width, height):
    best = None
    for i, line in enumerate(trajectories):
        pts = resample_by_arc_length(line, len(pred))
        if not pts:
            continue
        gt = np.asarray(pts)
        errs = trajectory_errors(pred, gt)
        if best is None or errs["ade"] < best[2]["ade"]:
            best = (i, gt, errs)
    if best is None:
        return None
    i, gt, image_px = best
    s = np.array([128.0 / width, 128.0 / height])
    return {"image_px": image_px, "model_128": trajectory_errors(pred * s, gt * s),
            "gt_index": i, "gt_points": gt.tolist()}


def confidence_errors(pred, gt):
    p = pred.astype(np.float64).ravel()
    if not np.all(np.isfinite(p)):
        return {"mae": math.nan, "mse": math.nan, "iou": math.nan}
    g = gt.astype(np.float64).ravel()
    e = p - 255.0 * g
    in_p, in_g = p > IOU_THRESHOLD * 255.0, g > IOU_THRESHOLD
    union = int(np.count_nonzero(in_p | in_g))
    iou = 1.0 if union == 0 else int(np.count_nonzero(in_p & in_g)) / union
    return {"mae": float(np.abs(e).sum() / e.size), "mse": float((e * e).sum() / e.size), "iou": iou}


def inside_even_odd(poly, x, y):
    inside = False
    n = len(poly)
    for i in range(n):
        (xi, yi), (xj, yj) = poly[i], poly[i - 1]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
    return inside


# ---------------------------------------------------------------------------------------------
# Rerun
# ---------------------------------------------------------------------------------------------

def jet_lut():
    x = np.arange(256) / 255.0
    rgb = np.clip(1.5 - np.abs(4.0 * x[:, None] - np.array([3.0, 2.0, 1.0])), 0.0, 1.0)
    lut = np.empty((256, 4), np.uint8)
    lut[:, :3] = np.round(rgb * 255.0)
    lut[:, 3] = np.arange(256)  # alpha = confidence
    return lut


JET = jet_lut()


def overlay(conf01):
    """[H, W] confidence in [0, 1] -> RGBA uint8 (JET, alpha = confidence)."""
    levels = np.round(np.clip(np.nan_to_num(conf01), 0.0, 1.0) * 255.0).astype(np.uint8)
    return JET[levels]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--models", type=Path, default=Path("models"))
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=None, help="stop after N frames")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads (default 1)")
    ap.add_argument("--report", type=Path, default=None, help="also write per-frame metrics as JSON")
    args = ap.parse_args()

    tcard = json.loads((args.models / "trajectory.json").read_text())
    ccard = json.loads((args.models / "confidence.json").read_text())

    def session(name):
        so = ort.SessionOptions()
        so.intra_op_num_threads = args.threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        return ort.InferenceSession(str(args.models / f"{name}.onnx"), so, providers=["CPUExecutionProvider"])

    tsess, csess = session("trajectory"), session("confidence")
    tin, tout = tcard.get("input", tsess.get_inputs()[0].name), tcard.get("output", tsess.get_outputs()[0].name)
    cin, cout = ccard.get("input", csess.get_inputs()[0].name), ccard.get("output", csess.get_outputs()[0].name)
    tw, th, nframes = int(tcard["width"]), int(tcard["height"]), int(tcard["frames"])
    cw, ch = int(ccard["width"]), int(ccard["height"])
    cscale = float(ccard.get("scale", 255))
    offsets_ns = [int(k * float(tcard["frame_interval_s"]) * 1e9) for k in range(nframes - 1, 0, -1)]
    keep_ns = (max(offsets_ns) if offsets_ns else 0) + 1_000_000_000
    tnorm, cnorm = Normalizer(tcard), Normalizer(ccard)

    rec = rr.RecordingStream("esd-replay-python-baseline")
    rec.save(str(args.output))

    stages = Stages()
    history = deque()  # (log_time_ns, normalised CHW 128x128), the context cache
    report_frames = []
    start = time.perf_counter()
    n = 0
    for fr in frames_of(args.recording, stages, args.frames):
        i, t = n, fr["log_time_ns"]
        n += 1
        # decode
        t0 = time.perf_counter()
        img = Image.open(io.BytesIO(fr["data"]))
        img = img.convert("RGB")
        img.load()
        width, height = img.size
        t1 = time.perf_counter()
        stages.s["decode"] += t1 - t0

        # preprocess: this frame resized once for the trajectory model and kept for later frames
        cur = tnorm(img.resize((tw, th), Image.BILINEAR))
        history.append((t, cur))
        while history and history[0][0] + keep_ns < t:
            history.popleft()
        stack = []
        for o in offsets_ns:
            target = t - o
            best = min(history, key=lambda h: abs(h[0] - target))  # the earliest on a tie
            stack.append(best[1])
        stack.append(cur)
        traj_input = np.concatenate(stack, axis=0)[None]
        conf_input = cnorm(img.resize((cw, ch), Image.BILINEAR))[None]
        t2 = time.perf_counter()
        stages.s["preprocess"] += t2 - t1

        # infer
        pts = tsess.run([tout], {tin: traj_input})[0].reshape(-1, 2).astype(np.float64)
        conf_raw = csess.run([cout], {cin: conf_input})[0].reshape(ch, cw)
        pred_px = pts * np.array([width / tw, height / th])
        t3 = time.perf_counter()
        stages.s["infer"] += t3 - t2

        # ground truth and metrics
        ann = fr["annotation"]
        gt_map = confidence_map(ann, cw, ch) if ann is not None else None
        record = {"frame": i, "log_time_ns": t, "events": []}
        scaled = None
        if ann is not None:
            if ann.get("clip"):
                record["clip"] = ann["clip"]
            sx, sy = width / max(ann["image_width"], 1), height / max(ann["image_height"], 1)
            scaled = {"trajectories": [[[p[0] * sx, p[1] * sy] for p in l] for l in ann["trajectories"]],
                      "safety_margins": [[[p[0] * sx, p[1] * sy] for p in l] for l in ann["safety_margins"]]}
            tm = trajectory_metrics(pred_px, scaled["trajectories"], width, height)
            if tm is not None:
                record["trajectory"] = tm
            record["confidence"] = confidence_errors(conf_raw, gt_map)
        tips = {}
        if fr["camera"] is not None:
            fx, _, cx, _, fy, cy = fr["camera"][:6]
            for side, tip in fr["tips"].items():
                if tip is not None and tip[2] > 1e-9:
                    tips[side] = (fx * tip[0] / tip[2] + cx + 0.5, fy * tip[1] / tip[2] + cy + 0.5)
        knife = tips.get("right")
        if knife is not None:
            x, y = knife
            if 0 <= x < width and 0 <= y < height:
                px = min(int(x * cw / width), cw - 1)
                py = min(int(y * ch / height), ch - 1)
                record["tip_confidence"] = min(max(float(conf_raw[py, px]) / cscale, 0.0), 1.0)
                if record["tip_confidence"] < TIP_MIN_CONFIDENCE:
                    record["events"].append({"kind": "tip_low_confidence",
                                             "message": f"knife tip confidence {record['tip_confidence']:.2f}"})
            if scaled is not None and scaled["safety_margins"] and not any(
                    inside_even_odd(p, x, y) for p in scaled["safety_margins"] if len(p) >= 3):
                record["events"].append({"kind": "tip_outside_margin",
                                         "message": f"knife tip ({x:.0f}, {y:.0f}) is outside the safety margin"})
        t4 = time.perf_counter()
        stages.s["gt"] += t4 - t3

        # log
        rec.set_time("frame", sequence=i)
        rec.set_time("capture_time", timestamp=np.datetime64(t, "ns"))
        rec.log("endoscope/image", rr.EncodedImage(contents=fr["data"], media_type=f"image/{fr['format']}"))
        rec.log("endoscope/trajectory/predicted",
                rr.LineStrips2D([pred_px], colors=[255, 0, 0]), rr.Points2D(pred_px, colors=[255, 0, 0]))
        rec.log("endoscope/confidence/predicted",
                rr.Image(overlay(conf_raw / cscale), color_model="RGBA"))
        for side, xy in tips.items():
            rec.log(f"endoscope/tip/{side}", rr.Points2D([xy], radii=4))
        for side, js in fr["joints"].items():
            if js is not None:
                for name, pos in zip(*js):
                    rec.log(f"kinematics/{side}/{name}", rr.Scalars(float(pos)))
        if scaled is not None:
            rec.log("endoscope/safety_margin",
                    rr.LineStrips2D([p + p[:1] for p in scaled["safety_margins"]], colors=[255, 255, 0]))
            rec.log("endoscope/confidence/ground_truth", rr.Image(overlay(gt_map), color_model="RGBA"))
            if "trajectory" in record:
                gt_pts = np.asarray(record["trajectory"]["gt_points"])
                rec.log("endoscope/trajectory/ground_truth",
                        rr.LineStrips2D([gt_pts], colors=[0, 255, 0]), rr.Points2D(gt_pts, colors=[0, 255, 0]))
                for k, v in record["trajectory"]["image_px"].items():
                    if math.isfinite(v):
                        rec.log(f"metrics/trajectory/{k}", rr.Scalars(v))
            for k, v in record["confidence"].items():
                if math.isfinite(v):
                    rec.log(f"metrics/confidence/{k}", rr.Scalars(v))
        if "tip_confidence" in record:
            rec.log("metrics/tip_confidence", rr.Scalars(record["tip_confidence"]))
        for ev in record["events"]:
            rec.log("events", rr.TextLog(f"frame {i}: {ev['message']}", level="WARN"))
        stages.s["log"] += time.perf_counter() - t4
        report_frames.append(record)

    t5 = time.perf_counter()
    rec.log("summary", rr.TextDocument(f"| frames |\n|---|\n| {n} |", media_type="text/markdown"), static=True)
    rec.flush()
    rec.disconnect()
    stages.s["log"] += time.perf_counter() - t5
    elapsed = time.perf_counter() - start

    if args.report is not None:
        args.report.write_text(json.dumps({
            "tool": "python_baseline", "version": "0.1.0", "recordings": [str(args.recording)],
            "backend": "onnxruntime", "interrupted": False, "logged_frames": n, "log_every": 1,
            "frames": report_frames, "summary": {}}, indent=1, allow_nan=True))
    print(json.dumps({"frames": n, "elapsed_s": round(elapsed, 4),
                      "frames_per_s": round(n / elapsed, 3) if elapsed > 0 else None,
                      "threads": args.threads, "onnxruntime": ort.__version__, "rerun_sdk": rr.__version__,
                      "stages_s": {k: round(v, 4) for k, v in stages.s.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
