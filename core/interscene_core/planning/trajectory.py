"""Timed trajectories along planned paths, and the trajectory-following goal.

A path (K, 2) (world xy, m) becomes samples every ``dt`` s (0.1 s default, the paper's spacing)
at a walking ``speed`` (m/s): positions, times (s from the start), headings (rad about +z,
0 = facing +x: the direction of travel) and speeds. The last sample is the path's end at the
trajectory's duration (the final interval may be shorter than ``dt``).

Corner slow-down (on by default): the speed at arc length s is
``speed * clip(1 - turn(s) / pi, min_speed_fraction, 1)`` where ``turn(s)`` sums the absolute
heading changes of the path's vertices weighted by a triangle of half-width
``corner_window / 2`` centred on s. A sharp 90 degree corner thus halves the speed at the
corner and a U-turn drops it to ``min_speed_fraction``; rounded corners spread the same turn
over their arc. A straight path is walked at exactly ``speed``.

Start ramp (``start_speed`` given): the speed is also capped at
``sqrt(start_speed^2 + 2 * start_acceleration * s)``, so a character that starts from rest
(``start_speed = 0``) is not behind its path from the first step: at 1.5 m/s^2 (the default, the
ramp of the follow policy's training paths) a 1 m/s path is 0.33 m long after its first 0.67 s
instead of 0.67 m. Without ``start_speed`` (None) the path is at full speed from its first sample.

Stop ramp (``stop_deceleration`` given): the speed is also capped at
``sqrt(2 * stop_deceleration * (length - s))``, so the path comes to rest at its end instead of
arriving at walking speed: at 1.5 m/s^2 (the default of the planner, the ramp of the follow
policy's training stops) a 1 m/s path slows over its last 0.33 m and takes 0.33 s longer. The
skill a follow step hands over to (sit, lie) starts from rest in training. Without it (None) the
path keeps its speed to the end.

:func:`future_targets` gives the navigation controller's goal: 10 root xy points 0.1 s apart
starting at the query time (the paper's {p_t, ..., p_t+9}), interpolated in time and holding
the final point beyond the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..rotations import wrap_angle

ARC_STEP = 0.01
"""m: arc-length step of the numerical time integration."""

START_ACCELERATION = 1.5
"""m/s^2: default start ramp (the follow task's `acceleration` between speeds)."""

STOP_DECELERATION = 1.5
"""m/s^2: the planner's default stop ramp (the follow task's `acceleration`, which also ramps its stops)."""


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """Samples of a root trajectory: ``times`` (T,) s, ``positions`` (T, 2) m, ``headings`` (T,)
    rad, ``speeds`` (T,) m/s; ``dt`` the nominal sample spacing (s)."""

    times: np.ndarray
    positions: np.ndarray
    headings: np.ndarray
    speeds: np.ndarray
    dt: float

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def position_at(self, t) -> np.ndarray:
        """Root xy at time(s) ``t`` (s), linear between samples, clamped to [0, duration]."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        x = np.interp(t, self.times, self.positions[:, 0])
        y = np.interp(t, self.times, self.positions[:, 1])
        return np.stack([x, y], axis=-1)


def _arc_lengths(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _vertex_turns(points: np.ndarray) -> np.ndarray:
    """Absolute heading change (rad) at each interior vertex, (K-2,)."""
    d = np.diff(points, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    return np.abs(wrap_angle(np.diff(heading)))


def _point_at(points: np.ndarray, arc: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 2) and segment headings (N,) at arc lengths ``s`` along the polyline."""
    seg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(points) - 2)
    length = np.maximum(arc[seg + 1] - arc[seg], 1e-12)
    frac = np.clip((s - arc[seg]) / length, 0.0, 1.0)[:, None]
    pos = points[seg] + frac * (points[seg + 1] - points[seg])
    d = points[seg + 1] - points[seg]
    return pos, np.arctan2(d[:, 1], d[:, 0])


def time_path(path, speed: float = 1.0, dt: float = 0.1, slow_corners: bool = True,
              corner_window: float = 0.6, min_speed_fraction: float = 0.3, start_speed: float | None = None,
              start_acceleration: float = START_ACCELERATION,
              stop_deceleration: float | None = None) -> TimedTrajectory:
    """Time a polyline (K, 2) at ``speed`` m/s with samples every ``dt`` s; ``start_speed`` (m/s,
    None = no ramp) starts it with a ramp at ``start_acceleration`` m/s^2, ``stop_deceleration``
    (m/s^2, None = no ramp) brings it to rest at its end (see module doc)."""
    if not (speed > 0 and dt > 0 and math.isfinite(speed) and math.isfinite(dt)):
        raise ValueError(f"speed and dt must be positive and finite, got {speed}, {dt}")
    if start_speed is not None and not (start_speed >= 0 and start_acceleration > 0
                                        and math.isfinite(start_speed) and math.isfinite(start_acceleration)):
        raise ValueError(f"start_speed must be >= 0 and start_acceleration > 0, both finite, "
                         f"got {start_speed}, {start_acceleration}")
    if stop_deceleration is not None and not (stop_deceleration > 0 and math.isfinite(stop_deceleration)):
        raise ValueError(f"stop_deceleration must be > 0 and finite, got {stop_deceleration}")
    points = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("empty path")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
    points = points[keep]
    if len(points) == 1:
        return TimedTrajectory(np.zeros(1), points.copy(), np.zeros(1), np.zeros(1), dt)
    arc = _arc_lengths(points)
    total = float(arc[-1])
    s = np.linspace(0.0, total, max(2, int(math.ceil(total / ARC_STEP)) + 1))
    v = np.full_like(s, speed)
    if slow_corners and len(points) > 2:
        half = corner_window / 2
        weight = np.clip(1.0 - np.abs(s[:, None] - arc[None, 1:-1]) / half, 0.0, None)
        turn = weight @ _vertex_turns(points)
        v = speed * np.clip(1.0 - turn / math.pi, min_speed_fraction, 1.0)
    if start_speed is not None:
        v = np.minimum(v, np.sqrt(start_speed ** 2 + 2.0 * start_acceleration * s))
    if stop_deceleration is not None:
        v = np.minimum(v, np.sqrt(2.0 * stop_deceleration * (total - s)))
    t_of_s = np.concatenate([[0.0], np.cumsum(np.diff(s) / (0.5 * (v[1:] + v[:-1])))])
    duration = float(t_of_s[-1])
    times = np.arange(0.0, duration, dt)
    if len(times) == 0 or duration - times[-1] > 1e-9:
        times = np.append(times, duration)
    else:
        times[-1] = duration
    s_samples = np.interp(times, t_of_s, s)
    positions, headings = _point_at(points, arc, s_samples)
    positions[-1] = points[-1]
    return TimedTrajectory(times, positions, headings, np.interp(s_samples, s, v), dt)


def future_targets(traj: TimedTrajectory, t: float, n: int = 10, dt: float = 0.1) -> np.ndarray:
    """(n, 2) root xy targets at times t, t + dt, ..., t + (n-1) dt (s) along ``traj``; times past
    the end hold the final point, times before 0 the first."""
    return traj.position_at(t + dt * np.arange(n))
