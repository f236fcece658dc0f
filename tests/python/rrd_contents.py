"""What an .rrd holds, read with the official rerun-sdk: per entity the frames of its rows by
archetype, the images' decoded sizes, the transforms' scales, the blueprint's views.

    python tests/python/rrd_contents.py OUT.rrd [--pixels ENTITY ...] [--timeline frame]
        [--save-images DIR]

Prints one JSON object:
* `rows`: entity -> archetype -> the `--timeline` values of its non-static rows that hold data of
  that archetype (`Clear` rows are listed as `Clear`), in file order; rows not on `--timeline`
  are left out (as the viewer shows nothing of them there);
* `static`: the entities with static data;
* `image_sizes`: entity -> time -> [width, height] of every `EncodedImage` (decoded with PIL) or
  `Image` (its format) row;
* `scales`: entity -> frame -> the `Transform3D` scale [x, y, z];
* `pixels`: for each `--pixels` entity, frame -> [mean, standard deviation] of the decoded image's
  RGB values (0..255); with `--save-images DIR`, each of those decoded images is also written as
  `DIR/ENTITY/TIME.png` (RGB; the entity's `/` as `__`), for a comparison pixel by pixel;
* `levels`: entity -> TextLog level -> number of rows;
* `views`: the blueprint's views as [display name, space origin], in file order;
* `timelines`: every index column of the recording.

Exit 0, or 2 for a file the SDK cannot read.
"""

import argparse
import io
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
from PIL import Image


def strip(path):
    return path[1:] if path.startswith("/") else path


def timeline_values(batch, timeline):
    if timeline not in batch.schema.names:
        return [None] * batch.num_rows
    col = batch.column(timeline)
    if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()


def not_null(batch, names):
    mask = np.zeros(batch.num_rows, bool)
    for n in names:
        mask |= ~np.asarray(batch.column(n).is_null().to_numpy(zero_copy_only=False), bool)
    return mask


def blob_bytes(cell):
    """One `EncodedImage:blob` cell (a list of one list of bytes) as bytes."""
    values = cell.values
    if values is None or len(values) == 0:
        return None
    return values[0].values.to_numpy(zero_copy_only=False).tobytes()


def decode_image(batch, i):
    """The encoded image of row `i`, opened with PIL (None without a blob)."""
    blob = blob_bytes(batch.column("EncodedImage:blob")[i])
    return Image.open(io.BytesIO(blob)) if blob is not None else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("--timeline", default="frame")
    ap.add_argument("--pixels", action="append", default=[], metavar="ENTITY")
    ap.add_argument("--save-images", type=Path, metavar="DIR")
    args = ap.parse_args()

    from rerun.experimental import RrdReader

    try:
        reader = RrdReader(args.rrd)
        chunks = list(reader.stream())
        blueprints = reader.blueprints()
        blueprint_chunks = list(reader.stream(store=blueprints[0])) if blueprints else []
        schema = reader.stream().collect().schema()
    except Exception as e:  # noqa: BLE001 - any load failure is the answer
        print(f"rrd_contents: cannot read {args.rrd}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2

    rows = defaultdict(lambda: defaultdict(list))
    static = set()
    sizes = defaultdict(dict)
    scales = defaultdict(dict)
    pixels = defaultdict(dict)
    levels = defaultdict(lambda: defaultdict(int))
    for c in chunks:
        entity = strip(c.entity_path)
        batch = c.to_record_batch()
        names = batch.schema.names
        archetypes = sorted({n.split(":", 1)[0] for n in names if ":" in n})
        if c.is_static:
            static.add(entity)
            continue
        times = timeline_values(batch, args.timeline)
        for a in archetypes:
            mask = not_null(batch, [n for n in names if n.startswith(a + ":")])
            rows[entity][a].extend(t for t, keep in zip(times, mask) if keep and t is not None)
        if "TextLog:level" in names:
            for level in batch.column("TextLog:level").to_pylist():
                if level:
                    levels[entity][level[0]] += 1
        for i, t in enumerate(times):
            if t is None:
                continue
            key = str(t)
            if "EncodedImage:blob" in names and batch.column("EncodedImage:blob")[i].is_valid:
                img = decode_image(batch, i)
                if img is not None:
                    sizes[entity][key] = list(img.size)
                    if entity in args.pixels:
                        rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
                        pixels[entity][key] = [float(rgb.mean()), float(rgb.std())]
                        if args.save_images:
                            folder = args.save_images / entity.replace("/", "__")
                            folder.mkdir(parents=True, exist_ok=True)
                            img.convert("RGB").save(folder / f"{key}.png")
            if "Image:format" in names and batch.column("Image:format")[i].is_valid:
                fmt = batch.column("Image:format")[i].as_py()[0]
                sizes[entity][key] = [fmt["width"], fmt["height"]]
            if "Transform3D:scale" in names and batch.column("Transform3D:scale")[i].is_valid:
                scales[entity][key] = [float(v) for v in batch.column("Transform3D:scale")[i].as_py()[0]]

    views = []
    for c in blueprint_chunks:
        batch = c.to_record_batch()
        if "ViewBlueprint:space_origin" not in batch.schema.names:
            continue
        names = batch.column("ViewBlueprint:display_name").to_pylist() \
            if "ViewBlueprint:display_name" in batch.schema.names else [None] * batch.num_rows
        for name, origin in zip(names, batch.column("ViewBlueprint:space_origin").to_pylist()):
            views.append([name[0] if name else None, strip(origin[0]) if origin else None])

    print(json.dumps({
        "rrd": str(args.rrd),
        "rows": rows,
        "static": sorted(static),
        "image_sizes": sizes,
        "scales": scales,
        "pixels": pixels,
        "levels": levels,
        "views": views,
        "timelines": sorted(i.name for i in schema.index_columns()),
    }, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
