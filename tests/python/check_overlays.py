"""The confidence overlays of an .rrd, checked with the official tooling (issue #12 item 3).

    python tests/python/check_overlays.py fixture OUT.mcap
    python tests/python/check_overlays.py check OUT.rrd FIXTURE.mcap MODELS_DIR --max-bytes N

`fixture` writes, with the official mcap-protobuf writer, a few JPEG frames and, at each frame's
log time, a recorded ground-truth confidence map (a mono PNG at the confidence model's 224x224)
whose levels cover 0..255 with a zero region.

`check` reads the replay's .rrd with rerun-sdk and checks both overlays of every logged frame:
* each row of `endoscope/confidence/{predicted,ground_truth}` is an `EncodedImage` with media type
  `image/png` and a blob of at most `--max-bytes` bytes;
* decoded with PIL, its RGBA is the JET colormap of the map with alpha `min(255, 1.6 * level)`,
  pixel for pixel (alpha 0 where the map is 0), the colormap written here from its formula:
  - the ground truth: the level is the recorded map's, read back from the fixture with the
    official mcap reader;
  - the prediction: the level is `round(255 * v / scale)` of the confidence model's output, run
    here with onnxruntime on the model input the replay logged (`--log-inputs`) and normalised as
    the model card says. Two runtimes may round a value lying on a level's edge differently: a
    pixel may differ by one level only where the output is within 0.05 of that edge.

Prints a JSON object of findings; exit 0 when every check passes, 1 otherwise.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from check_rrd import entity_batches, finish

SIZE = 224
FRAMES = 4
FRAME_W, FRAME_H = 320, 256
T0 = 1_700_000_000_000_000_000
PERIOD_NS = 100_000_000
TOPIC_IMAGE = "/endoscope/image/compressed"
TOPIC_CONFIDENCE = "/annotations/confidence"
PREDICTED = "endoscope/confidence/predicted"
GROUND_TRUTH = "endoscope/confidence/ground_truth"
INPUT = "inputs/confidence"
EDGE_TOLERANCE = 0.05


def round_half_away(x):
    """Rust's `f32::round` of non-negative float32 values (numpy's round goes half to even)."""
    return np.floor(x.astype(np.float64) + 0.5)


def jet(v):
    """JET at v in [0, 1] (float32), the formula of the paper's figures in single precision as the
    overlay computes it: `(1.5 - x.abs()).clamp(0, 1) * 255` lands on .5 for every level, so the
    float32 rounding decides."""
    f = np.float32

    def c(x):
        return round_half_away(np.clip(f(1.5) - np.abs(x), f(0), f(1)) * f(255)).astype(np.uint8)
    return np.stack([c(f(4) * v - f(3)), c(f(4) * v - f(2)), c(f(4) * v - f(1))], axis=-1)


def colormap(levels):
    """RGBA of each level 0..255: JET, alpha min(255, 1.6 * level) (0 is transparent)."""
    f = np.float32
    v = levels.astype(f) / f(255)
    alpha = round_half_away(np.minimum(levels.astype(f) * f(1.6), f(255))).astype(np.uint8)
    return np.concatenate([jet(v), alpha[..., None]], axis=-1)


def gt_levels(frame):
    x = np.arange(SIZE)[None, :]
    y = np.arange(SIZE)[:, None]
    levels = (x + 7 * y + 31 * frame) % 256
    levels[:, :40] = 0  # outside the margin: transparent
    return levels.astype(np.uint8)


def png_bytes(array, mode):
    out = io.BytesIO()
    Image.fromarray(array, mode).save(out, format="PNG")
    return out.getvalue()


def jpeg_bytes(frame):
    x = np.arange(FRAME_W)[None, :]
    y = np.arange(FRAME_H)[:, None]
    rgb = np.stack([(x + 20 * frame) % 256 + 0 * y, y + 0 * x, (x + y) % 256], axis=-1).astype(np.uint8)
    out = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(out, format="JPEG", quality=90)
    return out.getvalue()


def write_fixture(path):
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from google.protobuf.timestamp_pb2 import Timestamp
    from mcap_protobuf.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        for frame in range(FRAMES):
            t = T0 + frame * PERIOD_NS
            stamp = Timestamp(seconds=t // 1_000_000_000, nanos=t % 1_000_000_000)
            w.write_message(TOPIC_IMAGE, CompressedImage(timestamp=stamp, frame_id="camera",
                                                         data=jpeg_bytes(frame), format="jpeg"),
                            log_time=t, publish_time=t)
            w.write_message(TOPIC_CONFIDENCE, CompressedImage(timestamp=stamp, frame_id="camera",
                                                              data=png_bytes(gt_levels(frame), "L"),
                                                              format="png"),
                            log_time=t, publish_time=t)
        w.finish()


def recorded_gt(path):
    """log time -> the recorded map's levels, read with the official reader."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=[TOPIC_CONFIDENCE]):
            out[message.log_time] = np.asarray(Image.open(io.BytesIO(decoded.data)).convert("L"))
    return out


