"""Reads back what a recording opens on and what a catalog lists of it, with the official
rerun-sdk: the blueprint's views (class, name, origin, contents, visual bounds) and the recording's
properties.

    python tests/python/rrd_layout.py OUT.rrd

Prints JSON: {"recording_id", "views": [{"id", "class", "name", "origin", "contents", "bounds"}],
"properties": {group: {field: value}}} — a one-element list is given as its element; a view's
`bounds` is [[x0, x1], [y0, y1]] or null.
"""

import json
import sys

import rerun.experimental as rx


def rows(chunks):
    for c in chunks:
        for row in c.to_record_batch().to_pylist():
            yield str(c.entity_path), row


def main():
    reader = rx.RrdReader(sys.argv[1])
    blueprints = reader.blueprints()
    if len(blueprints) != 1:
        sys.exit(f"expected one blueprint, found {len(blueprints)}")
    views, contents, bounds = {}, {}, {}
    for path, row in rows(reader.stream(store=blueprints[0]).to_chunks()):
        parts = path.strip("/").split("/")
        if parts[0] != "view" or len(parts) < 2:
            continue
        vid = parts[1]
        if len(parts) == 2 and "ViewBlueprint:class_identifier" in row:
            views[vid] = {
                "id": vid,
                "class": row["ViewBlueprint:class_identifier"][0],
                "name": (row.get("ViewBlueprint:display_name") or [None])[0],
                "origin": (row.get("ViewBlueprint:space_origin") or [None])[0],
            }
        elif parts[2:] == ["ViewContents"]:
            contents[vid] = row["ViewContents:query"]
        elif parts[2:] == ["VisualBounds2D"]:
            r = row["VisualBounds2D:range"][0]
            bounds[vid] = [list(r["x_range"]), list(r["y_range"])]
    out_views = []
    for vid, v in views.items():
        v["contents"] = contents.get(vid, [])
        v["bounds"] = bounds.get(vid)
        out_views.append(v)

    properties = {}
    for path, row in rows(reader.stream().to_chunks()):
        if not path.startswith("/__properties/"):
            continue
        group = properties.setdefault(path[len("/__properties/"):], {})
        for k, v in row.items():
            if k.startswith("rerun.controls") or v is None:
                continue
            field = k.split(":", 1)[-1]
            group[field] = v[0] if isinstance(v, list) and len(v) == 1 else v
    recordings = reader.recordings()
    if len(recordings) != 1:
        sys.exit(f"expected one recording, found {len(recordings)}")
    json.dump(
        {"recording_id": recordings[0].recording_id, "views": out_views, "properties": properties},
        sys.stdout,
        default=str,
    )


if __name__ == "__main__":
    main()
