"""A procedural footstep gait: walking along a planar path and turning on the spot.

Frames and units: the track's world frame, floor z = 0, +z up; metres, radians, seconds. The
root follows the path at the height the legs allow; feet are placed at footholds beside the path
(`GaitParams.foot_offset` to either side), stay planted (rolling the heel up about the toe before
lift-off) and swing on a lifted arc to the next foothold. Legs are solved later by IK
(`track.FrameTrack.qpos`), so a planted foot does not slide. Every walk and turn starts and ends
standing still with both feet planted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from ...humanoid import DOF_NAMES
from ...rotations import normalise, wrap_angle
from .ik import FOOT_BOX_HALF, SIDES, FootPlacement, max_root_height, rot_z
from .track import FrameTrack, KeyPose, rest_to_rest_spline, sample_times

_SIGN = {"right": -1.0, "left": 1.0}


@dataclass(frozen=True)
class GaitParams:
    step_length: float = 0.55  # m between consecutive footfalls along the path
    step_period: float = 0.55  # s per step
    double_support: float = 0.2  # fraction of a step with both feet down
    swing_height: float = 0.06  # m toe clearance at mid-swing
    toe_off_pitch: float = 0.3  # rad heel lift at lift-off
    foot_offset: float = 0.095  # m from the path to each foot's centre line
    walk_height: float = 0.855  # m nominal root height while walking
    arm_swing: float = 0.35  # rad shoulder swing at a full step
    turn_step_max: float = np.deg2rad(48.0)  # rad of turn per step when turning on the spot


class PlanarPath:
    """Cubic Hermite curve from p0 (heading h0) to p1 (heading h1), parametrised by arc length."""

    def __init__(self, p0, h0: float, p1, h1: float, tangent_scale: float = 1.0, samples: int = 400):
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        chord = float(np.linalg.norm(p1 - p0))
        m0 = tangent_scale * chord * np.array([np.cos(h0), np.sin(h0)])
        m1 = tangent_scale * chord * np.array([np.cos(h1), np.sin(h1)])
        u = np.linspace(0.0, 1.0, samples)[:, None]
        self.points = ((2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * m0
                       + (-2 * u**3 + 3 * u**2) * p1 + (u**3 - u**2) * m1)
        steps = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.arc = np.concatenate(([0.0], np.cumsum(steps)))
        tangents = np.gradient(self.points, axis=0)
        self.headings = np.unwrap(np.arctan2(tangents[:, 1], tangents[:, 0]))

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def point(self, s) -> np.ndarray:
        s = np.clip(s, 0.0, self.length)
        return np.stack([np.interp(s, self.arc, self.points[:, i]) for i in range(2)], axis=-1)

    def heading(self, s) -> np.ndarray:
        return np.interp(np.clip(s, 0.0, self.length), self.arc, self.headings)


def _foot_center(p: FootPlacement) -> np.ndarray:
    return np.asarray(p.toe[:2]) - FOOT_BOX_HALF[0] * np.array([np.cos(p.yaw), np.sin(p.yaw)])


def placement_at(center_xy, yaw: float) -> FootPlacement:
    """Flat foot whose box centre is at `center_xy` (floor), facing `yaw`."""
    toe = np.asarray(center_xy, float) + FOOT_BOX_HALF[0] * np.array([np.cos(yaw), np.sin(yaw)])
    return FootPlacement((float(toe[0]), float(toe[1]), 0.0), float(yaw), 0.0)


@dataclass(frozen=True)
class Step:
    side: str
    lift: float  # s
    land: float  # s
    target: FootPlacement


def _minimum_jerk(tau):
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _feet_tracks(start: KeyPose, steps: list[Step], t: np.ndarray, gait: GaitParams):
    """Toe (T, 3), yaw and pitch per side from the initial supports and the step list."""
    toe, yaw, pitch = {}, {}, {}
    for side in SIDES:
        toe[side] = np.empty((len(t), 3))
        yaw[side] = np.empty(len(t))
        pitch[side] = np.zeros(len(t))
        current = start.feet[side]
        toe[side][:] = current.toe
        yaw[side][:] = current.yaw
        for step in (s for s in steps if s.side == side):
            before_lift = t < step.lift
            swing = (t >= step.lift) & (t < step.land)
            after = t >= step.land
            # Heel roll-up about the toe during the late stance before lift-off.
            roll_start = max(step.lift - 0.5 * gait.step_period, 0.0)  # starts at rest when t = 0
            rolling = before_lift & (t >= roll_start)
            ramp = np.clip((t - roll_start) / max(step.lift - roll_start, 1e-6), 0, 1)
            pitch[side][rolling] = np.maximum(pitch[side][rolling],
                                              gait.toe_off_pitch * _minimum_jerk(ramp[rolling]))
            tau = (t[swing] - step.lift) / (step.land - step.lift)
            blend = _minimum_jerk(tau)[:, None]
            a, b = np.asarray(current.toe), np.asarray(step.target.toe)
            toe[side][swing, :2] = (1 - blend) * a[:2] + blend * b[:2]
            toe[side][swing, 2] = gait.swing_height * np.sin(np.pi * tau) ** 2
            dyaw = float(wrap_angle(step.target.yaw - current.yaw))
            yaw[side][swing] = current.yaw + blend[:, 0] * dyaw
            pitch[side][swing] = gait.toe_off_pitch * (1 - _minimum_jerk(np.clip(tau / 0.6, 0, 1)))
            toe[side][after] = step.target.toe
            yaw[side][after] = step.target.yaw
            pitch[side][after] = step.target.pitch
            current = step.target
    return toe, yaw, pitch


def _root_height(root_xy, root_yaw, toe, yaw, pitch, nominal, t) -> np.ndarray:
    """Nominal height, lowered where a foot could not be reached, smoothed."""
    from .ik import foot_targets

    limit = np.full(len(t), np.inf)
    for side in SIDES:
        ankle, _ = foot_targets(toe[side], yaw[side], pitch[side])
        limit = np.minimum(limit, max_root_height(root_xy, root_yaw, ankle, side))
    # Erode (window minimum) before smoothing, so the smoothed curve stays under the limit.
    z = minimum_filter1d(np.minimum(nominal, limit - 0.004), size=9, mode="nearest")
    z = gaussian_filter1d(z, 2.5, mode="nearest")
    return np.minimum(z, limit - 0.001)


def _assemble(start: KeyPose, t, root_xy, root_yaw, z_nominal, steps, gait, lean=0.06) -> FrameTrack:
    toe, yaw, pitch = _feet_tracks(start, steps, t, gait)
    z = _root_height(root_xy, root_yaw, toe, yaw, pitch, z_nominal, t)
    root_pos = np.column_stack((root_xy, z))
    half = 0.5 * root_yaw
    root_quat = np.column_stack((np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)))
    dof = np.tile(start.dof, (len(t), 1))
    # Arm swing opposite to the legs: how far the left foot is ahead of the right, in steps.
    forward = np.column_stack((np.cos(root_yaw), np.sin(root_yaw)))
    ahead = np.sum((toe["left"][:, :2] - toe["right"][:, :2]) * forward, axis=1) / gait.step_length
    ahead = np.clip(ahead, -1.0, 1.0)
    activity = np.clip(np.abs(ahead) * 2.0, 0.0, 1.0)
    for name, value in (("right_shoulder_y", start.dof[DOF_NAMES.index("right_shoulder_y")] - gait.arm_swing * ahead),
                        ("left_shoulder_y", start.dof[DOF_NAMES.index("left_shoulder_y")] + gait.arm_swing * ahead),
                        ("abdomen_y", start.dof[DOF_NAMES.index("abdomen_y")] + lean * activity)):
        dof[:, DOF_NAMES.index(name)] = value
    for elbow in ("right_elbow", "left_elbow"):
        dof[:, DOF_NAMES.index(elbow)] = start.dof[DOF_NAMES.index(elbow)] - 0.15 * np.abs(ahead)
    return FrameTrack(1.0 / (t[1] - t[0]), root_pos, root_quat, dof, toe, yaw, pitch)


def walk(start: KeyPose, path: PlanarPath, fps: float, gait: GaitParams = GaitParams(),
         first_side: str = "left") -> FrameTrack:
    """Walk from `start` (standing, both feet planted) along `path`, ending with feet side by side."""
    total = path.length
    count = max(int(np.ceil((total - 0.5 * gait.step_length) / gait.step_length)) + 1, 1)
    footfalls = [min(0.5 * gait.step_length + i * gait.step_length, total) for i in range(count)]
    if footfalls[-1] < total - 1e-9:
        footfalls.append(total)
    footfalls.append(total)  # closing step beside the last
    other = {"left": "right", "right": "left"}
    period, steps, side = gait.step_period, [], first_side
    for i, sigma in enumerate(footfalls):
        center = path.point(sigma) + _SIGN[side] * gait.foot_offset * np.array(
            [-np.sin(path.heading(sigma)), np.cos(path.heading(sigma))])
        land = (i + 1) * period
        steps.append(Step(side, land - (1 - gait.double_support) * period, land,
                          placement_at(center, float(path.heading(sigma)))))
        side = other[side]
    knots = [0.0] + [s.land for s in steps]
    progress = [0.0] + [0.5 * (a + b) for a, b in zip([0.0] + footfalls[:-1], footfalls)]
    progress[-1] = total
    t = sample_times(knots[-1], fps)
    s = np.clip(rest_to_rest_spline(np.array(knots), np.maximum.accumulate(progress))(t), 0, total)
    root_xy = path.point(s)
    start_xy = np.asarray(start.root_pos[:2])
    offset = (start_xy - path.point(0.0))[None, :] * (1.0 - _minimum_jerk(t / period))[:, None]
    root_yaw = path.heading(s)
    ramp = np.minimum(_minimum_jerk(t / period), _minimum_jerk((t[-1] - t) / period))
    z_nominal = start.root_pos[2] + (gait.walk_height - start.root_pos[2]) * ramp
    return _assemble(start, t, root_xy + offset, root_yaw, z_nominal, steps, gait)


def turn_in_place(start: KeyPose, final_feet: dict[str, FootPlacement], final_root_xy,
                  final_yaw: float, final_height: float, fps: float,
                  gait: GaitParams = GaitParams()) -> FrameTrack:
    """Step around on the spot from `start` to the given final foot placements and root pose."""
    start_yaw = float(np.arctan2(*_heading_vector(start.root_quat)[::-1]))
    delta = float(wrap_angle(final_yaw - start_yaw))
    turning_steps = max(int(np.ceil(abs(delta) / gait.turn_step_max)), 1)
    lead = "left" if delta >= 0 else "right"
    other = {"left": "right", "right": "left"}
    period = gait.step_period
    sides = [lead if j % 2 == 0 else other[lead] for j in range(turning_steps)]
    sides.append(other[sides[-1]])  # closing step: both feet end on their final placements
    start_xy, final_xy = np.asarray(start.root_pos[:2], float), np.asarray(final_root_xy, float)
    offset = np.mean([abs(_lateral(p, final_xy, final_yaw)) for p in final_feet.values()])
    steps, yaws = [], [start_yaw]
    for j, side in enumerate(sides):
        fraction = min((j + 1) / turning_steps, 1.0)
        yaw = start_yaw + delta * fraction
        land = (j + 1) * period
        if fraction >= 1.0 and side in final_feet:
            target = final_feet[side]
        else:
            xy = start_xy + fraction * (final_xy - start_xy)
            lateral = _SIGN[side] * offset * np.array([-np.sin(yaw), np.cos(yaw)])
            target = placement_at(xy + lateral, yaw)
        steps.append(Step(side, land - (1 - gait.double_support) * period, land, target))
        yaws.append(yaw)
    knots = np.array([0.0] + [s.land for s in steps])
    t = sample_times(float(knots[-1]), fps)
    yaw_track = rest_to_rest_spline(knots, np.array(yaws))(t)
    blend = rest_to_rest_spline(knots, np.linspace(0, 1, len(knots)))(t)[:, None]
    root_xy = (1 - blend) * start_xy + blend * final_xy
    z_nominal = start.root_pos[2] + (final_height - start.root_pos[2]) * blend[:, 0]
    dip = 0.015 * np.sin(np.pi * blend[:, 0])
    return _assemble(start, t, root_xy, yaw_track, z_nominal - dip, steps, gait, lean=0.0)


def _heading_vector(quat) -> np.ndarray:
    from ...rotations import quat_rotate

    x_axis = quat_rotate(np.asarray(quat, float), np.array([1.0, 0.0, 0.0]))
    return normalise(x_axis[:2])


def _lateral(p: FootPlacement, root_xy, yaw) -> float:
    rel = _foot_center(p) - np.asarray(root_xy)
    return float(rel @ (rot_z(yaw)[:2, 1]))
