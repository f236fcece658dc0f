"""An .rrd holding a static `VideoStream` of a codec, written by the official rerun-sdk: what
`esd-replay serve` is given when a replay for the native viewer kept a recording's video (e.g.
H.265) as recorded.

    python tests/python/write_video_rrd.py OUT.rrd --codec H265 [--entity endoscope/image]

The stream has no samples: `serve` looks only at the codec.
"""

import argparse

import rerun as rr


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("--codec", required=True, choices=[c.name for c in rr.VideoCodec])
    ap.add_argument("--entity", default="endoscope/image")
    args = ap.parse_args()
    rec = rr.RecordingStream("esd-replay")
    rec.save(args.out)
    rec.log(args.entity, rr.VideoStream(codec=rr.VideoCodec[args.codec]), static=True)
    rec.flush()
    rec.disconnect()


if __name__ == "__main__":
    main()
