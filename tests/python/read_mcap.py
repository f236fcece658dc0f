"""Reads an MCAP file with the official Python reader and decoders and prints its content as JSON.

    python tests/python/read_mcap.py REC.mcap

Output: {"profile", "topics": {topic: {"schema", "schema_encoding", "message_encoding", "count",
"errors", "messages": [normalised message, ...]}}}. Images and video samples are reduced to their
format, size in bytes and sha256, so the output stays small; every other field is kept.
"""

import base64
import hashlib
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory


def stamp_ns(sec, nsec):
    return int(sec) * 1_000_000_000 + int(nsec)


def image_digest(data):
    return {"bytes": len(data), "sha256": hashlib.sha256(bytes(data)).hexdigest()}


def from_protobuf(schema, m):
    if schema == "foxglove.CompressedImage":
        return {"stamp_ns": stamp_ns(m.timestamp.seconds, m.timestamp.nanos), "frame_id": m.frame_id,
                "format": m.format, **image_digest(m.data)}
    if schema == "foxglove.CompressedVideo":
        return {"stamp_ns": stamp_ns(m.timestamp.seconds, m.timestamp.nanos), "frame_id": m.frame_id,
                "format": m.format, **image_digest(m.data)}
    if schema == "foxglove.RawImage":
        return {"stamp_ns": stamp_ns(m.timestamp.seconds, m.timestamp.nanos), "frame_id": m.frame_id,
                "width": m.width, "height": m.height, "encoding": m.encoding, "step": m.step, **image_digest(m.data)}
    if schema == "foxglove.PoseInFrame":
        p, q = m.pose.position, m.pose.orientation
        return {"stamp_ns": stamp_ns(m.timestamp.seconds, m.timestamp.nanos), "frame_id": m.frame_id,
                "position": [p.x, p.y, p.z], "orientation": [q.x, q.y, q.z, q.w]}
    if schema == "foxglove.CameraCalibration":
        return {"stamp_ns": stamp_ns(m.timestamp.seconds, m.timestamp.nanos), "frame_id": m.frame_id,
                "width": m.width, "height": m.height, "distortion_model": m.distortion_model,
                "D": list(m.D), "K": list(m.K), "R": list(m.R), "P": list(m.P)}
    raise ValueError(f"unexpected protobuf schema {schema}")


def from_ros2(schema, m):
    if schema == "foxglove_msgs/msg/CompressedVideo":
        return {"stamp_ns": stamp_ns(m.timestamp.sec, m.timestamp.nanosec), "frame_id": m.frame_id,
                "format": m.format, **image_digest(m.data)}
    stamp = stamp_ns(m.header.stamp.sec, m.header.stamp.nanosec)
    if schema == "sensor_msgs/msg/CompressedImage":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "format": m.format, **image_digest(m.data)}
    if schema == "sensor_msgs/msg/Image":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "width": m.width, "height": m.height,
                "encoding": m.encoding, "step": m.step, **image_digest(m.data)}
    if schema == "sensor_msgs/msg/JointState":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "name": list(m.name),
                "position": list(m.position), "velocity": list(m.velocity), "effort": list(m.effort)}
    if schema == "geometry_msgs/msg/PoseStamped":
        p, q = m.pose.position, m.pose.orientation
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id,
                "position": [p.x, p.y, p.z], "orientation": [q.x, q.y, q.z, q.w]}
    if schema == "sensor_msgs/msg/CameraInfo":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "width": m.width, "height": m.height,
                "distortion_model": m.distortion_model,
                "D": list(m.d), "K": list(m.k), "R": list(m.r), "P": list(m.p)}
    raise ValueError(f"unexpected ros2 schema {schema}")


def from_ros1(schema, m):
    """ROS 1 messages as genpy decodes them: `secs`/`nsecs` stamps, `D K R P` matrices."""
    stamp = stamp_ns(m.header.stamp.secs, m.header.stamp.nsecs)
    if schema == "sensor_msgs/CompressedImage":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "format": m.format, **image_digest(m.data)}
    if schema == "sensor_msgs/Image":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "width": m.width, "height": m.height,
                "encoding": m.encoding, "step": m.step, **image_digest(m.data)}
    if schema == "sensor_msgs/JointState":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "name": list(m.name),
                "position": list(m.position), "velocity": list(m.velocity), "effort": list(m.effort)}
    if schema == "geometry_msgs/PoseStamped":
        p, q = m.pose.position, m.pose.orientation
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id,
                "position": [p.x, p.y, p.z], "orientation": [q.x, q.y, q.z, q.w]}
    if schema == "sensor_msgs/CameraInfo":
        return {"stamp_ns": stamp, "frame_id": m.header.frame_id, "width": m.width, "height": m.height,
                "distortion_model": m.distortion_model,
                "D": list(m.D), "K": list(m.K), "R": list(m.R), "P": list(m.P)}
    raise ValueError(f"unexpected ros1 schema {schema}")


def from_json(schema, d):
    if schema == "esd.DissectionAnnotation":
        return d
    if schema == "sensor_msgs/msg/JointState":
        h = d["header"]
        return {"stamp_ns": stamp_ns(h["stamp"]["sec"], h["stamp"]["nanosec"]), "frame_id": h["frame_id"],
                "name": d["name"], "position": d["position"], "velocity": d["velocity"], "effort": d["effort"]}
    t = d["timestamp"]
    stamp = stamp_ns(t["sec"], t["nsec"])
    if schema in ("foxglove.CompressedImage", "foxglove.CompressedVideo"):
        return {"stamp_ns": stamp, "frame_id": d["frame_id"], "format": d["format"],
                **image_digest(base64.b64decode(d["data"]))}
    if schema == "foxglove.PoseInFrame":
        p, q = d["pose"]["position"], d["pose"]["orientation"]
        return {"stamp_ns": stamp, "frame_id": d["frame_id"],
                "position": [p["x"], p["y"], p["z"]], "orientation": [q["x"], q["y"], q["z"], q["w"]]}
    if schema == "foxglove.CameraCalibration":
        return {"stamp_ns": stamp, "frame_id": d["frame_id"], "width": d["width"], "height": d["height"],
                "distortion_model": d["distortion_model"], "D": d["D"], "K": d["K"], "R": d["R"], "P": d["P"]}
    raise ValueError(f"unexpected json schema {schema}")


def main(path):
    topics = {}
    factories = [ProtobufDecoderFactory(), Ros2DecoderFactory(), Ros1DecoderFactory()]
    decoders = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            entry = topics.setdefault(channel.topic, {
                "schema": schema.name, "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding, "count": 0, "errors": [], "messages": []})
            entry["count"] += 1
            try:
                if channel.message_encoding == "json":
                    value = from_json(schema.name, json.loads(message.data))
                else:
                    if channel.id not in decoders:
                        found = (fac.decoder_for(channel.message_encoding, schema) for fac in factories)
                        decoders[channel.id] = next((d for d in found if d is not None), None)
                    decoder = decoders[channel.id]
                    if decoder is None:
                        raise ValueError("no official decoder for this channel")
                    decoded = decoder(message.data)
                    convert = {"protobuf": from_protobuf, "cdr": from_ros2, "ros1": from_ros1}[channel.message_encoding]
                    value = convert(schema.name, decoded)
                value["log_time_ns"] = message.log_time
                entry["messages"].append(value)
            except Exception as e:  # reported; the test fails on it
                entry["errors"].append(f"log time {message.log_time}: {e!r}")
    stats = summary.statistics if summary else None
    json.dump({"profile": profile,
               "summary_message_count": stats.message_count if stats else None,
               "topics": topics}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
