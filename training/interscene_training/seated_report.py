"""``python -m interscene_training seated-report``: how the character sits, per object of a seated-pose
database and per get-up clip.

Why: a get-up starts from where the sit policy left the character. The get-up clips' first seated
frames (what the get-up policy is shown rising from) have, on seats below 0.46 m, the knees bent
86-96 degrees with the feet on the floor 0.47-0.48 m ahead of the root (higher seats: the feet
hang); a sit policy that sits with its legs stretched out on low seats leaves states that no clip
starts from. This report puts the two side by side.

Per state (metres, degrees; world or object frame with the floor at z = 0):
* ``root_height``: the root (pelvis) height;
* ``feet_ahead``: the mean of the two foot body origins minus the root, along the root's heading
  (the yaw of its local x axis; `rotations.heading_angle`);
* ``feet_height``: the mean foot body-origin height (~0.05 m standing on the floor);
* ``knee_flexion``: the mean of the two knee hinge angles (0 = straight).
Database rows average over the states on each object; clip rows are the first frame of each
get-up clip's ``seated`` range.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from interscene_core.humanoid import DOF_NAMES, FOOT_BODY_IDS
from interscene_core.motion.clip import forward_kinematics
from interscene_core.rotations import heading_angle

from .seated_poses import SeatedPoseDatabase

KNEES = [i for i, name in enumerate(DOF_NAMES) if "knee" in name]
COLUMNS = ("root_height", "feet_ahead", "feet_height", "knee_flexion")


def posture_figures(qpos: np.ndarray) -> dict[str, np.ndarray]:
    """The `COLUMNS` per state of `qpos` (n, 35) (MuJoCo layout, quaternions w, x, y, z)."""
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    body_pos, _ = forward_kinematics(qpos)
    yaw = heading_angle(qpos[:, 3:7])
    forward = np.stack((np.cos(yaw), np.sin(yaw)), axis=-1)
    feet = body_pos[:, FOOT_BODY_IDS]
    ahead = np.sum((feet[:, :, :2].mean(axis=1) - qpos[:, :2]) * forward, axis=-1)
    return {"root_height": qpos[:, 2], "feet_ahead": ahead, "feet_height": feet[:, :, 2].mean(axis=1),
            "knee_flexion": np.degrees(qpos[:, 7 + np.array(KNEES)].mean(axis=1))}


def database_rows(database: SeatedPoseDatabase) -> list[dict]:
    """One row per object with states: category, seat height (m), states, the mean `COLUMNS`."""
    figures = posture_figures(database.qpos)
    rows = []
    for index, record in enumerate(database.objects):
        mask = database.object_index == index
        if mask.any():
            rows.append({"source": f"#{index} {record['category']}", "seat_height": float(record["seat_height"]),
                         "states": int(mask.sum())} | {c: float(figures[c][mask].mean()) for c in COLUMNS})
    return sorted(rows, key=lambda r: r["seat_height"])


def clip_rows(clips) -> list[dict]:
    """One row per get-up clip with a ``seated`` range: its first seated frame's `COLUMNS`."""
    rows = []
    for clip in clips:
        span = clip.annotations.get("seated")
        if clip.kind != "getup" or span is None:
            continue
        figures = posture_figures(clip.qpos[span[0]])
        seat = clip.import_info.get("furniture", {}).get("dimensions", {}).get("seat_height")
        category = clip.interaction.category if clip.interaction is not None else "?"
        rows.append({"source": f"{clip.name} {category}", "seat_height": float("nan") if seat is None else float(seat),
                     "states": 1} | {c: float(figures[c][0]) for c in COLUMNS})
    return sorted(rows, key=lambda r: r["seat_height"])


def rows_markdown(rows: list[dict], title: str) -> str:
    lines = [f"### {title}", "", "| source | seat (m) | states | root height (m) | feet ahead (m) | "
             "feet height (m) | knee flexion (deg) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['source']} | {r['seat_height']:.2f} | {r['states']} | {r['root_height']:.2f} | "
                     f"{r['feet_ahead']:.2f} | {r['feet_height']:.2f} | {r['knee_flexion']:.0f} |")
    return "\n".join(lines) + "\n"


def seated_report_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training seated-report",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--database", action="append", default=[],
                        help="seated-pose database stem (repeatable), e.g. data/seated/test")
    parser.add_argument("--clips", default="", help="motion clip directory: also report its get-up clips")
    parser.add_argument("--json", default="", help="also write the rows to this file")
    args = parser.parse_args(argv)
    if not args.database and not args.clips:
        raise SystemExit("seated-report: give --database and/or --clips")
    report = {}
    for stem in args.database:
        try:
            database = SeatedPoseDatabase.load(stem, posture="sit")
        except ValueError as error:
            raise SystemExit(f"seated-report: {error}")
        report[stem] = database_rows(database)
        print(rows_markdown(report[stem], f"{stem}: {len(database)} states"))
    if args.clips:
        from interscene_core.motion.library import MotionLibrary

        try:
            library = MotionLibrary.from_directory(args.clips, kinds=["getup"])
        except (OSError, ValueError) as error:
            raise SystemExit(f"seated-report: {args.clips}: {error}")
        report[args.clips] = clip_rows(library.clips)
        print(rows_markdown(report[args.clips], f"{args.clips}: the get-up clips' first seated frames"))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
