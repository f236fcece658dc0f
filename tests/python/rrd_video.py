"""The video stream of an .rrd, read with the official rerun-sdk, its samples decoded by FFmpeg
(PyAV):

    python tests/python/rrd_video.py OUT.rrd [--entity endoscope/image] [--decoded FRAMES.rgb]

Prints JSON: `codec` (the static VideoStream codec, Rerun's enum name), `samples`: per
VideoStream row in `frame` order its frame, capture time (ns), keyframe flag, byte length and
SHA-256, NAL unit types and (H.264) slice types (`P`, `B`, `I`, `SP`, `SI`); `decoded`: the
number of frames FFmpeg decoded from the samples in order, and their width and height. With `--decoded`, the decoded frames are written there as raw RGB, concatenated.
"""

import argparse
import hashlib
import json
import sys

import av
import numpy as np
import pyarrow as pa


def strip(path):
    return path[1:] if path.startswith("/") else path


def blob(cell):
    values = cell.values
    if values is None or len(values) == 0:
        return None
    return values[0].values.to_numpy(zero_copy_only=False).tobytes()


def nal_units(sample):
    """The NAL units of an Annex B sample (each from its header byte to the next start code), in
    order."""
    units, i = [], sample.find(b"\x00\x00\x01")
    while 0 <= i < len(sample) - 3:
        j = sample.find(b"\x00\x00\x01", i + 3)
        units.append(sample[i + 3 : len(sample) if j < 0 else j])
        i = j
    return units


def nal_types(sample):
    """The H.264 NAL unit types of an Annex B sample, in order."""
    return [unit[0] & 0x1F for unit in nal_units(sample)]


def slice_types(sample):
    """The H.264 slice types (P, B, I, SP, SI) of an Annex B sample's coded slices (NAL types 1
    and 5), in order: the slice header's second Exp-Golomb value, after first_mb_in_slice."""
    types = []
    for unit in nal_units(sample):
        if unit[0] & 0x1F not in (1, 5):
            continue
        rbsp = unit[1:].replace(b"\x00\x00\x03", b"\x00\x00")
        bits = "".join(f"{b:08b}" for b in rbsp[:16])
        values, pos = [], 0
        for _ in range(2):
            zeros = bits.index("1", pos) - pos
            values.append(int(bits[pos + zeros : pos + 2 * zeros + 1], 2) - 1)
            pos += 2 * zeros + 1
        types.append(["P", "B", "I", "SP", "SI"][values[1] % 5])
    return types


def column_ints(batch, name):
    col = batch.column(name)
    if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd")
    ap.add_argument("--entity", default="endoscope/image")
    ap.add_argument("--decoded")
    args = ap.parse_args()

    from rerun.experimental import RrdReader

    codec = None
    rows = []
    for c in RrdReader(args.rrd).stream():
        if strip(c.entity_path) != args.entity:
            continue
        batch = c.to_record_batch()
        names = batch.schema.names
        if c.is_static:
            if "VideoStream:codec" in names:
                from rerun.components import VideoCodec
                codec = VideoCodec(batch.column("VideoStream:codec")[0].as_py()[0]).name
            continue
        if "VideoStream:sample" not in names:
            continue
        frames = column_ints(batch, "frame")
        times = column_ints(batch, "capture_time")
        keys = batch.column("VideoStream:is_keyframe").to_pylist() \
            if "VideoStream:is_keyframe" in names else [None] * batch.num_rows
        for i in range(batch.num_rows):
            data = blob(batch.column("VideoStream:sample")[i])
            if data is None:
                continue
            rows.append({
                "frame": frames[i],
                "capture_time_ns": times[i],
                "keyframe": bool(keys[i][0]) if keys[i] else None,
                "bytes": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "nal_types": nal_types(data),
                "_data": data,
            })
    rows.sort(key=lambda r: r["frame"])
    for r in rows:
        r["slice_types"] = slice_types(r["_data"]) if codec == "H264" else None

    decoders = {"H264": "h264", "H265": "hevc", "AV1": "libdav1d", "VP9": "vp9"}
    ctx = av.CodecContext.create(decoders.get(codec, "h264"), "r")
    decoded = []
    for r in rows:
        for f in ctx.decode(av.Packet(r.pop("_data"))):
            decoded.append(f.to_ndarray(format="rgb24"))
    decoded.extend(f.to_ndarray(format="rgb24") for f in ctx.decode(None))
    if args.decoded:
        with open(args.decoded, "wb") as out:
            for rgb in decoded:
                out.write(np.ascontiguousarray(rgb).tobytes())
    size = [int(decoded[0].shape[1]), int(decoded[0].shape[0])] if decoded else None
    print(json.dumps({"codec": codec, "samples": rows,
                      "decoded": {"frames": len(decoded), "size": size}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
