"""Contacts between the character and one piece of furniture, read from a MuJoCo data.

Used where a state must sit (lie) *on* the furniture and not *in* it: the posture templates of
scene starts (`posture_starts`), the seated-pose databases and the plausibility measures of
training. Distances in m; MuJoCo's contact distance is negative for an overlap.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .humanoid import BODY_NAMES

CONTACT_MARGIN = 0.005
"""m: two geoms closer than this count as touching."""
SEAT_SUPPORT = ("pelvis", "right_thigh", "left_thigh")
"""The bodies whose contact with the furniture counts as sitting on it."""
LYING_SUPPORT = ("pelvis", "torso")
"""The bodies whose contact with the furniture counts as lying on it."""
SUPPORT_OF_POSTURE = {"sit": SEAT_SUPPORT, "lie": LYING_SUPPORT}


class FurnitureContact:
    """For `model`, the character's geoms against those of body `object_body`: :meth:`read`
    gives (deepest overlap m >= 0, whether a geom of `support_bodies` is within CONTACT_MARGIN of
    the furniture). Geom masks are computed once; any data of a model with the same geoms works."""

    def __init__(self, model: mujoco.MjModel, object_body: str, support_bodies: tuple[str, ...] = ()):
        self._body_of_geom = np.asarray(model.geom_bodyid)
        self._model = model
        self.character = self.geoms_of(BODY_NAMES)
        self.furniture = self.geoms_of((object_body,))
        self.support = self.geoms_of(support_bodies)

    def geoms_of(self, body_names) -> np.ndarray:
        """(ngeom,) bool: the geoms of the named bodies."""
        ids = [mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, n) for n in body_names]
        return np.isin(self._body_of_geom, ids)

    @staticmethod
    def contacts(data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(geom1, geom2, dist) of the active contacts of `data`."""
        n = data.ncon
        return data.contact.geom1[:n], data.contact.geom2[:n], data.contact.dist[:n]

    def read(self, data: mujoco.MjData) -> tuple[float, bool]:
        g1, g2, dist = self.contacts(data)
        pair = (self.character[g1] & self.furniture[g2]) | (self.furniture[g1] & self.character[g2])
        if not pair.any():
            return 0.0, False
        depth = float(max(0.0, -dist[pair].min()))
        supported = bool((pair & (self.support[g1] | self.support[g2]) & (dist < CONTACT_MARGIN)).any())
        return depth, supported
