"""The clip stabiliser (training only): keeps the pelvis of a clip-tracking getup_floor episode
upright along its clip while the policy learns the rise, weakened as it learns to stand alone.

Why: open-loop PD tracking of the getup_floor clips' joint angles from random clip frames stands
in none of 64 envs; with the pelvis turned towards the clip's orientation and pulled over the
clip's xy by this wrench at strength 1 (no vertical force, so the legs still lift the body) in
61 %, at strength 0.5 in 3 % (`floor_clip_check.py`). So the balance is what a tracking policy
has to learn, and the stabiliser gives it the rise first and the balance step by step. (The get-ups' assist pulls the root up
towards the target; from the floor the policy hung in it, `docs/training.md`.)

The wrench (`stabiliser_wrench`), world frame, on the pelvis, recomputed every control step:

    torque  = s (ROT_GAIN e - ROT_DAMPING w)                          N m
    force_xy = s m (XY_GAIN (p_ref - p) - XY_DAMPING v)               N   (force_z = 0)

`e` the rotation vector from the pelvis's orientation to the reference's, `w` the pelvis's world
angular velocity (rad/s), `p`, `v` its xy position (m) and velocity (m/s), `m` the character's
mass, `s` the strength. The reference is the tracked clip frame (`clip_tracking.py`) turned and
moved the way the episode's start was (starts are yawed about the origin). Only clip starts are
stabilised (a fallen start has no such reference). `s` follows the assist curriculum
(`assist.AssistCurriculum` with the task's assist_decay / assist_success / assist_episodes /
assist_hold_steps / assist_floor): it starts at `tracking_stabilise` and decays as the stabilised
episodes hold the stand. Evaluation never stabilises.
"""

from __future__ import annotations

import logging

import numpy as np

from interscene_core.rotations import quat_conj, quat_mul, quat_rotate, quat_to_exp_map

from .assist import AssistCurriculum

log = logging.getLogger(__name__)

ROT_GAIN, ROT_DAMPING = 300.0, 15.0  # N m / rad, N m s / rad at strength 1 (30 diverges at 30 Hz)
XY_GAIN, XY_DAMPING = 10.0, 4.0  # 1/s^2, 1/s, times the character's mass, at strength 1


