"""Rewrites one MCAP file in every layout the official Python writer (`mcap.writer.Writer`) can
produce, for tests/layouts.rs: each option alone, and every combination with the summary's
repetition of schemas and channels off.

Usage: make_layouts.py SOURCE.mcap OUT_DIR

The messages (topic, schema, channel, log and publish time, sequence, payload bytes) are read back
with the official reader and written again unchanged, in log-time order, schemas and channels
registered when their first message comes (so, chunked, they are spread over the chunks that
first use them). Prints JSON on stdout: the layouts written (file name and the writer options),
and, per topic, what the official reader found in SOURCE (log times and payload digests).
"""

import hashlib
import itertools
import json
import os
import sys

from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

KIB = 1024
MIB = 1024 * KIB

COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}

# The writer's defaults (as mcap 1.6.0 has them), and how each layout departs from them.
DEFAULTS = {
    "chunked": True,
    "compression": "zstd",
    "chunk_size": MIB,
    "chunk_index": True,
    "message_index": True,
    "statistics": True,
    "summary_offsets": True,
    "repeat_schemas": True,
    "repeat_channels": True,
    "crcs": True,
    "data_crcs": False,
    # Not writer options: attachment and metadata records written between chunks, and all schemas
    # and channels registered before the first message rather than on first use.
    "attachments_and_metadata": False,
    "declare_upfront": False,
}


