"""Post-processing of planned polylines in a :class:`FreeSpace`: shortcuts and rounded corners.

Points are world xy (m). Every step keeps the path collision-free by checking each new segment
exactly (:meth:`FreeSpace.segment_free`); :func:`postprocess` re-checks the final polyline and
falls back to the shortcut path if the rounded one does not pass.

Rounding: each corner gets the circular fillet tangent to both segments at the longest cut-back
``d`` (from ``max_cut`` down, in steps) whose sampled arc is free; d <= half of each adjacent
segment so fillets never overlap. A corner that touches an inflated footprint (the usual case
for a shortest path) has no free fillet and stays sharp.
"""

from __future__ import annotations

import math

import numpy as np

from .free_space import FreeSpace

ARC_STEP = 0.05
"""m: longest chord of a sampled fillet arc."""

CUT_FRACTIONS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1)
"""Cut-backs tried per corner, as fractions of the largest allowed one."""

MIN_TURN_RAD = math.radians(1.0)
"""Corners turning less than this are left alone."""


def remove_duplicates(points, tolerance: float = 1e-9) -> np.ndarray:
    """Drop points closer than ``tolerance`` m to the previous kept one; the last point given
    always ends the result."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return p.copy()
    out = [p[0]]
    for q in p[1:]:
        if np.linalg.norm(q - out[-1]) > tolerance:
            out.append(q)
    if len(out) > 1 or len(p) == 1:
        out[-1] = p[-1]
    return np.array(out)


def shortcut(points, free: FreeSpace) -> np.ndarray:
    """Greedy string pulling: from each kept vertex jump to the farthest later vertex that is
    reachable in a straight free line. Deterministic; the result never is longer than the input."""
    p = remove_duplicates(points)
    if len(p) <= 2:
        return p
    kept, i = [0], 0
    while i < len(p) - 1:
        later = np.arange(i + 1, len(p))
        visible = free.segment_free(np.repeat(p[i:i + 1], len(later), axis=0), p[later])
        visible[0] = True                      # the input's own segment (assumed free)
        i = int(later[np.flatnonzero(visible)[-1]])
        kept.append(i)
    return p[kept]


def _fillet(prev: np.ndarray, corner: np.ndarray, nxt: np.ndarray, cut: float) -> np.ndarray | None:
    """Arc points (tangent point in, ..., tangent point out) rounding ``corner``; None if straight."""
    u_in = corner - prev
    u_out = nxt - corner
    u_in, u_out = u_in / np.linalg.norm(u_in), u_out / np.linalg.norm(u_out)
    turn = math.atan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], float(u_in @ u_out))
    if abs(turn) < MIN_TURN_RAD:
        return None
    radius = cut / math.tan(abs(turn) / 2)
    left = np.array([-u_in[1], u_in[0]]) * math.copysign(1.0, turn)  # toward the arc centre
    t_in = corner - cut * u_in
    centre = t_in + radius * left
    count = max(2, int(math.ceil(radius * abs(turn) / ARC_STEP)))
    start_angle = math.atan2(t_in[1] - centre[1], t_in[0] - centre[0])
    angles = start_angle + np.linspace(0.0, turn, count + 1)
    return centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])


def round_corners(points, free: FreeSpace, max_cut: float = 0.4) -> np.ndarray:
    """Replace each corner of a free polyline by the widest free circular fillet (see module doc)."""
    p = remove_duplicates(points)
    if len(p) <= 2 or max_cut <= 0:
        return p
    seg_len = np.linalg.norm(np.diff(p, axis=0), axis=1)
    out = [p[0]]
    for k in range(1, len(p) - 1):
        allowed = min(max_cut, 0.5 * seg_len[k - 1], 0.5 * seg_len[k])
        arcs = [_fillet(p[k - 1], p[k], p[k + 1], allowed * fraction) for fraction in CUT_FRACTIONS]
        if arcs[0] is None:                    # (nearly) straight: keep the vertex
            out.append(p[k])
            continue
        # One exact check for every candidate: the lead-in from the last kept point, then the arc.
        chains = [np.vstack([out[-1], arc]) for arc in arcs]
        owner = np.concatenate([np.full(len(c) - 1, i) for i, c in enumerate(chains)])
        ok = free.segment_free(np.vstack([c[:-1] for c in chains]), np.vstack([c[1:] for c in chains]))
        widest_free = next((i for i in range(len(arcs)) if ok[owner == i].all()), None)
        if widest_free is None:
            out.append(p[k])
        else:
            out.extend(arcs[widest_free])
    out.append(p[-1])
    return remove_duplicates(np.array(out))


def postprocess(points, free: FreeSpace, smooth: bool = True,
                max_cut: float = 0.4) -> tuple[np.ndarray, np.ndarray, bool]:
    """(final, shortcut, smoothed): shortcut the path, then round its corners if ``smooth`` and
    the rounded path passes a final exact check; otherwise final = the shortcut path."""
    simplified = shortcut(points, free)
    if not smooth:
        return simplified, simplified, False
    rounded = round_corners(simplified, free, max_cut)
    if len(rounded) > len(simplified) and free.path_free(rounded):
        return rounded, simplified, True
    return simplified, simplified, False


def densify(points, spacing: float = 0.01) -> np.ndarray:
    """Points along a polyline no more than ``spacing`` m apart (for dense collision checks)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    pieces = []
    for a, b in zip(p[:-1], p[1:]):
        count = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        pieces.append(a + np.linspace(0.0, 1.0, count, endpoint=False)[:, None] * (b - a))
    pieces.append(p[-1:])
    return np.vstack(pieces)
