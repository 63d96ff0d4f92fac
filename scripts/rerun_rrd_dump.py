#!/usr/bin/env python3
"""Reads an .rrd with rerun's own Python package (rerun-sdk) and prints a JSON summary for the
Rust tests (tests/rerun_save.rs): the recordings, every entity with its timelines and components,
and the logged values of transforms, scalars, line strips, points, arrows and text logs, merged
over chunks and sorted by the `step` timeline (or `iteration` for training curves).

Usage: rerun_rrd_dump.py FILE.rrd  (exit 3 when the rerun package is missing)
"""
import json
import sys

try:
    import pyarrow as pa
    import rerun.experimental as rrx
except ImportError as e:  # the Rust test turns this into a skip (or a failure when required)
    print(f"rerun-sdk missing: {e}", file=sys.stderr)
    sys.exit(3)

INDEX = ("step", "sim_time", "iteration")
VALUE_COLUMNS = {
    "Transform3D:translation": "translation",
    "Transform3D:quaternion": "quaternion",
    "Scalars:scalars": "scalars",
    "LineStrips3D:strips": "strips",
    "Points3D:positions": "positions",
    "Arrows3D:vectors": "vectors",
    "Arrows3D:origins": "origins",
    "TextLog:text": "text",
}


def column(batch, name):
    col = batch.column(name)
    if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()


def main(path):
    reader = rrx.RrdReader(path)
    recordings = [
        {"application_id": str(r.application_id), "recording_id": str(r.recording_id)}
        for r in reader.recordings()
    ]
    entities = {}
    rows = {}
    for chunk in reader.stream():
        ent = str(chunk.entity_path)
        batch = chunk.to_record_batch()
        names = batch.schema.names
        info = entities.setdefault(
            ent, {"static": bool(chunk.is_static), "timelines": set(), "components": set()}
        )
        info["static"] = info["static"] and bool(chunk.is_static)
        info["timelines"].update(t for t in chunk.timeline_names)
        info["components"].update(n for n in names if ":" in n)
        cols = {}
        for n in names:
            if n in INDEX:
                cols[n] = column(batch, n)
            elif n in VALUE_COLUMNS:
                cols[VALUE_COLUMNS[n]] = column(batch, n)
        if not any(k in cols for k in VALUE_COLUMNS.values()):
            continue
        out = rows.setdefault(ent, [])
        for i in range(batch.num_rows):
            out.append({k: v[i] for k, v in cols.items()})
    for ent, rs in rows.items():
        key = "iteration" if any("iteration" in r for r in rs) else "step"
        rs.sort(key=lambda r: (r.get(key) is None, r.get(key) or 0))
    for info in entities.values():
        info["timelines"] = sorted(info["timelines"])
        info["components"] = sorted(info["components"])
    json.dump({"recordings": recordings, "entities": entities, "rows": rows}, sys.stdout)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    main(sys.argv[1])
