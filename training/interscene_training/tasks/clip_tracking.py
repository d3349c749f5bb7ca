"""Clip tracking for fall recovery (training only): a DeepMimic-style imitation term that guides
getup_floor episodes along a get-up clip, frame by frame, with early termination when the
character leaves it.

Why: with the get-up reward and the style reward alone no recovery run rose from the floor
(`docs/training.md`, *Fall recovery*); the backplay frontier, a crouch 0.25-0.5 s before the clip
stands, finished in 2-6 % of its episodes. Yet the physics can follow the clips' rise: tracking
their joint angles open-loop from random clip frames with the pelvis kept on the clip's
orientation and xy (a torque and a horizontal force, no lift; `clip_stabiliser.py`) stands in
61 % of 64 envs, and in none without it (`floor_clip_check.py`). What the policy lacks is the
path and the balance along it; the tracking term gives it the path.

An episode *tracks* clip `c` from clip time `t0`: clip starts track their own clip from their
frame; with `tracking_fallen`, generated fallen starts track the clip that lies the same way up at
its first frame (face up or face down: the sign of the world z of the pelvis's forward x axis)
from time 0. After `k` control steps of `dt` the reference is the clip's frame at `t0 + k dt`,
held at the clip's last frame (standing) after its end. With `e_q` the DoF angle errors (rad,
28, the clip's convention) and `e_z` the body height errors (m, 15 bodies, world z, so the
random start yaw does not matter):

    r_track = 0.5 exp(-POSE_SCALE sum(e_q^2)) + 0.5 exp(-HEIGHT_SCALE mean(e_z^2))
    r       = (1 - w) r_task + w r_track           (tracked episodes; r_task elsewhere)

with `w` = `tracking_weight`. A tracked episode *fails* (ends like a fall, no bootstrap) when the
root-mean-square height error exceeds `tracking_fail_height` (m; 0 = never). Evaluation starts
only from generated fallen states and never tracks, so the policy's inputs and the checkpoint
contract are those of the untracked task.
"""

from __future__ import annotations

import numpy as np

from interscene_core.rotations import quat_rotate

POSE_SCALE = 0.5  # 1/rad^2 on the summed squared DoF error: 0.2 rad on every DoF gives 0.57
HEIGHT_SCALE = 20.0  # 1/m^2 on the mean squared body-height error: 0.1 m everywhere gives 0.82
NOT_TRACKED = -1


def tracking_terms(dof_pos, body_height, ref_dof_pos, ref_body_height) -> tuple[np.ndarray, np.ndarray]:
    """(r_track (n,), rms height error (n,) in m) of DoF angles (n, 28) rad and body heights
    (n, B) m against the reference's (module docstring)."""
    pose_error = np.sum((np.asarray(dof_pos) - ref_dof_pos) ** 2, axis=1)
    height_sq = np.mean((np.asarray(body_height) - ref_body_height) ** 2, axis=1)
    reward = 0.5 * np.exp(-POSE_SCALE * pose_error) + 0.5 * np.exp(-HEIGHT_SCALE * height_sq)
    return reward, np.sqrt(height_sq)


def facing_up(root_quat: np.ndarray) -> np.ndarray:
    """(n,) bool: the pelvis's forward (x) axis points upwards (lying face up); quat (w, x, y, z)."""
    forward = quat_rotate(np.asarray(root_quat, dtype=np.float64), np.array([1.0, 0.0, 0.0]))
    return forward[..., 2] > 0.0


class ClipTracking:
    """Mixin for a task with `config.tracking_weight`, `config.tracking_fail_height`,
    `config.tracking_fallen` and a clip reference exposing `library` and `clip_ids`
    (`getup_floor.FloorClipReference`). Call `_init_tracking(num_envs, reference)` in `__init__`,
    `_start_tracking(env_ids, clip_index, time)` for new episodes (NOT_TRACKED: no reference) and
    blend the task reward with `_tracked_reward(batch, task_reward)`."""

    def _init_tracking(self, num_envs: int, reference) -> None:
        weight = float(self.config.tracking_weight)
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"tracking_weight must be within [0, 1] (got {weight})")
        if self.config.tracking_fail_height < 0:
            raise ValueError(f"tracking_fail_height must be >= 0 (got {self.config.tracking_fail_height})")
        self._tracking = weight > 0 and reference is not None
        self._track_clip = np.full(num_envs, NOT_TRACKED, dtype=np.int64)
        self._track_time = np.zeros(num_envs)
        self._track_rms = np.zeros(num_envs)
        if self._tracking:
            self._track_library = reference.library
            clips = np.asarray(reference.clip_ids, dtype=np.int64)
            first = reference.library.frames_at(clips, np.zeros(len(clips)))
            self._clips_facing_up = {True: clips[facing_up(first.root_quat)], False: clips[~facing_up(first.root_quat)]}

    def _start_tracking(self, env_ids, clip_index, time) -> None:
        self._track_clip[env_ids] = NOT_TRACKED if (self.eval_mode or not self._tracking) else clip_index
        self._track_time[env_ids] = time
        self._track_rms[env_ids] = 0.0

    def _clips_lying_like(self, root_quat: np.ndarray, rng) -> np.ndarray:
        """(n,) the clip each state (root quats (n, 4)) tracks with `tracking_fallen`: one lying the
        same way up at its first frame (drawn among them), else any; NOT_TRACKED when off."""
        n = len(root_quat)
        if not (self._tracking and self.config.tracking_fallen):
            return np.full(n, NOT_TRACKED, dtype=np.int64)
        up = facing_up(root_quat)
        out = np.empty(n, dtype=np.int64)
        every = np.concatenate(list(self._clips_facing_up.values()))
        for side in (True, False):
            rows = np.flatnonzero(up == side)
            choices = self._clips_facing_up[side] if len(self._clips_facing_up[side]) else every
            out[rows] = rng.choice(choices, len(rows))
        return out

    def _tracked(self) -> np.ndarray:
        return self._track_clip != NOT_TRACKED

    def advance(self, dt: float) -> None:
        super().advance(dt)
        self._track_time += dt

    def _tracked_reward(self, batch, task_reward: np.ndarray) -> np.ndarray:
        tracked = self._tracked()
        if not tracked.any():
            return task_reward
        ref = self._track_library.frames_at(self._track_clip[tracked], self._track_time[tracked])
        r_track, rms = tracking_terms(batch.dof_pos[tracked], batch.body_pos[tracked, :, 2],
                                      ref.dof_pos, ref.body_pos[:, :, 2])
        self._track_rms[tracked] = rms
        w = self.config.tracking_weight
        out = np.array(task_reward, dtype=np.float64, copy=True)
        out[tracked] = (1.0 - w) * out[tracked] + w * r_track
        return out

    def failed(self, batch) -> np.ndarray:
        failed = super().failed(batch)
        limit = self.config.tracking_fail_height
        if limit <= 0:
            return failed
        return failed | (self._tracked() & (self._track_rms > limit))
