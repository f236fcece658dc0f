"""Video fixtures written by an outside encoder: the frames of a JPEG recording encoded by FFmpeg's
libx264 / libx265 / libvpx-vp9 / libsvtav1 (PyAV), written as `foxglove.CompressedVideo` with mcap-protobuf-support, the
recording's other channels copied as they are; and the reference decode of the same samples by
FFmpeg's decoder.

    python tests/python/make_video.py SRC.mcap OUT.mcap [--reference REF.rgb] [options]

* `--codec h264|h265|h265-10|vp9|av1` (`h265-10`: H.265 Main 10, 10-bit 4:2:0), `--gop N` (a
  keyframe every N frames), `--bframes N` (0: none, and the High profile either way for h264;
  H.265 only otherwise), SPS/PPS (and VPS) repeated on every keyframe, or with `--headers once`
  in the first sample only (as recorders that keep the stream's headers at its start write);
* `--gop-kind open|closed` (H.265): libx265's `open-gop` (its default, open: keyframes after the
  first are CRA pictures, and with B-frames their leading RASL pictures refer behind them) or
  closed (IDR pictures);
* `--interlaced` (h264): libx264's MBAFF interlaced coding, top field first (the SPS's
  `frame_mbs_only_flag` 0), as broadcast-grade cameras record;
* `--size WxH`: the frames resized (bicubic, PIL) before encoding;
* `--damage K`: sample K's slice data overwritten with garbage (its NAL header kept);
* `--start-at K`: the samples before K left out (a recording that starts mid-GOP).

Samples are written in decode order, sample i at the i-th frame's log time (they arrive in the
order the encoder gives them), with `timestamp` the presentation time of its picture (its `pts`:
the log time of the frame it shows); without B-frames both are the same.

Frames are encoded as they are read and the reference written as it is decoded: a long HD
recording (3,600 1920x1080 frames) needs only its compressed samples in memory.

The reference (without `--reference`, none is decoded) is every decoded frame as raw RGB, concatenated, decoded by FFmpeg from the samples
as written (after the damage and the cut), in FFmpeg's output (presentation) order. Prints JSON:
per sample its log time, presentation time (`stamp_ns`), keyframe flag, byte length; the frame
size; per reference frame the log time of its sample and its presentation time (`pts`).
"""

import argparse
import io
import json
import os
import sys
from fractions import Fraction

import av
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from mcap.reader import make_reader
from mcap_protobuf.writer import Writer
from PIL import Image

os.environ.setdefault("SVT_LOG", "1")  # libsvtav1: errors only

VIDEO_TOPIC = "/endoscope/video"
IMAGE_TOPIC = "/endoscope/image/compressed"


ENCODERS = {"h264": "libx264", "h265": "libx265", "h265-10": "libx265", "vp9": "libvpx-vp9",
            "av1": "libsvtav1"}
DECODERS = {"h264": "h264", "h265": "hevc", "h265-10": "hevc", "vp9": "vp9", "av1": "libdav1d"}
FORMATS = {"h264": "h264", "h265": "h265", "h265-10": "h265", "vp9": "vp9", "av1": "av1"}


def encode(frames, size, codec, gop, bframes, fps, gop_kind="open", interlaced=False):
    """The frames (an iterable of RGB arrays of `size`, (w, h)) as (packet bytes, keyframe,
    index of the frame it shows) in decode order, one packet per frame."""
    w, h = size
    ctx = av.CodecContext.create(ENCODERS[codec], "w")
    ctx.width, ctx.height = w, h
    ctx.pix_fmt = "yuv420p10le" if codec == "h265-10" else "yuv420p"
    ctx.time_base = Fraction(1, 1000)
    ctx.framerate = Fraction(fps).limit_denominator(1000)
    if codec == "vp9":
        ctx.gop_size = gop
        ctx.options = {"crf": "20", "b": "0", "deadline": "realtime", "cpu-used": "8",
                       "keyint_min": str(gop), "lag-in-frames": "0"}
    elif codec == "av1":
        ctx.gop_size = gop
        ctx.options = {"crf": "30", "preset": "12",
                       "svtav1-params": f"keyint={gop}:scd=0:lp=1"}
    elif codec == "h264":
        ctx.profile = "high"
        ctx.options = {
            "x264-params": f"repeat-headers=1:bframes={bframes}:keyint={gop}:min-keyint={gop}"
                           ":scenecut=0" + (":interlaced=1:tff=1" if interlaced else ""),
            "crf": "18",
        }
    else:
        ctx.options = {
            "x265-params": f"repeat-headers=1:bframes={bframes}:keyint={gop}"
                           f":min-keyint={gop}:scenecut=0:log-level=error"
                           f":open-gop={int(gop_kind == 'open')}",
            "crf": "18",
        }
    packets = []
    count = 0
    for i, rgb in enumerate(frames):
        count += 1
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format=ctx.pix_fmt)
        frame.pts = int(i * 1000 / fps)
        packets.extend(ctx.encode(frame))
    packets.extend(ctx.encode(None))
    assert len(packets) == count, (len(packets), count)
    shown = [round(p.pts * fps / 1000) for p in packets]
    assert sorted(shown) == list(range(count)), shown
    return [(bytes(p), bool(p.is_keyframe), k) for p, k in zip(packets, shown)]


