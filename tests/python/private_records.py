"""Identifying content in an MCAP file, with the official Python writer and reader.

    python tests/python/private_records.py add IN.mcap OUT.mcap
        copies IN (schemas, channels, messages as recorded) and adds what a de-identified clip must
        not keep: a metadata record (the patient and operator), an attachment (a consent form) and
        a channel outside the profile (the operator's notes, JSON); the image channel gets the
        channel metadata a ROS 2 bag carries (its QoS), which a clip keeps.
    python tests/python/private_records.py list F.mcap
        prints {"metadata": [names], "attachments": [names], "topics": {topic: count},
        "channel_metadata": {topic: {key: value}}} as JSON,
        read record by record (not through the summary, so records the summary omits count too).
"""

import json
import sys

from mcap.reader import make_reader
from mcap.records import Attachment, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

NOTES_TOPIC = "/operator/notes"
IMAGE_TOPIC = "/endoscope/image/compressed"
IMAGE_QOS = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n"


def add(src, dst):
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        header = reader.get_header()
        writer = Writer(f_out)
        writer.start(profile=header.profile, library="private_records.py")
        schema_ids, channel_ids = {}, {}
        first_ns, last_ns = None, 0
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                metadata = dict(channel.metadata)
                if channel.topic == IMAGE_TOPIC:
                    metadata["offered_qos_profiles"] = IMAGE_QOS
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schema_ids[schema.id] if schema is not None else 0, metadata)
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
            first_ns = message.log_time if first_ns is None else min(first_ns, message.log_time)
            last_ns = max(last_ns, message.log_time)
        notes_schema = writer.register_schema(
            "operator.Note", "jsonschema",
            json.dumps({"type": "object", "properties": {"text": {"type": "string"}}}).encode())
        notes = writer.register_channel(NOTES_TOPIC, "json", notes_schema)
        for i in range(5):
            t = first_ns + (last_ns - first_ns) * i // 4
            writer.add_message(notes, t, json.dumps({"text": f"patient Jane Doe, note {i}"}).encode(), t)
        writer.add_metadata("patient", {"name": "Jane Doe", "mrn": "123-456"})
        writer.add_metadata("operator", {"surgeon": "Dr. Example"})
        writer.add_attachment(create_time=0, log_time=0, name="consent.pdf",
                              media_type="application/pdf", data=b"%PDF-1.4 signed by Jane Doe")
        writer.finish()


def list_records(path):
    metadata, attachments, topics, channel_metadata = [], [], {}, {}
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Metadata):
                metadata.append(record.name)
            elif isinstance(record, Attachment):
                attachments.append(record.name)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, _message in reader.iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            channel_metadata[channel.topic] = dict(channel.metadata)
    print(json.dumps({"metadata": metadata, "attachments": attachments, "topics": topics,
                      "channel_metadata": channel_metadata}))


if __name__ == "__main__":
    if sys.argv[1] == "add":
        add(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "list":
        list_records(sys.argv[2])
    else:
        sys.exit(f"unknown command {sys.argv[1]!r}")
