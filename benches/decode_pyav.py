"""FFmpeg's own decode of a recording's video samples, for `benches/decode.rs`: PyAV's decoder
(one thread), every picture converted to RGB (`to_ndarray(format="rgb24")`), the samples read
from the MCAP first (not timed).

    python benches/decode_pyav.py REC.mcap

Prints one line of JSON: {"frames", "cpu_s"} (the thread's CPU time of decode and conversion).
"""

import json
import sys
import time
from fractions import Fraction

import av
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from mcap.reader import make_reader

DECODERS = {"h264": "h264", "h265": "hevc", "vp9": "vp9", "av1": "libdav1d"}


def main():
    samples, fmt = [], None
    with open(sys.argv[1], "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic != "/endoscope/video":
                continue
            video = CompressedVideo()
            video.ParseFromString(message.data)
            samples.append((bytes(video.data), video.timestamp.ToNanoseconds()))
            fmt = video.format
    ctx = av.CodecContext.create(DECODERS[fmt], "r")
    ctx.thread_count = 1
    frames = 0
    started = time.thread_time()
    for data, pts in samples:
        packet = av.Packet(data)
        packet.pts = pts
        packet.time_base = Fraction(1, 1_000_000_000)
        for frame in ctx.decode(packet):
            frame.to_ndarray(format="rgb24")
            frames += 1
    for frame in ctx.decode(None):
        frame.to_ndarray(format="rgb24")
        frames += 1
    print(json.dumps({"frames": frames, "cpu_s": time.thread_time() - started}))


if __name__ == "__main__":
    main()
