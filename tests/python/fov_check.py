"""The frames of an MCAP file outside and inside a field of view, decoded with PIL (JPEG, PNG) and
PyAV (H.264), read with the official mcap readers and decoders; or those of an .rrd's endoscope
view (`endoscope/image`: its EncodedImage rows or VideoStream samples on the `frame` timeline),
read with the official rerun-sdk.

    python tests/python/fov_check.py F.mcap|F.rrd FOV.json EDGE_PX BAND_PX

FOV.json: the field of view as `synth --json` gives it (`field_of_view`: a circle `cx_px`,
`cy_px`, `radius_px` or a rounded rectangle `left_px`, `top_px`, `right_px`, `bottom_px`,
`corner_radius_px`; a pixel's centre at i + 0.5). Prints as JSON:

    {"frames": n, "size": [w, h],
     "outside_far_max": the largest channel value of any pixel more than BAND_PX outside,
     "outside_far_nonzero": how many such pixel values are not 0,
     "outside_near_max": the largest of the pixels outside by EDGE_PX to BAND_PX (those nearer
                         are the edge's own: anti-aliased, or kept by a field of view found a
                         pixel larger),
     "outside_bright_frames": frames with a pixel above 128 outside by more than BAND_PX,
     "inside_mean": the mean value inside (by more than BAND_PX),
     "frame_times_s": log times (s) of every frame,
     "frame_max": the largest value of each frame (0: black), in the same order,
     "jpeg_quantization": PIL's quantisation tables of the first JPEG frame (zigzag order),
     "log_times_s": {topic: [log time (s) of each message]}}
"""

import io
import json
import sys

import av
import numpy as np
from PIL import Image
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory


def outside_px(fov, w, h):
    """How far each pixel's centre lies outside the field of view (negative inside)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    if fov["shape"] == "circle":
        return np.hypot(x - fov["cx_px"], y - fov["cy_px"]) - fov["radius_px"]
    r = fov["corner_radius_px"]
    cx, cy = (fov["left_px"] + fov["right_px"]) / 2, (fov["top_px"] + fov["bottom_px"]) / 2
    hx, hy = (fov["right_px"] - fov["left_px"]) / 2 - r, (fov["bottom_px"] - fov["top_px"]) / 2 - r
    qx, qy = np.abs(x - cx) - hx, np.abs(y - cy) - hy
    return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0) - r


def payload_of(schema, message):
    """(format, bytes) of an image message decoded by the official decoders (protobuf objects,
    ROS 2 objects, JSON dicts)."""
    if isinstance(message, dict):
        import base64

        return message.get("format", ""), base64.b64decode(message["data"])
    return message.format, bytes(message.data)


def mcap_frames(path, log_times):
    """(log time s, is video, format, bytes) of the image and video messages of an MCAP file, in
    file order; every message's log time is added to `log_times` (topic -> [s]) too."""
    frames = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory(), Ros2DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            log_times.setdefault(channel.topic, []).append(message.log_time / 1e9)
            if "Image" not in schema.name and "Video" not in schema.name:
                continue
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                decoded = next(
                    d
                    for d in [
                        factory.decoder_for(channel.message_encoding, schema)
                        for factory in (ProtobufDecoderFactory(), Ros2DecoderFactory())
                    ]
                    if d is not None
                )(message.data)
            fmt, data = payload_of(schema.name, decoded)
            frames.append((message.log_time / 1e9, "Video" in schema.name, fmt, data))
    return frames


def rrd_frames(path):
    """(time s, is video, format, bytes) of the endoscope view's rows of an .rrd on the `frame`
    timeline (the `worst` timeline's copies have no frame), in frame order; `capture_time` as the
    time."""
    import pyarrow as pa
    from rerun.experimental import RrdReader

    rows = []
    for c in RrdReader(path).stream():
        if c.entity_path.lstrip("/") != "endoscope/image" or c.is_static:
            continue
        batch = c.to_record_batch()
        names = batch.schema.names
        if "frame" not in names:
            continue
        blob_column = next((n for n in ("EncodedImage:blob", "VideoStream:sample") if n in names), None)
        if blob_column is None:
            continue
        times = batch.column("capture_time").cast(pa.int64()).to_pylist()
        for frame, t, cell in zip(batch.column("frame").to_pylist(), times, batch.column(blob_column)):
            values = cell.values
            if frame is None or values is None or len(values) == 0:
                continue
            data = values[0].values.to_numpy(zero_copy_only=False).tobytes()
            rows.append((frame, t / 1e9, blob_column.startswith("VideoStream"), "", data))
    rows.sort(key=lambda r: r[0])
    return [r[1:] for r in rows]


def main():
    path, fov_path = sys.argv[1], sys.argv[2]
    edge, band = float(sys.argv[3]), float(sys.argv[4])
    fov = json.load(open(fov_path))
    fov = fov.get("field_of_view", fov)
    log_times = {}
    frames = rrd_frames(path) if path.endswith(".rrd") else mcap_frames(path, log_times)
    pictures, quantization = [], None
    codec = None
    for t, video, fmt, data in frames:
        if video:
            codec = codec or av.CodecContext.create("h264", "r")
            for frame in codec.decode(av.Packet(data)):
                pictures.append((t, frame.to_ndarray(format="rgb24")))
        else:
            image = Image.open(io.BytesIO(data))
            if quantization is None and image.format == "JPEG":
                quantization = {str(k): list(v) for k, v in image.quantization.items()}
            pictures.append((t, np.asarray(image.convert("RGB"))))
    if codec is not None:
        for frame in codec.decode(None):
            pictures.append((None, frame.to_ndarray(format="rgb24")))
    h, w = pictures[0][1].shape[:2]
    d = outside_px(fov, w, h)
    far, near, inside = d > band, (d > edge) & (d <= band), d < -band
    report = {
        "frames": len(pictures),
        "size": [w, h],
        "outside_far_max": 0,
        "outside_far_nonzero": 0,
        "outside_near_max": 0,
        "outside_bright_frames": 0,
        "inside_mean": 0.0,
        "frame_max": [],
        "frame_times_s": [t for t, _, _, _ in frames],
        "jpeg_quantization": quantization,
        "log_times_s": log_times,
    }
    # (H.264 pictures come out in presentation order, one for each sample of a stream without
    # B-frames: `frame_max` is in the order of `frame_times_s`)
    for _, rgb in pictures:
        report["outside_far_max"] = max(report["outside_far_max"], int(rgb[far].max(initial=0)))
        report["outside_far_nonzero"] += int((rgb[far] != 0).sum())
        report["outside_near_max"] = max(report["outside_near_max"], int(rgb[near].max(initial=0)))
        report["outside_bright_frames"] += int((rgb[far] > 128).any())
        report["inside_mean"] += float(rgb[inside].mean()) / len(pictures)
        report["frame_max"].append(int(rgb.max()))
    print(json.dumps(report))


if __name__ == "__main__":
    main()
