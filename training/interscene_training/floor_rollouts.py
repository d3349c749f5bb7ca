"""Batched rollouts of floor-rise keyframe schedules (`interscene_core.floor_rise`) from fallen
states, for optimising them (`floor_keyframes`).

The rollouts do what :class:`~interscene_core.floor_rise.FloorRiseController` does, for many
candidate schedules at once: hold the first state's pose until the root is slower than
SETTLE_SPEED (at most SETTLE_MAX_S), run the schedule from the pose reached, and (with a balance
policy) hand over to the follow policy asked to stand where it is at the first state with the head
above the hand-over height and the root above SWITCH_ROOT. Starts (:class:`StartStates`) carry
their furniture: the open-floor fallen states of `tasks.getup_floor` (`open_floor_starts`), or
states collected beside furniture (`furniture_falls`). Score per rollout:
``stood + 0.5 mean(heights) + 0.3 max(head) / 1.4`` (stood: the share of the last 1 s upright, root
above 0.7 m and head above 1.2 m; heights: root / 0.9 m plus head / 1.4 m, capped, averaged over the
rollout; 0 if the simulation diverged). World frame, m, s; quaternions w, x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from interscene_core.floor_rise import SETTLE_MAX_S, SETTLE_SPEED, SWITCH_HEAD, SWITCH_ROOT, KeyframeSchedule, \
    orientation, schedule_targets
from interscene_core.humanoid import HEAD_BODY_ID, NUM_DOF, PhysicsConfig
from interscene_core.standing_targets import UPRIGHT_HEAD_HEIGHT

from .config import GetupFloorTaskConfig
from .object_pool import empty_pool
from .tasks.getup_floor import SPLIT_STREAMS, generate_fallen_states
from .tasks.reach import FAR_AWAY
from .vec_env import VecPhysics

STOOD_ROOT_HEIGHT = 0.7


@dataclass
class StartStates:
    """Simulation starts with their furniture: qpos (n, 35), qvel (n, 34) (MuJoCo layout),
    model_index (n,) into `models`, object_pos (n, 3), object_quat (n, 4) w, x, y, z."""

    qpos: np.ndarray
    qvel: np.ndarray
    model_index: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    models: tuple
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.qpos)

    def take(self, rows) -> "StartStates":
        rows = np.asarray(rows, dtype=np.int64)
        return StartStates(self.qpos[rows], self.qvel[rows], self.model_index[rows], self.object_pos[rows],
                           self.object_quat[rows], self.models, dict(self.meta))

    def on_models(self, models: tuple) -> "StartStates":
        """These starts in a simulator of other `models` (same sizes), for starts without furniture:
        their object is moved FAR_AWAY on model 0."""
        if self.object_pos.size and not np.allclose(self.object_pos, FAR_AWAY):
            raise ValueError("only starts without furniture can move to other models")
        n = len(self)
        return StartStates(self.qpos, self.qvel, np.zeros(n, dtype=np.int64), np.tile(FAR_AWAY, (n, 1)),
                           np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), models, dict(self.meta))

    @staticmethod
    def concatenate(parts: list["StartStates"]) -> "StartStates":
        """One set from parts simulated with the same models (the first part's)."""
        models = parts[0].models
        if any(p.models is not models for p in parts):
            raise ValueError("parts to concatenate must share one models tuple (see on_models)")
        return StartStates(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                             ("qpos", "qvel", "model_index", "object_pos", "object_quat")), models)


def open_floor_starts(clip: str, split: str, count: int, num_threads: int) -> StartStates:
    """Up to `count` fallen states of `split` on the open floor lying the clip's way up; clip "all":
    any way. Drawn from max(256, count) generated states, so the first ones are the same for any count."""
    c = GetupFloorTaskConfig()
    states = generate_fallen_states(max(256, count), c, [c.fallen_seed, SPLIT_STREAMS[split]], num_threads)
    kinds = orientation(states.qpos[:, 3:7])
    keep = np.flatnonzero((kinds == clip) | (clip == "all"))[:count]
    n = len(keep)
    return StartStates(states.qpos[keep], states.qvel[keep], np.zeros(n, dtype=np.int64), np.tile(FAR_AWAY, (n, 1)),
                       np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), empty_pool(PhysicsConfig()).models,
                       {"source": f"open floor, {split} split"})


