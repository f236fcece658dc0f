"""Every time and every string of an .rrd, read with the official rerun-sdk: what a de-identified
replay's recording must hold no date or private string in (the .rrd side of deid_check.py).

    python tests/python/rrd_deid_check.py OUT.rrd

Reads every chunk of every store of OUT (the recording's and the blueprint's) and prints as JSON:

    {"stores": n, "chunks": n,
     "times": {column: [min_ns, max_ns, count]},  # every timestamp: the index columns of
                                                  # timestamp type (`capture_time`, the SDK's
                                                  # `log_time`) and every `Timestamp` component
                                                  # (`RecordingInfo:start_time`)
     "strings": [every distinct string: of every string column at any depth of lists and
                 structs, the entity paths, the stores' ids]}

Exit 0, or 2 for a file the SDK cannot read.
"""

import json
import sys

import pyarrow as pa


def strings_of(array, out):
    """Adds every string value of an Arrow array, at any depth of lists and structs, to `out`."""
    t = array.type
    if pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_string_view(t):
        out.update(v for v in array.to_pylist() if v is not None)
    elif pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        strings_of(array.flatten(), out)
    elif pa.types.is_struct(t):
        for i in range(t.num_fields):
            strings_of(array.field(i), out)
    elif pa.types.is_dictionary(t):
        strings_of(array.dictionary, out)
    elif pa.types.is_union(t):
        for i in range(t.num_fields):
            strings_of(array.field(i), out)


def timestamps_of(array, component_type=b""):
    """The timestamp values (ns) of an Arrow array, at any depth of lists and structs: those of
    timestamp type and those of Rerun's `Timestamp` component (int64 ns since the epoch)."""
    t = array.type
    if component_type == b"rerun.components.Timestamp" and pa.types.is_integer(t):
        return [v for v in array.to_pylist() if v is not None]
    if pa.types.is_timestamp(t):
        return [v for v in array.cast(pa.timestamp("ns")).cast(pa.int64()).to_pylist() if v is not None]
    if pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        return timestamps_of(array.flatten(), component_type)
    if pa.types.is_struct(t):
        return [v for i in range(t.num_fields) for v in timestamps_of(array.field(i), component_type)]
    return []


def main():
    from rerun.experimental import RrdReader

    path = sys.argv[1]
    try:
        reader = RrdReader(path)
        stores = list(reader.recordings()) + list(reader.blueprints())
    except Exception as e:  # noqa: BLE001 - any load failure is the answer
        print(f"rrd_deid_check: cannot read {path}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    times, strings, chunks = {}, set(), 0
    for store in stores:
        strings.update(str(getattr(store, a)) for a in ("application_id", "recording_id") if hasattr(store, a))
        for c in reader.stream(store=store):
            chunks += 1
            strings.add(c.entity_path)
            batch = c.to_record_batch()
            for field, column in zip(batch.schema, batch.columns):
                name = field.name
                strings_of(column, strings)
                values = timestamps_of(column, (field.metadata or {}).get(b"rerun:component_type", b""))
                if values:
                    lo, hi, n = times.get(name, [min(values), max(values), 0])
                    times[name] = [min(lo, min(values)), max(hi, max(values)), n + len(values)]
    print(json.dumps({"stores": len(stores), "chunks": chunks, "times": times, "strings": sorted(strings)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
