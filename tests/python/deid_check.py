"""Every time and every string of an MCAP file, read with the official readers and decoders.

    python tests/python/deid_check.py F.mcap

Reads every record of F with the official reader (`mcap`'s StreamReader, chunks decompressed) and
decodes every message payload with the official decoders: `mcap-protobuf-support` (protobuf),
`mcap-ros2-support` (ROS 2 CDR), `rosbags` (ROS 1, from the channel's own `ros1msg` schema) and
`json`. Prints as JSON:

    {"library": header library, "profile": header profile,
     "times": {field: [min_ns, max_ns, count]},   # every time of every record and payload
     "strings": {field: [distinct values]},       # every string field of every payload
     "channel_metadata": {topic: {key: value}}, "messages": n, "errors": [...]}

A field is `Record.field` for record fields (`Message.log_time`, `Chunk.message_start_time`,
`Statistics.message_end_time`, ...) and `schema:path` for payload fields (`sensor_msgs/msg/
Image:header.stamp`). A time in a payload is any `builtin_interfaces/Time`-shaped value (`sec` with
`nanosec`/`nsec`, protobuf's `google.protobuf.Timestamp`, ROS 1 `time`) or an integer field named
`*_ns`: the walk is generic, so a time field the tests do not name is found too.
"""

import json
import sys

from mcap.reader import make_reader
from mcap.records import Attachment, AttachmentIndex, Chunk, ChunkIndex, Message, MessageIndex, Statistics
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

RECORD_TIMES = {
    Message: ["log_time", "publish_time"],
    Chunk: ["message_start_time", "message_end_time"],
    ChunkIndex: ["message_start_time", "message_end_time"],
    Statistics: ["message_start_time", "message_end_time"],
    Attachment: ["log_time", "create_time"],
    AttachmentIndex: ["log_time", "create_time"],
}


class Found:
    def __init__(self):
        self.times, self.strings = {}, {}

    def time(self, field, ns):
        lo, hi, n = self.times.get(field, [ns, ns, 0])
        self.times[field] = [min(lo, ns), max(hi, ns), n + 1]

    def string(self, field, value):
        self.strings.setdefault(field, set()).add(value)


def fields_of(obj):
    """(name, value) of a decoded object: a protobuf message, a ROS 2 or rosbags message, a dict."""
    if isinstance(obj, dict):
        return list(obj.items())
    if hasattr(obj, "ListFields"):
        return [(f.name, v) for f, v in obj.ListFields()]
    if hasattr(obj, "__slots__"):
        return [(n, getattr(obj, n)) for n in obj.__slots__ if not n.startswith("_")]
    if hasattr(obj, "__dict__"):
        return [(n, v) for n, v in vars(obj).items() if not n.startswith("_")]
    return []


def as_time_ns(obj):
    names = dict(fields_of(obj)) if not isinstance(obj, (str, bytes, int, float, list, tuple)) else {}
    if hasattr(obj, "DESCRIPTOR") and obj.DESCRIPTOR.full_name == "google.protobuf.Timestamp":
        return obj.seconds * 1_000_000_000 + obj.nanos
    if "sec" in names and ("nanosec" in names or "nsec" in names):
        return int(names["sec"]) * 1_000_000_000 + int(names.get("nanosec", names.get("nsec")))
    if "secs" in names and "nsecs" in names:
        return int(names["secs"]) * 1_000_000_000 + int(names["nsecs"])
    return None


def walk(found, obj, path):
    if isinstance(obj, str):
        found.string(path, obj)
        return
    if isinstance(obj, (bytes, bytearray, memoryview, int, float, bool)) or obj is None:
        return
    if isinstance(obj, (list, tuple)) or type(obj).__name__ in ("RepeatedCompositeContainer", "RepeatedScalarContainer", "ndarray"):
        for item in obj:
            walk(found, item, path + "[]")
        return
    t = as_time_ns(obj)
    if t is not None:
        found.time(path, t)
        return
    for name, value in fields_of(obj):
        sub = f"{path}{name}" if path.endswith(":") else f"{path}.{name}"
        if name.endswith("_ns") and isinstance(value, int):
            found.time(sub, value)
        elif name == "data" and isinstance(value, str):
            pass  # (a JSON payload's bytes, base64)
        else:
            walk(found, value, sub)


def ros1_decoder(schema):
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode(), schema.name))
    package, _, name = schema.name.partition("/")
    typename = schema.name if "/msg/" in schema.name else f"{package}/msg/{name}"
    return lambda data: store.deserialize_ros1(data, typename)


def main(path):
    found, errors = Found(), []
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            for field in RECORD_TIMES.get(type(record), []):
                found.time(f"{type(record).__name__}.{field}", getattr(record, field))
            if isinstance(record, MessageIndex):
                for t, _offset in record.records:
                    found.time("MessageIndex.records", t)
    factories = [ProtobufDecoderFactory(), Ros2DecoderFactory()]
    decoders, channel_metadata, messages = {}, {}, 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            messages += 1
            channel_metadata[channel.topic] = dict(channel.metadata)
            try:
                if channel.message_encoding == "json":
                    decoded = json.loads(message.data)
                else:
                    if channel.id not in decoders:
                        if channel.message_encoding == "ros1":
                            decoders[channel.id] = ros1_decoder(schema)
                        else:
                            made = (fac.decoder_for(channel.message_encoding, schema) for fac in factories)
                            decoders[channel.id] = next((d for d in made if d is not None), None)
                    if decoders[channel.id] is None:
                        raise ValueError("no official decoder")
                    decoded = decoders[channel.id](message.data)
                walk(found, decoded, f"{schema.name}:")
            except Exception as e:  # reported; the test fails on it
                errors.append(f"{channel.topic} at {message.log_time}: {e!r}")
    json.dump({"library": header.library, "profile": header.profile,
               "times": found.times,
               "strings": {k: sorted(v) for k, v in found.strings.items()},
               "channel_metadata": channel_metadata, "messages": messages,
               "errors": errors}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