def is_slice(codec, first_byte):
    """Whether a NAL unit is a coded slice: H.264 types 1 and 5, H.265 types 0-21."""
    if codec == "h264":
        return (first_byte & 0x1F) in (1, 5)
    return ((first_byte >> 1) & 0x3F) <= 21


PARAMETER_SETS = {"h264": (7, 8), "h265": (32, 33, 34), "h265-10": (32, 33, 34)}


def without_parameter_sets(sample, codec):
    """The sample without its parameter set NAL units (H.264 SPS and PPS, H.265 VPS, SPS and
    PPS), each unit kept with the start code before it."""
    kinds = PARAMETER_SETS.get(codec, ())
    starts = [i for i in range(len(sample) - 3) if sample[i:i + 3] == b"\x00\x00\x01"]
    out = bytearray()
    for k, i in enumerate(starts):
        begin = i - 1 if i > 0 and sample[i - 1] == 0 else i  # a 4-byte start code
        end = len(sample) if k + 1 == len(starts) else starts[k + 1]
        if end < len(sample) and sample[end - 1] == 0:
            end -= 1  # the next unit's 4-byte start code
        header = sample[i + 3]
        kind = header & 0x1F if codec == "h264" else (header >> 1) & 0x3F
        if kind not in kinds:
            out += sample[begin:end]
    return bytes(out)


def damage(sample, codec):
    """Garbage in place of the slice data of every slice NAL (headers and start codes kept);
    VP9/AV1: garbage over the sample's second half."""
    if codec in ("vp9", "av1"):
        out = bytearray(sample)
        rng = np.random.default_rng(7)
        half = len(out) // 2
        out[half:] = rng.integers(1, 255, len(out) - half, dtype=np.uint8).tobytes()
        return bytes(out)
    out = bytearray(sample)
    rng = np.random.default_rng(7)
    i = 0
    while True:
        j = out.find(b"\x00\x00\x01", i)
        if j < 0:
            break
        start = j + 3
        end = out.find(b"\x00\x00\x01", start)
        end = len(out) if end < 0 else end
        if is_slice(codec, out[start]) and end - start > 8:
            garbage = rng.integers(1, 255, end - start - 4, dtype=np.uint8).tobytes()
            out[start + 2:end - 2] = garbage
        i = start
    return bytes(out)


