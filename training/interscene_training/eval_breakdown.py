"""Evaluation results broken down: get-ups by how the character sat when the trial started, and
object tasks by the furniture object of each trial and by its category and seat height.

Why: the seated root of a high stool (~0.75-0.8 m) is close to the standing root height (0.89 m),
so standing up from it takes hardly more than straightening; from a chair (seated root ~0.6-0.7 m)
the character has to bring its weight over the feet and lift it; and on a deep seat the sit policy
often sits with its legs stretched out, the feet raised off the floor, from where it has to bring
the legs down first. A single success rate over a database that mixes these hides which of them a
policy can do.

By the start (get-ups from sitting). Rows: first the starts with raised feet (mean foot
body-origin height above `RAISED_FEET_HEIGHT`), then the others by the start root height (m, world
frame, the floor at z = 0) in `SEAT_HEIGHT_BANDS`. Each row: label, trials, and the shares of those trials with success, upright
success, held success and a fall (as `evaluate.EvalResult` defines them).

By the seat (object tasks): rows per category and seat-top height band (`SEAT_TOP_BANDS`, m
above the floor), e.g. "chair, seat 0.50-0.60 m": the sit clips of list format -4 and older sat
on the front edge of seats from ~0.5 m up, outside the sit target's radius.

By the start heading (object tasks from standing: the ring and approach starts): rows per band
of the angle between the character's heading at the start (the yaw of the root's local x axis)
and the horizontal direction from its root to the target (`HEADING_BANDS`, degrees in [0, 180]).
From the paper's ring the character starts facing any way; a policy that has to turn around
before it walks can fall in the turn, which a single success rate does not show.

By the start distance (the same starts): rows per band of the horizontal distance from the root
to the target at the start (`DISTANCE_BANDS`, m); the paper's ring spans 1-5 m, and a policy that
sits from close by may still lose its way over a few metres.
"""

from __future__ import annotations

import numpy as np

from interscene_core.rotations import wrap_angle

SEAT_HEIGHT_BANDS = ((0.0, 0.6), (0.6, 0.7), (0.7, np.inf))
"""[low, high) start root heights (m) of the feet-down starts: low seats, chairs, high stools."""

RAISED_FEET_HEIGHT = 0.2
"""m: feet above this (standing and seated on the floor: ~0.05-0.06 m) are off the floor."""

RATES = ("success_rate", "upright_success_rate", "held_success_rate", "fall_rate")
OBJECT_RATES = ("success_rate", "upright_success_rate", "lying_success_rate", "held_success_rate", "fall_rate")
OBJECT_HEADERS = {"success_rate": "success", "upright_success_rate": "upright", "lying_success_rate": "lying",
                  "held_success_rate": "held", "fall_rate": "falls"}


def band_label(low: float, high: float) -> str:
    root = f"root < {high:.2f} m" if low <= 0 else f"root >= {low:.2f} m" if not np.isfinite(high) else \
        f"root {low:.2f}-{high:.2f} m"
    return "feet down, " + root


RAISED_LABEL = f"feet raised (> {RAISED_FEET_HEIGHT:.2f} m)"


def start_breakdown(start_height: np.ndarray, start_feet_height: np.ndarray, success: np.ndarray,
                    upright: np.ndarray, held: np.ndarray | None, fell: np.ndarray) -> list[dict]:
    """Rows (module docstring) from per-trial arrays (n,): start root and mean foot heights (m), and
    the outcomes; rows without trials are kept with 0 trials and None rates."""
    raised = start_feet_height > RAISED_FEET_HEIGHT
    groups = [(RAISED_LABEL, raised)] + [(band_label(low, high), ~raised & (start_height >= low)
                                          & (start_height < high)) for low, high in SEAT_HEIGHT_BANDS]
    rows = []
    for label, mine in groups:
        count = int(mine.sum())
        values = (success, upright, held, fell)
        rates = {name: (float(v[mine].mean()) if count and v is not None else None)
                 for name, v in zip(RATES, values)}
        rows.append({"band": label, "trials": count} | rates)
    return rows


def combine_breakdowns(breakdowns: list[list[dict]]) -> list[dict]:
    """Trial-weighted merge of several seeds' rows (same bands, same order)."""
    rows = []
    for parts in zip(*breakdowns):
        trials = sum(p["trials"] for p in parts)
        row = {"band": parts[0]["band"], "trials": trials}
        for name in RATES:
            weighted = [(p[name], p["trials"]) for p in parts if p[name] is not None and p["trials"]]
            row[name] = (sum(v * t for v, t in weighted) / sum(t for _, t in weighted)) if weighted else None
        rows.append(row)
    return rows


def breakdown_markdown(rows: list[dict]) -> str:
    def cell(value):
        return "n/a" if value is None else f"{value:.1%}"

    lines = ["| start | trials | success | upright | held | falls |",
             "|---|---:|---:|---:|---:|---:|"]
    for row in rows:
        lines.append(f"| {row['band']} | {row['trials']} | " + " | ".join(cell(row[k]) for k in RATES) + " |")
    return "\n".join(lines) + "\n"


def object_label(category: str, dimensions: dict[str, float]) -> str:
    """`category` with its dimensions (m, two decimals, the builder's names): one row's name."""
    sizes = ", ".join(f"{k} {v:.2f}" for k, v in dimensions.items())
    return f"{category} {sizes}" if sizes else category


def object_breakdown(labels: list[str], outcomes: dict[str, np.ndarray | None]) -> list[dict]:
    """Rows {"object", "trials", <rate>...} per distinct label of `labels` (one per trial, in the
    order they first appear): the share of its trials with each outcome of `outcomes` (name in
    OBJECT_RATES -> (n,) bool, or None where the task does not judge it, giving None rates)."""
    labels_array = np.asarray(labels, dtype=object)
    rows = []
    for label in dict.fromkeys(labels):
        mine = labels_array == label
        rates = {name: (None if outcomes.get(name) is None else float(outcomes[name][mine].mean()))
                 for name in OBJECT_RATES}
        rows.append({"object": label, "trials": int(mine.sum())} | rates)
    return rows