def stabiliser_wrench(root_quat, root_ang_vel, root_xy, root_vel_xy, ref_quat, ref_xy,
                      strength: float, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """(torque (n, 3) N m, force (n, 3) N), world frame (module docstring); quats (w, x, y, z)."""
    error = quat_to_exp_map(quat_mul(np.asarray(ref_quat, dtype=np.float64), quat_conj(root_quat)))
    torque = strength * (ROT_GAIN * error - ROT_DAMPING * np.asarray(root_ang_vel))
    force = np.zeros((len(torque), 3))
    force[:, :2] = strength * mass * (XY_GAIN * (np.asarray(ref_xy) - root_xy) - XY_DAMPING * np.asarray(root_vel_xy))
    return torque, force


class ClipStabiliser:
    """Mixin after `ClipTracking` for a task with `config.tracking_stabilise` and the assist
    curriculum fields. Call `_init_stabiliser(num_envs, mass)` after `_init_tracking`,
    `_start_stabilised(env_ids, stabilised, start_qpos)` after `_start_tracking` for every new
    episode, and `_track_stabilised_hold(holding)` once per control step."""

    def _init_stabiliser(self, num_envs: int, mass: float) -> None:
        c = self.config
        if c.tracking_stabilise < 0:
            raise ValueError(f"tracking_stabilise must be >= 0 (got {c.tracking_stabilise})")
        self.stabiliser = None
        if c.tracking_stabilise > 0 and self._tracking:
            self.stabiliser = AssistCurriculum(num_envs, c.tracking_stabilise, c.assist_decay, c.assist_success,
                                               c.assist_episodes, c.assist_hold_steps, c.assist_floor)
            self._mass = float(mass)
            self._stabilised = np.zeros(num_envs, dtype=bool)
            self._spin = np.tile([1.0, 0.0, 0.0, 0.0], (num_envs, 1))  # start yaw turn applied to the clip
            self._clip_xy0 = np.zeros((num_envs, 2))  # the clip's root xy at the start frame
            self._start_xy = np.zeros((num_envs, 2))  # the episode's root xy at its start

    def _start_stabilised(self, env_ids: np.ndarray, stabilised: np.ndarray, start_qpos: np.ndarray) -> None:
        if self.stabiliser is None:
            return
        stabilised = np.asarray(stabilised, dtype=bool) & self._tracked()[env_ids] & (not self.eval_mode)
        self.stabiliser.episode_ended(env_ids, stabilised)
        self._stabilised[env_ids] = stabilised
        rows = np.flatnonzero(stabilised)
        if len(rows):
            ids = env_ids[rows]
            frame = self._track_library.frames_at(self._track_clip[ids], self._track_time[ids])
            self._spin[ids] = quat_mul(start_qpos[rows, 3:7], quat_conj(frame.root_quat))
            self._clip_xy0[ids] = frame.root_pos[:, :2]
            self._start_xy[ids] = start_qpos[rows, :2]

    def _track_stabilised_hold(self, holding: np.ndarray) -> None:
        if self.stabiliser is not None:
            self.stabiliser.track(holding)

    def _stabilising(self) -> np.ndarray | None:
        if self.stabiliser is None or not self.stabiliser.active or self.eval_mode:
            return None
        on = self._stabilised & self._tracked()
        return on if on.any() else None

    def _stabiliser_wrench(self, batch) -> tuple[np.ndarray, np.ndarray] | None:
        """(torque, force), each (num_envs, 3), for `batch`, or None; computed once per batch
        (the environment asks for the forces and the torques of the same control step)."""
        cached = getattr(self, "_wrench_cache", None)
        if cached is not None and cached[0] is batch:
            return cached[1]
        wrench = self._compute_wrench(batch)
        self._wrench_cache = (batch, wrench)
        return wrench

    def _compute_wrench(self, batch) -> tuple[np.ndarray, np.ndarray] | None:
        on = self._stabilising()
        if on is None:
            return None
        ref = self._track_library.frames_at(self._track_clip[on], self._track_time[on])
        spin = self._spin[on]
        offset = ref.root_pos - np.column_stack((self._clip_xy0[on], np.zeros(int(on.sum()))))
        ref_xy = self._start_xy[on] + quat_rotate(spin, offset)[:, :2]
        torque, force = stabiliser_wrench(batch.root_quat[on], batch.root_ang_vel[on], batch.root_pos[on, :2],
                                          batch.root_lin_vel[on, :2], quat_mul(spin, ref.root_quat), ref_xy,
                                          self.stabiliser.scale, self._mass)
        full_torque, full_force = np.zeros((self.num_envs, 3)), np.zeros((self.num_envs, 3))
        full_torque[on], full_force[on] = torque, force
        return full_torque, full_force

    def root_torques(self, batch) -> np.ndarray | None:
        wrench = self._stabiliser_wrench(batch)
        return None if wrench is None else wrench[0]

    def root_forces(self, batch) -> np.ndarray | None:
        forces = super().root_forces(batch)
        wrench = self._stabiliser_wrench(batch)
        if wrench is None:
            return forces
        return wrench[1] if forces is None else forces + wrench[1]

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        out = super().observe_episodes(summary)
        if self.stabiliser is None:
            return out
        scalars = self.stabiliser.observe()
        return out | {k.replace("assist", "stabilise"): v for k, v in scalars.items()}

    def curriculum_state(self) -> dict:
        state = super().curriculum_state()
        return state if self.stabiliser is None else state | {"stabiliser": self.stabiliser.state()}

    def restore_curriculum_state(self, state: dict) -> None:
        super().restore_curriculum_state(state)
        if self.stabiliser is not None and "stabiliser" in state and not self.stabiliser.restore(state["stabiliser"]):
            log.info("%s task: the stabiliser starts at %.3g (the saved curriculum had another start: %s)",
                     self.name, self.stabiliser.start, state["stabiliser"])