def reference(samples, stamps, codec, out):
    """FFmpeg's decode of the samples in order, each packet given its presentation time, each
    frame written to `out` as raw RGB as it comes: (index of the sample each frame came out with,
    each frame's `pts`)."""
    ctx = av.CodecContext.create(DECODERS[codec], "r")
    ctx.thread_count = 1
    owners, pts = [], []
    for i, data in enumerate(samples):
        packet = av.Packet(data)
        packet.pts = stamps[i]
        packet.time_base = Fraction(1, 1_000_000_000)
        try:
            decoded = ctx.decode(packet)
        except av.error.InvalidDataError:
            decoded = []
        for f in decoded:
            out.write(np.ascontiguousarray(f.to_ndarray(format="rgb24")).tobytes())
            owners.append(i)
            pts.append(f.pts)
    for f in ctx.decode(None):
        out.write(np.ascontiguousarray(f.to_ndarray(format="rgb24")).tobytes())
        owners.append(len(samples) - 1)
        pts.append(f.pts)
    return owners, pts


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src")
    ap.add_argument("out")
    ap.add_argument("--reference")
    ap.add_argument("--codec", choices=sorted(ENCODERS), default="h264")
    ap.add_argument("--size", help="WxH: the frames resized before encoding")
    ap.add_argument("--gop", type=int, default=10)
    ap.add_argument("--bframes", type=int, default=0)
    ap.add_argument("--damage", type=int)
    ap.add_argument("--start-at", type=int, default=0)
    ap.add_argument("--headers", choices=["every", "once"], default="every")
    ap.add_argument("--interlaced", action="store_true")
    ap.add_argument("--gop-kind", choices=["open", "closed"], default="open")
    args = ap.parse_args()

    # first pass: the frames' log times, size and frame id, and every other message
    stamps, others, frame_id, size = [], [], "", None
    with open(args.src, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic != IMAGE_TOPIC:
                others.append((schema, channel, message))
                continue
            stamps.append(message.log_time)
            if size is None:
                img = CompressedImage()
                img.ParseFromString(message.data)
                frame_id = img.frame_id
                size = Image.open(io.BytesIO(img.data)).size
    if args.size:
        size = tuple(int(v) for v in args.size.split("x"))

    def frames():
        """Second pass: each frame decoded (and resized) as the encoder asks for it."""
        with open(args.src, "rb") as f:
            for _, _, m in make_reader(f).iter_messages(topics=[IMAGE_TOPIC],
                                                          log_time_order=True):
                img = CompressedImage()
                img.ParseFromString(m.data)
                picture = Image.open(io.BytesIO(img.data)).convert("RGB")
                if picture.size != size:
                    picture = picture.resize(size, Image.BICUBIC)
                yield np.asarray(picture)

    fps = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    packets = encode(frames(), size, args.codec, args.gop, args.bframes, fps, args.gop_kind,
                     args.interlaced)
    samples = [p for p, _, _ in packets]
    if args.headers == "once":
        samples[1:] = [without_parameter_sets(p, args.codec) for p in samples[1:]]
    keyframes = [k for _, k, _ in packets]
    shown_ns = [stamps[s] for _, _, s in packets]
    if args.damage is not None:
        samples[args.damage] = damage(samples[args.damage], args.codec)
    kept = range(args.start_at, len(samples))

    owners, ref_pts = [], []
    if args.reference:
        with open(args.reference, "wb") as f:
            owners, ref_pts = reference(
                [samples[i] for i in kept], [shown_ns[i] for i in kept], args.codec, f)

    writer = Writer(open(args.out, "wb"))
    raw = writer._writer  # the mcap writer under it: the other channels are copied unchanged
    schema_ids, channel_ids = {}, {}
    records = [(stamps[i], "video", i) for i in kept]
    records += [(m.log_time, "copy", k) for k, (_, _, m) in enumerate(others)]
    records.sort(key=lambda r: (r[0], r[1] != "copy"))
    for log_time, what, k in records:
        if what == "video":
            msg = CompressedVideo(frame_id=frame_id, data=samples[k], format=FORMATS[args.codec])
            msg.timestamp.FromNanoseconds(shown_ns[k])
            writer.write_message(VIDEO_TOPIC, msg, log_time=log_time, publish_time=log_time)
            continue
        schema, channel, message = others[k]
        if schema.id not in schema_ids:
            schema_ids[schema.id] = raw.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channel_ids:
            channel_ids[channel.id] = raw.register_channel(
                channel.topic, channel.message_encoding, schema_ids[schema.id], channel.metadata)
        raw.add_message(channel_ids[channel.id], message.log_time, message.data,
                        message.publish_time, message.sequence)
    writer.finish()

    w, h = size
    print(json.dumps({
        "width": w,
        "height": h,
        "samples": [{"log_time_ns": stamps[i], "stamp_ns": shown_ns[i], "keyframe": keyframes[i],
                     "bytes": len(samples[i])} for i in kept],
        "reference_log_time_ns": [stamps[kept[o]] for o in owners],
        "reference_pts_ns": ref_pts,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
