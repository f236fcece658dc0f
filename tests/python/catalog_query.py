"""Queries esd-replay's catalog (`esd-replay serve --catalog DIR`) with rerun-sdk's CatalogClient:
SQL over the dataset's segment table, the procedures ordered by mean MAE, worst first.

    python tests/python/catalog_query.py rerun+http://127.0.0.1:PORT DATASET

Prints JSON: [{"recording", "mae_mean", "frames", "segment"}] in that order.
"""

import json
import sys

import datafusion
from rerun.catalog import CatalogClient


def scalar(v):
    # a property is a list of one value
    return v[0] if hasattr(v, "__len__") and not isinstance(v, str) else v


def main():
    url, name = sys.argv[1], sys.argv[2]
    # the client and the dataset stay alive while the table is read (DataFusion reads over FFI)
    client = CatalogClient(url)
    dataset = client.get_dataset(name)
    segments = dataset.segment_table()
    ctx = datafusion.SessionContext()
    ctx.register_table("segments", segments.into_view())
    rows = ctx.sql(
        'SELECT rerun_segment_id, "property:procedure:recordings" AS recordings, '
        '"property:metrics:mae_mean" AS mae_mean, "property:procedure:frames" AS frames '
        'FROM segments ORDER BY "property:metrics:mae_mean"[1] DESC'
    ).to_pylist()
    out = [
        {
            "segment": r["rerun_segment_id"],
            "recording": scalar(r["recordings"]),
            "mae_mean": scalar(r["mae_mean"]),
            "frames": scalar(r["frames"]),
        }
        for r in rows
    ]
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
