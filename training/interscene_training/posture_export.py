"""``python -m interscene_training export-postures``: posture templates for scenes that start seated or lying.

From each seated (lying) pose database, per object, the `per_object` states whose root is closest
to the object's sit (lie) target in xy (the most centred ones); each becomes a template of
`interscene_core.posture_starts` (object frame, root stored as the offset from the target). The
file records the humanoid fingerprint, the databases it came from and their generation reports.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from interscene_core.humanoid import humanoid_fingerprint
from interscene_core.posture_starts import FORMAT, TEMPLATE_FILE

from .seated_poses import SeatedPoseDatabase

REPORT_KEYS = ("source", "furniture", "split", "criteria", "settle_seconds", "pose_noise_rad", "seed")


def database_templates(database: SeatedPoseDatabase, per_object: int) -> list[dict]:
    """Template rows (posture, category, seat_height, qpos, qvel) of the most centred states."""
    posture = database.posture
    rows = []
    for index, record in enumerate(database.objects):
        target = record["sit_target"] if posture == "sit" else record.get("lie_target")
        members = np.flatnonzero(database.object_index == index)
        if target is None or not len(members):
            continue
        target = np.asarray(target, dtype=float)
        off_centre = np.linalg.norm(database.qpos[members, 0:2] - target[:2], axis=1)
        for k in members[np.argsort(off_centre, kind="stable")[:per_object]]:
            qpos = database.qpos[k].copy()
            qpos[0:3] -= target
            rows.append({"posture": posture, "category": record["category"],
                         "seat_height": float(record["seat_height"]),
                         "qpos": np.round(qpos, 6).tolist(), "qvel": np.round(database.qvel[k], 6).tolist()})
    return rows


def export_postures(stems: list[str], per_object: int, out: str | Path) -> dict:
    templates, sources = [], []
    for stem in stems:
        database = SeatedPoseDatabase.load(stem)
        rows = database_templates(database, per_object)
        templates += rows
        sources.append({"database": str(stem), "posture": database.posture, "states": len(database),
                        "templates": len(rows)} | {k: database.report.get(k) for k in REPORT_KEYS})
    document = {"format": FORMAT, "version": 1, "humanoid_fingerprint": humanoid_fingerprint(),
                "per_object": per_object, "sources": sources, "templates": templates}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(document, indent=None, separators=(",", ":")) + "\n")
    return document


def export_postures_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training export-postures",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--databases", default="data/seated/train,data/lying/train",
                        help="comma-separated seated / lying database stems (sample-seated --out)")
    parser.add_argument("--per-object", type=int, default=1, help="templates per database object")
    parser.add_argument("--out", default=str(TEMPLATE_FILE), help="template file to write")
    args = parser.parse_args(argv)
    try:
        document = export_postures([s for s in args.databases.split(",") if s], args.per_object, args.out)
    except ValueError as error:
        raise SystemExit(f"export-postures: {error}") from error
    for source in document["sources"]:
        print(f"{source['database']}: {source['templates']} {source['posture']} templates "
              f"from {source['states']} states")
    print(f"-> {args.out}")