def rows(chunks, entity, columns):
    """(frame, capture_time, {column: cell}) of every non-static row of `entity` with data in
    the first of `columns`."""
    import pyarrow as pa

    out = []
    for batch in entity_batches(chunks, entity):
        names = batch.schema.names
        if columns[0] not in names:
            continue
        frames = batch.column("frame").to_pylist()
        capture = batch.column("capture_time")
        if pa.types.is_timestamp(capture.type):
            capture = capture.cast(pa.int64())
        capture = capture.to_pylist()
        cells = {n: batch.column(n).to_pylist() if n in names else [None] * batch.num_rows for n in columns}
        for i in range(batch.num_rows):
            if cells[columns[0]][i] is None:
                continue
            out.append((frames[i], capture[i], {n: cells[n][i] for n in columns}))
    return out


def flat_bytes(cell):
    """A blob cell (a list of one list of byte values) as bytes."""
    while isinstance(cell, list) and len(cell) == 1 and isinstance(cell[0], list):
        cell = cell[0]
    return bytes(cell)


def first(cell):
    return cell[0] if isinstance(cell, list) else cell


def predicted_levels(models, rgb):
    """The confidence model on a logged input: levels round(255 * v / scale), and the unrounded
    values (for the edge tolerance)."""
    import onnxruntime as ort

    card = json.loads((Path(models) / "confidence.json").read_text())
    norm = card["normalization"]
    x = rgb.astype(np.float32) * np.float32(norm["scale"])
    x = (x - np.array(norm["mean"], np.float32)) / np.array(norm["std"], np.float32)
    x = np.ascontiguousarray(x.transpose(2, 0, 1)[None])
    session = ort.InferenceSession(str(Path(models) / "confidence.onnx"), providers=["CPUExecutionProvider"])
    out = session.run(None, {session.get_inputs()[0].name: x})[0].reshape(rgb.shape[0], rgb.shape[1])
    scaled = np.clip(out.astype(np.float32) * (np.float32(255.0) / np.float32(card["scale"])), 0, 255)
    scaled = scaled.astype(np.float64)
    return np.floor(scaled + 0.5).astype(np.uint8), scaled


