"""Identifying content in an MCAP file, with the official Python writer and reader.

    python tests/python/private_records.py add IN.mcap OUT.mcap
        copies IN (schemas, channels, messages as recorded) and adds what a de-identified clip must
        not keep: a metadata record (the patient and operator), an attachment (a consent form) and
        a channel outside the profile (the operator's notes, JSON); the image channel gets the
        channel metadata a ROS 2 bag carries (its QoS), which a clip keeps, and a device serial;
        the header's library names the hospital's recorder; every ROS 2 payload's `frame_id` and
        every annotation's clip id are private values (re-encoded by mcap-ros2-support's own
        serialiser, `json`).
    python tests/python/private_records.py list F.mcap
        prints {"metadata": [names], "attachments": [names], "topics": {topic: count},
        "channels": [topics], "schemas": [names], "channel_metadata": {topic: {key: value}}} as
        JSON, read record by record (not through the summary, so records the summary omits count
        too); `channels` and `schemas` are those of the Channel and Schema records (a channel
        declared without a message is listed), `topics` those of the messages.
    python tests/python/private_records.py private
        prints the identifying strings `add` writes, as JSON: {"copied": [...], "header": [...]}:
        those a clip without --deidentify copies (the private topic, its schema's name, the
        metadata records' names and values, the attachment's name, media type and content, the
        notes' text, the device serial, the frame id, the clip id) and the header's library (which
        no clip copies: a clip names its own writer).
    python tests/python/private_records.py search F.mcap STRING...
        reads every record of F with the official reader, chunks decompressed (header, schemas,
        channels, messages, metadata, attachments, the summary's indexes and statistics, footer),
        and prints {"records": {record type: count}, "hits": [[string, record type, field]]}:
        every field (text, bytes, map keys and values) of every record holding one of STRINGs.
"""

import dataclasses

import json
import sys

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

NOTES_TOPIC = "/operator/notes"
IMAGE_TOPIC = "/endoscope/image/compressed"
IMAGE_QOS = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n"
NOTES_SCHEMA = "operator.Note"
NOTES_TEXT = "patient Jane Doe, note"
METADATA = {"patient": {"name": "Jane Doe", "mrn": "123-456"}, "operator": {"surgeon": "Dr. Example"}}
ATTACHMENT = {"name": "consent.pdf", "media_type": "application/pdf",
              "data": b"%PDF-1.4 signed by Jane Doe"}
DEVICE_SERIAL = {"device_serial": "CV-190 SN 7734921"}
LIBRARY = "St. Example Hospital OR 3 recorder"
FRAME_ID = "scope SN 0451-8812"
CLIP_ID = "video_20251206_054640/clip_0012"


def private_payload(schema, channel, data, ros2, encoders):
    """The payload with the private frame id (ROS 2) or clip id (annotations) written into it."""
    if channel.message_encoding == "cdr":
        message = ros2.decoder_for("cdr", schema)(data)
        target = message.header if hasattr(message, "header") else message
        target.frame_id = FRAME_ID
        if schema.id not in encoders:
            encoders[schema.id] = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
        return encoders[schema.id](message)
    if schema is not None and schema.name == "esd.DissectionAnnotation":
        annotation = json.loads(data)
        annotation["clip"] = CLIP_ID
        return json.dumps(annotation).encode()
    return data


def add(src, dst):
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        header = reader.get_header()
        writer = Writer(f_out)
        writer.start(profile=header.profile, library=LIBRARY)
        schema_ids, channel_ids = {}, {}
        ros2, encoders = Ros2DecoderFactory(), {}
        first_ns, last_ns = None, 0
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                metadata = dict(channel.metadata)
                if channel.topic == IMAGE_TOPIC:
                    metadata["offered_qos_profiles"] = IMAGE_QOS
                    metadata.update(DEVICE_SERIAL)
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schema_ids[schema.id] if schema is not None else 0, metadata)
            data = private_payload(schema, channel, message.data, ros2, encoders)
            writer.add_message(channel_ids[channel.id], message.log_time, data, message.publish_time)
            first_ns = message.log_time if first_ns is None else min(first_ns, message.log_time)
            last_ns = max(last_ns, message.log_time)
        notes_schema = writer.register_schema(
            NOTES_SCHEMA, "jsonschema",
            json.dumps({"type": "object", "properties": {"text": {"type": "string"}}}).encode())
        notes = writer.register_channel(NOTES_TOPIC, "json", notes_schema)
        for i in range(5):
            t = first_ns + (last_ns - first_ns) * i // 4
            writer.add_message(notes, t, json.dumps({"text": f"{NOTES_TEXT} {i}"}).encode(), t)
        for name, values in METADATA.items():
            writer.add_metadata(name, values)
        writer.add_attachment(create_time=0, log_time=0, **ATTACHMENT)
        writer.finish()


def list_records(path):
    metadata, attachments, topics, channel_metadata = [], [], {}, {}
    channels, schemas = set(), set()
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Metadata):
                metadata.append(record.name)
            elif isinstance(record, Attachment):
                attachments.append(record.name)
            elif isinstance(record, Channel):
                channels.add(record.topic)
            elif isinstance(record, Schema):
                schemas.add(record.name)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, _message in reader.iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            channel_metadata[channel.topic] = dict(channel.metadata)
    print(json.dumps({"metadata": metadata, "attachments": attachments, "topics": topics,
                      "channels": sorted(channels), "schemas": sorted(schemas),
                      "channel_metadata": channel_metadata}))


def private_strings():
    strings = [NOTES_TOPIC, NOTES_SCHEMA, NOTES_TEXT, ATTACHMENT["name"], ATTACHMENT["media_type"],
               ATTACHMENT["data"].decode()]
    for name, values in METADATA.items():
        strings.append(name)
        strings.extend(values.values())
    strings.extend([*DEVICE_SERIAL.values(), FRAME_ID, CLIP_ID])
    return {"copied": strings, "header": [LIBRARY]}


def field_bytes(value):
    """The text and bytes a record's field holds (a map's keys and values, a list's items)."""
    if isinstance(value, str):
        yield value.encode()
    elif isinstance(value, (bytes, bytearray, memoryview)):
        yield bytes(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from field_bytes(k)
            yield from field_bytes(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from field_bytes(v)


def search(path, strings):
    records, hits = {}, []
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            kind = type(record).__name__
            records[kind] = records.get(kind, 0) + 1
            for field in dataclasses.fields(record):
                held = list(field_bytes(getattr(record, field.name)))
                for s in strings:
                    if any(s.encode() in b for b in held):
                        hits.append([s, kind, field.name])
    print(json.dumps({"records": records, "hits": hits}))


if __name__ == "__main__":
    if sys.argv[1] == "add":
        add(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "list":
        list_records(sys.argv[2])
    elif sys.argv[1] == "private":
        print(json.dumps(private_strings()))
    elif sys.argv[1] == "search":
        search(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(f"unknown command {sys.argv[1]!r}")
