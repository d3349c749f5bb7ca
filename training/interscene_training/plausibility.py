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

from interscene_core.furniture_contact import CONTACT_MARGIN, FurnitureContact
from interscene_core.humanoid import FOOT_BODIES, FOOT_BODY_IDS

from .object_pool import OBJECT_BODY
from .vec_env import VecPhysics



class ContactProbe(FurnitureContact):
    """Reads the contacts of one MuJoCo data of a pool model (all pool models share geom ids):
    the deepest character-furniture overlap (m, >= 0), whether a geom of `support_bodies` touches
    the furniture (`interscene_core.furniture_contact`), and which feet (FOOT_BODIES order) touch
    the floor."""

    def __init__(self, model: mujoco.MjModel, support_bodies: tuple[str, ...] = ()):
        super().__init__(model, OBJECT_BODY, support_bodies)
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._foot_of_geom = np.full(model.ngeom, -1)
        for k, name in enumerate(FOOT_BODIES):
            self._foot_of_geom[self.geoms_of((name,))] = k

    def read(self, data: mujoco.MjData) -> tuple[float, bool, np.ndarray]:
        depth, supported = super().read(data)
        feet = np.zeros(len(FOOT_BODIES), dtype=bool)
        g1, g2, dist = self.contacts(data)
        on_floor = ((g1 == self._floor) | (g2 == self._floor)) & (dist < CONTACT_MARGIN)
        for foot in np.concatenate((self._foot_of_geom[g1[on_floor]], self._foot_of_geom[g2[on_floor]])):
            if foot >= 0:
                feet[foot] = True
        return depth, supported, feet


class PlausibilityMeter:
    """Accumulates the measures of the module docstring for `physics.num_envs` trials."""

    def __init__(self, physics: VecPhysics, dt: float):
        self.physics, self.dt = physics, dt
        self._probe = ContactProbe(physics.models[0])
        self._foot_rows = list(FOOT_BODY_IDS)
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
            depth, _, touching = self._probe.read(self.physics.datas[i])
            self.penetration[i] = max(self.penetration[i], depth)
            both = touching & self._prev_contact[i]
            if both.any():
                step = np.linalg.norm(foot_xy[i] - self._prev_foot_xy[i], axis=-1)
                self.slide_distance[i] += step[both].sum()
            self.contact_time[i] += touching.sum() * self.dt
            self._prev_contact[i] = touching
        self._prev_foot_xy[active] = foot_xy[active]

    def foot_sliding(self) -> np.ndarray:
        """(n,) m/s of foot sliding per second of foot-floor contact (0 without contact)."""
        return np.divide(self.slide_distance, self.contact_time, out=np.zeros_like(self.slide_distance),
                         where=self.contact_time > 0)
