"""``merge-seated``: one seated-pose database from several of the same posture.

The get-up task starts from one database (``--getup.database``); to train it on the states of
more than one sitter (each sits its own way: deeper, further back, perched on the edge) their
databases are merged. States keep their object-frame coordinates; objects that are the same record
in several sources (the same procedural part boxes, or the same library item) are stored once, so
the task's object pool does not grow with the number of sources. The report keeps each source's own
report (policy, tuck, counts) under ``merged``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from .seated_poses import SeatedPoseDatabase

# header fields that `save` writes again for the merged file
_FILE_KEYS = ("format", "version", "humanoid_fingerprint", "states")


def _object_key(record: dict) -> str:
    return json.dumps(record, sort_keys=True)


def merge_databases(databases: list[SeatedPoseDatabase], sources: list[str]) -> SeatedPoseDatabase:
    """Concatenate `databases` (named by `sources`, for the report); ValueError when fewer than two
    are given or their postures differ."""
    if len(databases) < 2 or len(databases) != len(sources):
        raise ValueError("merge-seated needs at least two databases")
    postures = {db.posture for db in databases}
    if len(postures) > 1:
        raise ValueError(f"cannot merge databases of different postures: {', '.join(sorted(postures))}")
    objects: list[dict] = []
    slot_of: dict[str, int] = {}
    qpos, qvel, index, merged = [], [], [], []
    for database, source in zip(databases, sources):
        remap = np.empty(len(database.objects), dtype=np.int64)
        for k, record in enumerate(database.objects):
            key = _object_key(record)
            if key not in slot_of:
                slot_of[key] = len(objects)
                objects.append(record)
            remap[k] = slot_of[key]
        qpos.append(database.qpos)
        qvel.append(database.qvel)
        index.append(remap[database.object_index])
        own = {k: v for k, v in database.report.items() if k not in _FILE_KEYS}
        merged.append({"source": str(source), "states": len(database)} | own)
    report = {"posture": postures.pop(), "merged": merged}
    result = SeatedPoseDatabase(np.concatenate(qpos), np.concatenate(qvel), np.concatenate(index), objects, report)
    result.report["counts"] = result.counts()
    return result


def merge_seated_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training merge-seated",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--databases", nargs="+", required=True, help="database stems, e.g. data/seated/train_a")
    parser.add_argument("--out", required=True, help="stem of the merged database to write")
    args = parser.parse_args(argv)
    try:
        databases = [SeatedPoseDatabase.load(stem) for stem in args.databases]
        database = merge_databases(databases, args.databases)
    except ValueError as error:
        raise SystemExit(f"merge-seated: {error}")
    path = database.save(args.out)
    shared = sum(len(db.objects) for db in databases) - len(database.objects)
    print(f"{path}: {len(database)} states on {len(database.objects)} objects "
          f"({shared} shared between sources) from {len(databases)} databases")
