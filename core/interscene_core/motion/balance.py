"""Balance of a pose or clip: the centre of mass and the capture point against the feet.

Frames and units: world (or object) frame, +z up, metres, seconds; qpos rows as the model's
(root position, root quaternion (w, x, y, z), 28 DoFs). *Ahead* is measured along the root's
heading, from the mean of the two foot-box centres: the box is 0.177 m long, its heel edge
0.0885 m behind the centre and the ankle 0.045 m behind it.

A person standing up from a seat is balanced when the pelvis leaves the seat only if the centre
of mass (CoM) is over the feet then, or moving forward fast enough to get there: the capture point
x + v / omega, omega = sqrt(g / z_com) (the linear inverted pendulum), must not lie behind the
heels. A kinematic clip that rises with the CoM far behind them is one that a simulated character
cannot follow without falling back onto the seat.

    python -m interscene_core.motion.balance [--clips data/motions/clips]

prints, for the clips with a "stand_up" range, the CoM ahead of the feet at lift-off and the
heel margin (`seat_off_balance`), and for those with a "sit_down" range how high above the seat
the pelvis is when the capture point passes behind the heels (`balance_lost_height`).
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from ..humanoid import BODY_NAMES, FOOT_BODY_IDS, build_humanoid_model
from ..rotations import heading_angle, quat_rotate

GRAVITY = 9.81
HEEL_BEHIND_FOOT_CENTRE = 0.0885  # m, half the foot box's length
LIFT_OFF_RISE = 0.03
"""m the root has risen above its height at the start of standing up when the pelvis counts as
off the seat."""


@lru_cache(maxsize=1)
def _model():
    model = build_humanoid_model()
    feet = [model.body_geomadr[model.body(n).id] for n in ("right_foot", "left_foot")]
    return model, mujoco.MjData(model), np.array(feet)


def com_and_feet(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((T, 3) whole-body CoM, (T, 2) mean foot-box centre xy) of qpos rows (T, 35)."""
    model, data, feet = _model()
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    com, foot = np.empty((len(qpos), 3)), np.empty((len(qpos), 2))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com[i] = data.subtree_com[0]
        foot[i] = data.geom_xpos[feet, :2].mean(axis=0)
    return com, foot


@lru_cache(maxsize=1)
def _mass_layout() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(15,) body masses (kg), (15, 3) body CoM offsets in the body frames (m), BODY_NAMES order,
    and the (3,) foot-box centre offset in the foot body's frame (m)."""
    model = build_humanoid_model()
    ids = [model.body(n).id for n in BODY_NAMES]
    foot_geom = model.body_geomadr[model.body("right_foot").id]
    return model.body_mass[ids].copy(), model.body_ipos[ids].copy(), model.geom_pos[foot_geom].copy()


def com_and_feet_of_bodies(body_pos: np.ndarray, body_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched `com_and_feet` from body frames instead of qpos: body_pos (n, 15, 3) body-frame
    origins and body_quat (n, 15, 4) orientations (w, x, y, z), BODY_NAMES order, any one frame;
    returns ((n, 3) whole-body CoM, (n, 2) mean foot-box centre xy) in that frame (m)."""
    mass, ipos, foot_offset = _mass_layout()
    body_pos, body_quat = np.asarray(body_pos, dtype=np.float64), np.asarray(body_quat, dtype=np.float64)
    centres = body_pos + quat_rotate(body_quat, np.broadcast_to(ipos, body_pos.shape))
    com = np.einsum("nbk,b->nk", centres, mass) / mass.sum()
    feet_pos, feet_quat = body_pos[:, FOOT_BODY_IDS], body_quat[:, FOOT_BODY_IDS]
    feet = feet_pos + quat_rotate(feet_quat, np.broadcast_to(foot_offset, feet_pos.shape))
    return com, feet[..., :2].mean(axis=1)


def _ahead_of_feet(qpos: np.ndarray, fps: float | None) -> np.ndarray:
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    com, foot = com_and_feet(qpos)
    yaw = heading_angle(qpos[:, 3:7])
    point = com[:, :2]
    if fps is not None and len(qpos) > 1:
        omega = np.sqrt(GRAVITY / np.maximum(com[:, 2], 0.05))
        point = point + np.gradient(com[:, :2], 1.0 / fps, axis=0) / omega[:, None]
    return np.sum((point - foot) * np.stack((np.cos(yaw), np.sin(yaw)), axis=-1), axis=-1)


def com_ahead_of_feet(qpos: np.ndarray) -> np.ndarray:
    """(T,) m the CoM lies ahead of the feet's centre along the root heading (negative: behind)."""
    return _ahead_of_feet(qpos, None)


def capture_ahead_of_feet(qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T,) m the capture point lies ahead of the feet's centre (CoM velocity by finite
    differences of the rows, which are frames `1 / fps` s apart; one row: the CoM itself)."""
    return _ahead_of_feet(qpos, fps)


def lift_off_frame(root_height: np.ndarray, start: int, stop: int) -> int | None:
    """First frame in [start, stop) whose root is LIFT_OFF_RISE above frame `start`'s, or None."""
    rows = np.flatnonzero(np.asarray(root_height[start:stop]) > root_height[start] + LIFT_OFF_RISE)
    return int(start + rows[0]) if len(rows) else None