class Rollouts:
    """Batched rollouts of schedules from start states, with an optional balance policy."""

    def __init__(self, envs: int, models: tuple | None = None, num_threads: int = 1, balance: str = "",
                 switch_head: float = SWITCH_HEAD):
        self.envs, self.switch_head = envs, switch_head
        self.models = models if models is not None else empty_pool(PhysicsConfig()).models
        self.sim = VecPhysics(self.models, envs, num_threads, PhysicsConfig())
        self.balance = None
        if balance:
            from interscene_core.checkpoint import load_policy
            self.balance = load_policy(balance, skill="follow")

    def close(self) -> None:
        self.sim.close()

    def _targets(self, schedule: KeyframeSchedule, start_dof: np.ndarray, elapsed: np.ndarray) -> np.ndarray:
        out = np.empty_like(start_dof)
        for t in np.unique(elapsed):  # starts that began together share one call
            rows = elapsed == t
            out[rows] = schedule_targets(schedule, start_dof[rows], float(t))
        return out

    def run(self, schedules: list[KeyframeSchedule], starts: StartStates, seconds: float) -> dict:
        """Each schedule from every start: (len(schedules), len(starts)) arrays "stood" (share of the
        last 1 s upright), "score" (module docstring), "switched_s" (hand-over time, -1: none)."""
        from interscene_core.features import follow_goal_features, policy_character_features

        if starts.models is not self.models:
            raise ValueError("the starts are of other models than these rollouts' simulator")
        per = len(starts)
        m = per * len(schedules)
        if m > self.envs:
            raise ValueError(f"{m} rollouts need {m} envs, the simulator has {self.envs}")
        k = len(schedules)
        self.sim.reset(np.arange(m), np.tile(starts.model_index, k), np.tile(starts.qpos, (k, 1)),
                       np.tile(starts.qvel, (k, 1)), np.tile(starts.object_pos, (k, 1)),
                       np.tile(starts.object_quat, (k, 1)))
        first_dof = self.sim.character_batch().dof_pos[:m].copy()
        start_dof, start_step = first_dof.copy(), np.full(m, -1)
        dt = 1.0 / PhysicsConfig().control_hz
        steps, settle_max = int(round(seconds / dt)), int(round(SETTLE_MAX_S / dt))
        last = max(1, int(round(1.0 / dt)))
        switched, hold_xy = np.full(m, -1.0), np.zeros((m, 2))
        upright, heights, best_head = np.zeros(m), np.zeros(m), np.zeros(m)
        targets = np.zeros((self.envs, NUM_DOF))
        for step in range(steps):
            batch = self.sim.character_batch()
            root, head = batch.root_pos[:m, 2], batch.body_pos[:m, HEAD_BODY_ID, 2]
            begin = (start_step < 0) & ((np.linalg.norm(batch.root_lin_vel[:m], axis=1) <= SETTLE_SPEED)
                                        | (step >= settle_max))
            start_step[begin], start_dof[begin] = step, batch.dof_pos[:m][begin]
            running = start_step >= 0
            targets[:m] = first_dof
            for i, schedule in enumerate(schedules):
                rows = np.zeros(m, dtype=bool)
                rows[i * per:(i + 1) * per] = True
                rows &= running
                targets[:m][rows] = self._targets(schedule, start_dof[rows], (step - start_step[rows]) * dt)
            if self.balance is not None:
                new = running & (switched < 0) & (head > self.switch_head) & (root > SWITCH_ROOT)
                switched[new], hold_xy[new] = step * dt, batch.root_pos[:m, :2][new]
                on = np.flatnonzero(switched >= 0)
                if len(on):
                    b = batch.take(on)
                    obs = np.concatenate((policy_character_features(b.root_pos, b.root_quat, b.body_pos, b.body_quat,
                                                                    b.body_lin_vel, b.body_ang_vel),
                                          follow_goal_features(b.root_pos, b.root_quat,
                                                               np.repeat(hold_xy[on][:, None, :], 10, axis=1))), axis=-1)
                    targets[on] = self.balance.pd_targets(obs)
            self.sim.step(targets)
            batch = self.sim.character_batch()
            root, head = batch.root_pos[:m, 2], batch.body_pos[:m, HEAD_BODY_ID, 2]
            heights += (np.minimum(root, 0.9) / 0.9 + np.minimum(head, 1.4) / 1.4) / steps
            best_head = np.maximum(best_head, np.minimum(head, 1.4))
            if step >= steps - last:
                upright += (root > STOOD_ROOT_HEIGHT) & (head > UPRIGHT_HEAD_HEIGHT)
        stood = upright / last
        score = np.where(self.sim.diverged[:m], 0.0, stood + 0.5 * heights + 0.3 * best_head / 1.4)
        shape = (len(schedules), per)
        return {"stood": stood.reshape(shape), "score": score.reshape(shape), "switched_s": switched.reshape(shape)}