def combine_object_breakdowns(breakdowns: list[list[dict]]) -> list[dict]:
    """Trial-weighted merge of several seeds' object rows by their label."""
    merged: dict[str, list[dict]] = {}
    for rows in breakdowns:
        for row in rows:
            merged.setdefault(row["object"], []).append(row)
    out = []
    for label, parts in merged.items():
        trials = sum(p["trials"] for p in parts)
        row = {"object": label, "trials": trials}
        for name in OBJECT_RATES:
            weighted = [(p[name], p["trials"]) for p in parts if p.get(name) is not None]
            row[name] = sum(v * t for v, t in weighted) / sum(t for _, t in weighted) if weighted else None
        out.append(row)
    return out


SEAT_TOP_BANDS = ((0.0, 0.5), (0.5, 0.6), (0.6, np.inf))
"""[low, high) seat-top heights (m) of `seat_labels`."""


def seat_labels(categories: list[str], seat_heights: list[float | None]) -> list[str]:
    """Per trial: "<category>, seat <band>" (`SEAT_TOP_BANDS`), or the category alone where the
    object has no seat height."""
    out = []
    for category, height in zip(categories, seat_heights):
        band = None if height is None else next(b for b in SEAT_TOP_BANDS if b[0] <= height < b[1])
        out.append(category if band is None else f"{category}, seat " + (
            f"< {band[1]:.2f} m" if band[0] <= 0 else f">= {band[0]:.2f} m" if not np.isfinite(band[1])
            else f"{band[0]:.2f}-{band[1]:.2f} m"))
    return out


def seat_breakdown(categories: list[str], seat_heights: list[float | None],
                   outcomes: dict[str, np.ndarray | None]) -> list[dict]:
    """`object_breakdown` rows over `seat_labels`, sorted by label."""
    return sorted(object_breakdown(seat_labels(categories, seat_heights), outcomes), key=lambda r: r["object"])


def object_breakdown_markdown(rows: list[dict], header: str = "object") -> str:
    """The rows as a markdown table; rates that no row has are left out."""
    names = [n for n in OBJECT_RATES if any(r.get(n) is not None for r in rows)]
    lines = [f"| {header} | trials | " + " | ".join(OBJECT_HEADERS[n] for n in names) + " |",
             "|---|---:|" + "---:|" * len(names)]
    for row in rows:
        cells = ["n/a" if row.get(n) is None else f"{row[n]:.1%}" for n in names]
        lines.append(f"| {row['object']} | {row['trials']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


HEADING_BANDS = ((0.0, 45.0), (45.0, 90.0), (90.0, 135.0), (135.0, 180.0))
"""[low, high) start heading errors (deg) of `heading_labels`; 180 itself falls in the last band."""


def heading_errors(root_xy: np.ndarray, heading: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """Per trial (n,): the absolute angle (deg, in [0, 180]) between the heading `heading` (n,)
    (rad, world yaw) and the direction from `root_xy` (n, 2) to `target_xy` (n, 2), world frame."""
    to_target = np.asarray(target_xy, dtype=float) - np.asarray(root_xy, dtype=float)
    bearing = np.arctan2(to_target[:, 1], to_target[:, 0])
    wrapped = wrap_angle(np.asarray(heading, dtype=float) - bearing)
    return np.degrees(np.abs(wrapped))


def _band_labels(values: np.ndarray, bands, label) -> list[str]:
    """Per value: `label(low, high)` of the first [low, high) band holding it, else of the last band."""
    return [label(*next((b for b in bands if b[0] <= v < b[1]), bands[-1])) for v in np.asarray(values, dtype=float)]


def heading_labels(errors_deg: np.ndarray) -> list[str]:
    """Per trial: "heading error <low>-<high> deg" of its `HEADING_BANDS` band."""
    return _band_labels(errors_deg, HEADING_BANDS, lambda low, high: f"heading error {low:03.0f}-{high:03.0f} deg")


def heading_breakdown(errors_deg: np.ndarray, outcomes: dict[str, np.ndarray | None]) -> list[dict]:
    """`object_breakdown` rows over `heading_labels`, sorted by band; bands without trials are left out."""
    return sorted(object_breakdown(heading_labels(errors_deg), outcomes), key=lambda r: r["object"])


DISTANCE_BANDS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, np.inf))
"""[low, high) horizontal start distances (m) from the root to the target of `distance_labels`."""


def start_distances(root_xy: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """Per trial (n,): the horizontal distance (m) from `root_xy` (n, 2) to `target_xy` (n, 2)."""
    return np.linalg.norm(np.asarray(target_xy, dtype=float) - np.asarray(root_xy, dtype=float), axis=1)


def distance_labels(distances_m: np.ndarray) -> list[str]:
    """Per trial: "start distance <low>-<high> m" of its `DISTANCE_BANDS` band ("<low>+ m" for the last)."""
    def label(low, high):
        return f"start distance {low:.0f}+ m" if np.isinf(high) else f"start distance {low:.0f}-{high:.0f} m"
    return _band_labels(distances_m, DISTANCE_BANDS, label)


def distance_breakdown(distances_m: np.ndarray, outcomes: dict[str, np.ndarray | None]) -> list[dict]:
    """`object_breakdown` rows over `distance_labels`, sorted by band; bands without trials are left out."""
    return sorted(object_breakdown(distance_labels(distances_m), outcomes), key=lambda r: r["object"])