def seat_off_balance(qpos: np.ndarray, fps: float, stand_up: tuple[int, int]) -> dict[str, float] | None:
    """Balance of the rise in the `stand_up` frame range [start, stop): CoM and capture point
    ahead of the feet (m) at the lift-off frame, and the heel margin, the least capture point
    minus heel edge from lift-off to the end of the range (< 0: the rise tips back onto the seat);
    None when the root never rises LIFT_OFF_RISE."""
    start, stop = stand_up
    lift = lift_off_frame(qpos[:, 2], start, stop)
    if lift is None:
        return None
    capture = capture_ahead_of_feet(qpos[start:stop], fps)[lift - start:]
    return {"lift_off_frame": lift, "com_ahead": float(com_ahead_of_feet(qpos[lift])[0]),
            "capture_ahead": float(capture[0]), "heel_margin": float(capture.min() + HEEL_BEHIND_FOOT_CENTRE)}


def balance_lost_height(qpos: np.ndarray, fps: float, frames: tuple[int, int], pelvis_bottom: np.ndarray,
                        surface: float) -> float:
    """Height (m) of the pelvis' lowest point above `surface` at the first frame of the range
    [start, stop) whose capture point lies behind the heels; 0 when it never does. Sitting down,
    this is how far a character following the frames drops into the seat."""
    start, stop = frames
    capture = capture_ahead_of_feet(qpos[start:stop], fps)
    behind = np.flatnonzero(capture + HEEL_BEHIND_FOOT_CENTRE < 0)
    return float(max(pelvis_bottom[start + behind[0]] - surface, 0.0)) if len(behind) else 0.0


def _summary(values: list[float]) -> str:
    v = np.asarray(values)
    return f"min {v.min():+.3f} / median {np.median(v):+.3f} / max {v.max():+.3f} m"


def main(argv=None) -> int:
    import argparse
    import glob
    from pathlib import Path

    from .clip_io import load_clip
    from .interaction import pelvis_bottom_height, surface_height

    parser = argparse.ArgumentParser(description="balance of the interaction clips' rises and sit-downs")
    parser.add_argument("--clips", default="data/motions/clips", help="folder of <name>.npz/.json clips")
    args = parser.parse_args(argv)
    com, margin, drops = [], [], []
    for path in sorted(glob.glob(str(Path(args.clips) / "*.npz"))):
        clip = load_clip(path)
        if "stand_up" in clip.annotations:
            rise = seat_off_balance(clip.qpos, clip.fps, clip.annotations["stand_up"])
            if rise is not None:
                com.append(rise["com_ahead"])
                margin.append(rise["heel_margin"])
        seat = surface_height(clip)
        if "sit_down" in clip.annotations and seat is not None:
            drops.append(balance_lost_height(clip.qpos, clip.fps, clip.annotations["sit_down"],
                                             pelvis_bottom_height(clip), seat))
    if com:
        print(f"rises ({len(com)}): CoM ahead of the feet at lift-off {_summary(com)}; heel margin "
              f"{_summary(margin)}; {sum(m < 0 for m in margin)} tip back")
    if drops:
        print(f"sit-downs ({len(drops)}): pelvis above the seat when the capture point passes behind the "
              f"heels {_summary(drops)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