def check(args):
    from rerun.experimental import RrdReader

    failures = []
    findings = {"rrd": str(args.rrd)}
    chunks = list(RrdReader(args.rrd).stream())
    blob_cols = ["EncodedImage:blob", "EncodedImage:media_type"]
    gt_by_time = recorded_gt(args.fixture)
    inputs = {f: cells for f, _, cells in rows(chunks, INPUT, ["Image:buffer", "Image:format"])}
    for entity in (PREDICTED, GROUND_TRUTH):
        got = rows(chunks, entity, blob_cols)
        raw = rows(chunks, entity, ["Image:buffer"])
        info = findings.setdefault(entity, {"rows": len(got), "raw_rows": len(raw), "bytes": []})
        if raw:
            failures.append(f"{entity}: {len(raw)} row(s) of raw Image pixels, not an EncodedImage PNG")
        if not got:
            failures.append(f"{entity}: no EncodedImage row")
        for frame, capture_ns, cells in got:
            media = first(cells["EncodedImage:media_type"])
            blob = flat_bytes(cells["EncodedImage:blob"])
            info["bytes"].append(len(blob))
            if media != "image/png":
                failures.append(f"{entity} frame {frame}: media type {media!r}, expected image/png")
            if len(blob) > args.max_bytes:
                failures.append(f"{entity} frame {frame}: {len(blob)} bytes, over {args.max_bytes}")
            image = Image.open(io.BytesIO(blob))
            info.setdefault("png_modes", set()).add(image.mode)
            rgba = np.asarray(image.convert("RGBA"))
            if entity == GROUND_TRUTH:
                levels = gt_by_time.get(capture_ns)
                if levels is None:
                    failures.append(f"{entity} frame {frame}: no recorded map at {capture_ns}")
                    continue
                want = colormap(levels)
                tolerated = np.zeros(levels.shape, bool)
            else:
                cell = inputs.get(frame)
                if cell is None:
                    failures.append(f"{entity} frame {frame}: no logged model input (run with --log-inputs)")
                    continue
                pixels = np.frombuffer(flat_bytes(cell["Image:buffer"]), np.uint8).reshape(SIZE, SIZE, 3)
                levels, scaled = predicted_levels(args.models, pixels)
                want = colormap(levels)
                on_edge = np.abs(scaled - np.floor(scaled) - 0.5) < EDGE_TOLERANCE
                tolerated = on_edge & np.any(rgba != want, axis=-1)
                # an edge pixel must still be one of the two levels around the edge
                lo = colormap(np.floor(scaled).astype(np.uint8))
                hi = colormap(np.minimum(np.floor(scaled) + 1, 255).astype(np.uint8))
                bad_edge = tolerated & ~(np.all(rgba == lo, axis=-1) | np.all(rgba == hi, axis=-1))
                if bad_edge.any():
                    failures.append(f"{entity} frame {frame}: {int(bad_edge.sum())} edge pixel(s) off by more than a level")
                info.setdefault("zero_pixels", []).append(int((levels == 0).sum()))
            if rgba.shape != want.shape:
                failures.append(f"{entity} frame {frame}: decoded {rgba.shape}, expected {want.shape}")
                continue
            differ = np.any(rgba != want, axis=-1) & ~tolerated
            info.setdefault("edge_tolerated", []).append(int(tolerated.sum()))
            if differ.any():
                y, x = np.argwhere(differ)[0]
                failures.append(f"{entity} frame {frame}: {int(differ.sum())} pixel(s) differ from the colormap, "
                                f"first ({x}, {y}): {rgba[y, x].tolist()} expected {want[y, x].tolist()}")
            zero = np.all(want[..., 3:] == 0, axis=-1)
            if entity == GROUND_TRUTH and not zero.any():
                failures.append(f"{entity} frame {frame}: the map has no zero region to check")
        info["png_modes"] = sorted(info.get("png_modes", []))
    return finish(findings, failures, "check_overlays")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    fx = sub.add_parser("fixture")
    fx.add_argument("out", type=Path)
    ck = sub.add_parser("check")
    ck.add_argument("rrd", type=Path)
    ck.add_argument("fixture", type=Path)
    ck.add_argument("models", type=Path)
    ck.add_argument("--max-bytes", type=int, required=True)
    args = ap.parse_args()
    if args.cmd == "fixture":
        write_fixture(args.out)
        return 0
    return check(args)


if __name__ == "__main__":
    sys.exit(main())
