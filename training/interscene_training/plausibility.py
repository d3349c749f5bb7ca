"""Physical plausibility of evaluation trials, read from the MuJoCo contacts of every environment.

Per trial (one environment of a `VecPhysics`, while it is active):

* **penetration**: the deepest contact between any character geom and any geom of the furniture
  (MuJoCo's contact distance, negative = overlap), in m; 0 when they never overlap;
* **foot sliding**: the horizontal distance a foot moves between two control steps in both of
  which it touches the floor (a contact with the floor plane closer than `CONTACT_MARGIN`),
  summed, divided by the time the feet spent in contact: m/s (0 without floor contact).

World frame, metres, seconds.
"""

from __future__ import annotations

import mujoco
import numpy as np

from interscene_core.humanoid import BODY_NAMES

from .object_pool import OBJECT_BODY
from .vec_env import VecPhysics

CONTACT_MARGIN = 0.005
"""m: a foot closer than this to the floor counts as touching it."""
FOOT_BODIES = ("right_foot", "left_foot")


class PlausibilityMeter:
    """Accumulates the measures of the module docstring for `physics.num_envs` trials."""

    def __init__(self, physics: VecPhysics, dt: float):
        model = physics.models[0]
        self.physics, self.dt = physics, dt
        body_of_geom = np.asarray(model.geom_bodyid)
        character_bodies = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in BODY_NAMES}
        object_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        self._character = np.isin(body_of_geom, sorted(character_bodies))
        self._object = body_of_geom == object_body
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in FOOT_BODIES]
        self._foot_of_geom = np.full(model.ngeom, -1)
        for k, body in enumerate(feet):
            self._foot_of_geom[body_of_geom == body] = k
        self._foot_rows = [BODY_NAMES.index(n) for n in FOOT_BODIES]
        n = physics.num_envs
        self.penetration = np.zeros(n)
        self.slide_distance = np.zeros(n)
        self.contact_time = np.zeros(n)
        self._prev_contact = np.zeros((n, 2), dtype=bool)
        self._prev_foot_xy = np.full((n, 2, 2), np.nan)

    def update(self, body_pos: np.ndarray, active: np.ndarray) -> None:
        """Take in the state after a control step: body positions (n, 15, 3) of every env and
        which envs still run their first trial (n,)."""
        foot_xy = body_pos[:, self._foot_rows, :2]
        for i in np.flatnonzero(active):
            depth, touching = self._contacts(self.physics.datas[i])
            self.penetration[i] = max(self.penetration[i], depth)
            both = touching & self._prev_contact[i]
            if both.any():
                step = np.linalg.norm(foot_xy[i] - self._prev_foot_xy[i], axis=-1)
                self.slide_distance[i] += step[both].sum()
            self.contact_time[i] += touching.sum() * self.dt
            self._prev_contact[i] = touching
        self._prev_foot_xy[active] = foot_xy[active]

    def _contacts(self, data: mujoco.MjData) -> tuple[float, np.ndarray]:
        """(deepest character-furniture overlap (m, >= 0), (2,) which feet touch the floor)."""
        touching = np.zeros(2, dtype=bool)
        count = data.ncon
        if count == 0:
            return 0.0, touching
        contact = data.contact
        g1, g2, dist = contact.geom1[:count], contact.geom2[:count], contact.dist[:count]
        pair = (self._character[g1] & self._object[g2]) | (self._object[g1] & self._character[g2])
        depth = float(max(0.0, -dist[pair].min())) if pair.any() else 0.0
        on_floor = ((g1 == self._floor) | (g2 == self._floor)) & (dist < CONTACT_MARGIN)
        for foot in np.concatenate((self._foot_of_geom[g1[on_floor]], self._foot_of_geom[g2[on_floor]])):
            if foot >= 0:
                touching[foot] = True
        return depth, touching

    def foot_sliding(self) -> np.ndarray:
        """(n,) m/s of foot sliding per second of foot-floor contact (0 without contact)."""
        return np.divide(self.slide_distance, self.contact_time, out=np.zeros_like(self.slide_distance),
                         where=self.contact_time > 0)