def read_source(path):
    """The messages of `path` as the official reader yields them in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        messages = [
            (schema, channel, message)
            for schema, channel, message in reader.iter_messages(log_time_order=True)
        ]
    return header, messages


def layouts():
    """(name, options) of every layout: the defaults, each option alone, then the combinations."""
    out = [("defaults", {})]
    alone = [
        ("unchunked", {"chunked": False}),
        ("compression-none", {"compression": "none"}),
        ("compression-lz4", {"compression": "lz4"}),
        ("no-chunk-index", {"chunk_index": False}),
        ("no-message-index", {"message_index": False}),
        ("no-indexes", {"chunk_index": False, "message_index": False}),
        ("no-statistics", {"statistics": False}),
        ("no-summary-offsets", {"summary_offsets": False}),
        ("no-repeat-schemas", {"repeat_schemas": False}),
        ("no-repeat-channels", {"repeat_channels": False}),
        ("no-repeat", {"repeat_schemas": False, "repeat_channels": False}),
        ("no-crcs", {"crcs": False}),
        ("data-crcs", {"data_crcs": True}),
        ("attachments-metadata", {"attachments_and_metadata": True}),
        ("declare-upfront", {"declare_upfront": True}),
        ("chunk-1b", {"chunk_size": 1}),
        ("chunk-4kib", {"chunk_size": 4 * KIB}),
        ("chunk-64kib", {"chunk_size": 64 * KIB}),
        ("unchunked-no-summary-repeat", {"chunked": False, "repeat_schemas": False, "repeat_channels": False}),
        ("no-repeat-schemas-no-message-index", {"repeat_schemas": False, "message_index": False}),
        ("no-repeat-channels-chunk-1b", {"repeat_channels": False, "chunk_size": 1}),
    ]
    out += alone
    # Every combination with the summary repeating neither schemas nor channels. Chunk size, CRCs
    # and the records between chunks are spread over the product so that each of their values
    # meets every compression and index setting: chunk size by (statistics, summary offsets),
    # CRCs and attachments by the parity of two other switches.
    chunk_sizes = [1, 4 * KIB, 64 * KIB, MIB]
    for compression, chunk_index, message_index, statistics, offsets in itertools.product(
        COMPRESSIONS, [True, False], [True, False], [True, False], [True, False]
    ):
        options = {
            "repeat_schemas": False,
            "repeat_channels": False,
            "compression": compression,
            "chunk_index": chunk_index,
            "message_index": message_index,
            "statistics": statistics,
            "summary_offsets": offsets,
            "chunk_size": chunk_sizes[2 * statistics + offsets],
            "crcs": chunk_index == statistics,
            "attachments_and_metadata": message_index != offsets,
        }
        name = "norepeat-{}-{}-{}-{}-{}-{}{}{}".format(
            compression,
            "cidx" if chunk_index else "nocidx",
            "midx" if message_index else "nomidx",
            "stats" if statistics else "nostats",
            "offs" if offsets else "nooffs",
            options["chunk_size"],
            "" if options["crcs"] else "-nocrc",
            "-att" if options["attachments_and_metadata"] else "",
        )
        out.append((name, options))
    for statistics, offsets, crcs in itertools.product([True, False], repeat=3):
        options = {
            "chunked": False,
            "repeat_schemas": False,
            "repeat_channels": False,
            "statistics": statistics,
            "summary_offsets": offsets,
            "crcs": crcs,
            "attachments_and_metadata": statistics != offsets,
        }
        name = "norepeat-unchunked-{}-{}{}{}".format(
            "stats" if statistics else "nostats",
            "offs" if offsets else "nooffs",
            "" if crcs else "-nocrc",
            "-att" if options["attachments_and_metadata"] else "",
        )
        out.append((name, options))
    return [(name, {**DEFAULTS, **options}) for name, options in out]


def write_layout(path, header, messages, o):
    index_types = IndexType.ATTACHMENT | IndexType.METADATA
    if o["chunk_index"]:
        index_types |= IndexType.CHUNK
    if o["message_index"]:
        index_types |= IndexType.MESSAGE
    with open(path, "wb") as f:
        w = Writer(
            f,
            chunk_size=o["chunk_size"],
            compression=COMPRESSIONS[o["compression"]],
            index_types=index_types,
            repeat_channels=o["repeat_channels"],
            repeat_schemas=o["repeat_schemas"],
            use_chunking=o["chunked"],
            use_statistics=o["statistics"],
            use_summary_offsets=o["summary_offsets"],
            enable_crcs=o["crcs"],
            enable_data_crcs=o["data_crcs"],
        )
        w.start(profile=header.profile, library=header.library)
        schema_ids, channel_ids = {}, {}

        def declare(schema, channel):
            if channel.id in channel_ids:
                return channel_ids[channel.id]
            schema_id = 0
            if schema is not None:
                if schema.id not in schema_ids:
                    schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                schema_id = schema_ids[schema.id]
            channel_ids[channel.id] = w.register_channel(
                channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
            )
            return channel_ids[channel.id]

        if o["declare_upfront"]:
            for schema, channel, _ in messages:
                declare(schema, channel)
        for i, (schema, channel, message) in enumerate(messages):
            if o["attachments_and_metadata"] and i % 97 == 50:
                w.add_attachment(
                    create_time=message.log_time,
                    log_time=message.log_time,
                    name=f"note-{i}.txt",
                    media_type="text/plain",
                    data=f"attachment before message {i}".encode(),
                )
                w.add_metadata(f"marker-{i}", {"before_message": str(i)})
            w.add_message(
                declare(schema, channel),
                log_time=message.log_time,
                data=message.data,
                publish_time=message.publish_time,
                sequence=message.sequence,
            )
        w.finish()


def stream_topics(path):
    """(topic, log time, payload digest) of every message of `path`, read by the official
    streaming reader with CRCs checked: the layout is a valid file holding the source's messages
    (the official *seeking* reader looks channels up in the summary only, so it cannot be used)."""
    channels, out = {}, []
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                out.append((channels[record.channel_id], record.log_time, hashlib.sha256(record.data).hexdigest()))
    return sorted(out)


def main():
    source, out_dir = sys.argv[1], sys.argv[2]
    header, messages = read_source(source)
    topics = {}
    for _, channel, message in messages:
        t = topics.setdefault(channel.topic, {"log_times_ns": [], "sha256": []})
        t["log_times_ns"].append(message.log_time)
        t["sha256"].append(hashlib.sha256(message.data).hexdigest())
    expected = sorted(
        (topic, t, digest)
        for topic, v in topics.items()
        for t, digest in zip(v["log_times_ns"], v["sha256"])
    )
    os.makedirs(out_dir, exist_ok=True)
    written = []
    for name, options in layouts():
        file = f"{name}.mcap"
        write_layout(os.path.join(out_dir, file), header, messages, options)
        if stream_topics(os.path.join(out_dir, file)) != expected:
            sys.exit(f"{file}: the official streaming reader does not read the source's messages back")
        written.append({"name": name, "file": file, "options": options})
    json.dump({"layouts": written, "topics": topics}, sys.stdout)


if __name__ == "__main__":
    main()
