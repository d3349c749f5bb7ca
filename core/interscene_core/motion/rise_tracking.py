"""Open-loop PD tracking of a clip's stand-up on its furniture: can the physics follow the rise?

    python -m interscene_core.motion.rise_tracking [--clips data/motions/clips] [--kinds getup,getup_lying]

The humanoid starts `LEAD_FRAMES` frames before the clip's "stand_up" range in that frame's state
(qpos, qvel), on the clip's furniture (`interaction.build_check_model`: floor, humanoid with its
PD actuators, furniture boxes), and its actuators are given the clip's DoF angles frame by frame,
then the last stand-up frame for `HOLD_SECONDS`. No force acts on the root and nothing corrects the
balance, so this is a lower bound on what a policy could do with the clip; a clip that tips back
(`balance`) never stands. Stood = root above STOOD_ROOT_HEIGHT and head above STOOD_HEAD_HEIGHT at
the end. Units: metres, seconds; world frame of the clip.
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import mujoco

from .clip import MotionClip
from .clip_io import load_clip
from .interaction import build_check_model, clip_geometry, object_world_pose, surface_height

LEAD_FRAMES = 5
HOLD_SECONDS = 1.0
STOOD_ROOT_HEIGHT = 0.8
STOOD_HEAD_HEIGHT = 1.2
LOW_SEAT = 0.6  # m: the summary splits rises from seats lower than this


def track_rise(clip: MotionClip) -> dict[str, float]:
    """{"root_height", "head_height" (m, at the end), "stood" (0/1)} of tracking `clip`'s stand-up."""
    if "stand_up" not in clip.annotations or clip.interaction is None:
        raise ValueError(f"clip {clip.name}: no stand_up range or no interaction object to rise from")
    model = build_check_model(clip_geometry(clip), *object_world_pose(clip))
    data = mujoco.MjData(model)
    start, stop = clip.annotations["stand_up"]
    first = max(start - LEAD_FRAMES, 0)
    data.qpos[:], data.qvel[:] = clip.qpos[first], clip.qvel[first]
    mujoco.mj_forward(model, data)
    substeps = max(int(round(1.0 / clip.fps / model.opt.timestep)), 1)
    frames = list(range(first, stop)) + [stop - 1] * int(round(HOLD_SECONDS * clip.fps))
    for frame in frames:
        data.ctrl[:] = clip.dof_pos[frame]
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    root, head = float(data.qpos[2]), float(data.xpos[model.body("head").id, 2])
    return {"root_height": root, "head_height": head,
            "stood": float(root > STOOD_ROOT_HEIGHT and head > STOOD_HEAD_HEIGHT)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clips", default="data/motions/clips", help="folder of <name>.npz/.json clips")
    parser.add_argument("--kinds", default="getup,getup_lying", help="clip kinds to track (comma-separated)")
    args = parser.parse_args(argv)
    kinds = {k.strip() for k in args.kinds.split(",") if k.strip()}
    groups: dict[str, list[float]] = {}
    for path in sorted(glob.glob(str(Path(args.clips) / "*.npz"))):
        clip = load_clip(path)
        if clip.kind not in kinds:
            continue
        result, height = track_rise(clip), surface_height(clip)
        group = f"seat < {LOW_SEAT} m" if height < LOW_SEAT else f"seat >= {LOW_SEAT} m"
        groups.setdefault(group, []).append(result["stood"])
        print(f"{clip.name:28s} seat {height:.2f} m  root {result['root_height']:.2f} m  "
              f"head {result['head_height']:.2f} m  {'stood' if result['stood'] else ''}")
    if not groups:
        raise SystemExit(f"no clip of kinds {sorted(kinds)} in {args.clips}")
    for group, stood in sorted(groups.items()):
        print(f"{group}: stood {int(sum(stood))} of {len(stood)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
