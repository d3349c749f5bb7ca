"""Rotation helpers in pure numpy, vectorised over any leading dimensions.

Quaternions are (w, x, y, z), MuJoCo's order, Hamilton product, and rotate vectors actively:
v_world = q ⊗ v_local ⊗ q*. Rotation vectors (exponential map) are axis · angle in radians.
The ground plane is xy, +z is up; "heading" is the yaw of a body's local +x axis.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def normalise(v: np.ndarray, eps: float = _EPS) -> np.ndarray:
    """Divide `v` by its norm over the last axis; vectors shorter than `eps` are returned unchanged."""
    v = np.asarray(v, dtype=np.float64)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm < eps, 1.0, norm)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (size 3), broadcasting; ~3x faster than np.cross on small arrays."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (apply b first, then a)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate((q[..., :1], -q[..., 1:]), axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate 3-vectors `v` by unit quaternions `q` (broadcasting over leading dims)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) whose columns are the rotated x, y, z axes."""
    w, x, y, z = np.moveaxis(normalise(q), -1, 0)
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), axis=-1),
            np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), axis=-1),
            np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), axis=-1),
        ),
        axis=-2,
    )


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) from rotation matrices (..., 3, 3); robust for all angles."""
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate solutions, each well conditioned where its leading component is large.
    candidates = np.stack(
        (
            np.stack((1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                      m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]), axis=-1),
            np.stack((m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                      m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]), axis=-1),
            np.stack((m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                      1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]), axis=-1),
            np.stack((m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                      m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22), axis=-1),
        ),
        axis=-2,
    )
    best = np.argmax(np.stack((m00 + m11 + m22, m00, m11, m22), axis=-1), axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    q = normalise(q)
    return np.where(q[..., :1] < 0, -q, q)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation of `angle` radians about `axis` (normalised here; any length > 0)."""
    axis = normalise(axis)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate((np.cos(half), np.sin(half) * axis), axis=-1)


def exp_map_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vector (axis · angle, rad) to unit quaternion; exact and smooth near zero."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    small = angle < 1e-6
    # sin(angle/2)/angle, with its Taylor series where the division would lose precision.
    sinc_half = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate((np.cos(half), sinc_half * rotvec), axis=-1)


def quat_to_exp_map(q: np.ndarray) -> np.ndarray:
    """Unit quaternion to rotation vector with angle in [0, π] (q and -q give the same result)."""
    q = normalise(q)
    q = np.where(q[..., :1] < 0, -q, q)
    w = q[..., :1]
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-6
    scale = np.where(small, 2.0 / np.maximum(w, _EPS), angle / np.where(small, 1.0, s))
    return scale * xyz


def quat_to_tan_norm(q: np.ndarray) -> np.ndarray:
    """The "6D" rotation feature: rotated local x axis then rotated local z axis (..., 6)."""
    q = np.asarray(q, dtype=np.float64)
    shape = q.shape[:-1] + (3,)
    x_axis = quat_rotate(q, np.broadcast_to((1.0, 0.0, 0.0), shape))
    z_axis = quat_rotate(q, np.broadcast_to((0.0, 0.0, 1.0), shape))
    return np.concatenate((x_axis, z_axis), axis=-1)


def wrap_angle(angle):
    """`angle` (rad, any shape) wrapped into [-pi, pi): the one angle-wrap of the code base."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def heading_angle(q: np.ndarray) -> np.ndarray:
    """Yaw (rad, about world +z, 0 = facing +x) of the rotated local x axis projected on the ground."""
    q = np.asarray(q, dtype=np.float64)
    x_axis = quat_rotate(q, np.broadcast_to((1.0, 0.0, 0.0), q.shape[:-1] + (3,)))
    return np.arctan2(x_axis[..., 1], x_axis[..., 0])


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    half = 0.5 * yaw
    zeros = np.zeros_like(half)
    return np.stack((np.cos(half), zeros, zeros, np.sin(half)), axis=-1)


def heading_quat(q: np.ndarray) -> np.ndarray:
    """Yaw-only rotation about +z by `heading_angle(q)`."""
    return _yaw_quat(heading_angle(q))


def heading_quat_inv(q: np.ndarray) -> np.ndarray:
    """Inverse of `heading_quat(q)`: maps world vectors into the heading frame (facing = +x)."""
    return _yaw_quat(-heading_angle(q))
