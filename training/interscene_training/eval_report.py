"""The evaluation report: the seeds' results combined (trial-weighted) and written as a markdown
table with the breakdowns (`eval_breakdown.py`), and the per-trial records as CSV. Rates are
shares in [0, 1], times in s, errors and penetrations in mm, distances in m; None where the task
does not judge a metric or no trial succeeded."""

from __future__ import annotations

import numpy as np

from .eval_breakdown import (breakdown_markdown, combine_breakdowns, combine_object_breakdowns,
                             object_breakdown_markdown)

METRICS = (("success_rate", "success", "{:.1%}"), ("upright_success_rate", "upright success", "{:.1%}"),
           ("lying_success_rate", "lying success", "{:.1%}"),
           ("held_success_rate", "held success (scheduler)", "{:.1%}"),
           ("mean_time_s", "time (s)", "{:.2f}"),
           ("mean_error_mm", "error (mm)", "{:.1f}"), ("fall_rate", "falls", "{:.1%}"),
           ("mean_max_penetration_mm", "max penetration (mm, mean)", "{:.1f}"),
           ("penetration_over_2cm_rate", "penetration > 2 cm", "{:.1%}"),
           ("mean_foot_sliding_mm_s", "foot sliding (mm/s)", "{:.1f}"),
           ("mean_closest_m", "closest to target (m, mean)", "{:.2f}"),
           ("mean_time_to_fall_s", "time to fall (s, mean)", "{:.1f}"))


def combine(results: list[dict]) -> dict:
    """Trial-weighted means of seeds' results (time and error weighted by their successes)."""
    trials = np.array([r["trials"] for r in results], dtype=float)
    out = {"trials": int(trials.sum())}
    for key, _, _ in METRICS:
        values = np.array([np.nan if r.get(key) is None else r[key] for r in results], dtype=float)
        weights = trials * (np.array([r["success_rate"] for r in results]) if key in ("mean_time_s", "mean_error_mm")
                            else 1.0)
        keep = np.isfinite(values) & (weights > 0)
        out[key] = float(np.average(values[keep], weights=weights[keep])) if keep.any() else None
    out["max_penetration_mm"] = max((r["max_penetration_mm"] for r in results
                                     if r.get("max_penetration_mm") is not None), default=None)
    if all(r.get("by_start") for r in results):
        out["by_start"] = combine_breakdowns([r["by_start"] for r in results])
    if all(r.get("by_object") for r in results):
        out["by_object"] = combine_object_breakdowns([r["by_object"] for r in results])
    for key in ("by_seat", "by_heading", "by_distance"):  # banded rows: kept in band order
        if all(r.get(key) for r in results):
            out[key] = sorted(combine_object_breakdowns([r[key] for r in results]), key=lambda r: r["object"])
    return out


def markdown_table(results: list[dict], total: dict, title: str) -> str:
    def cell(value, fmt):
        return "n/a" if value is None else fmt.format(value)

    rows = results + [dict(total, seed="all")]
    metrics = [m for m in METRICS if any(row.get(m[0]) is not None for row in rows)]  # n/a everywhere: left out
    lines = [f"### {title}", "", "| seed | trials | " + " | ".join(h for _, h, _ in metrics) + " |",
             "|---|---:|" + "---:|" * len(metrics)]
    for row in rows:
        lines.append(f"| {row['seed']} | {row['trials']} | "
                     + " | ".join(cell(row.get(k), f) for k, _, f in metrics) + " |")
    if total.get("by_start"):
        lines += ["", "By the seated start: feet raised, or by the root height (all seeds):", "",
                  breakdown_markdown(total["by_start"]).rstrip("\n")]
    if total.get("by_seat"):
        lines += ["", "By the category and seat-top height (all seeds):", "",
                  object_breakdown_markdown(total["by_seat"], header="seat").rstrip("\n")]
    if total.get("by_heading"):
        lines += ["", "By the start heading's angle to the target (all seeds):", "",
                  object_breakdown_markdown(total["by_heading"], header="start").rstrip("\n")]
    if total.get("by_distance"):
        lines += ["", "By the start distance to the target (all seeds):", "",
                  object_breakdown_markdown(total["by_distance"], header="start").rstrip("\n")]
    if total.get("by_object"):
        lines += ["", "By the furniture object (all seeds):", "",
                  object_breakdown_markdown(total["by_object"]).rstrip("\n")]
    return "\n".join(lines) + "\n"


TRIAL_COLUMNS = ("seed", "trial", "object", "start_distance_m", "start_heading_error_deg", "start_root_height_m",
                 "start_feet_height_m", "success", "upright", "lying", "held", "fell", "first_success_s",
                 "closest_m", "error_mm", "time_to_fall_s", "max_penetration_mm")
"""Per-trial CSV (`write_trials_csv`): the seed and trial index; the furniture object the trial
started on (pool index, category, dimensions in m); the start's horizontal root-target distance (m)
and heading error (deg; trials that start standing), root height and mean foot body-origin height
(m, world frame, floor at z = 0); the outcomes as `evaluate.EvalResult` defines them (empty where
the task has none); the first success time (s), closest root-target distance (m), error while
inside the radius (mm), first fall time (s; the episode length if none) and deepest overlap with
the furniture (mm)."""


def trial_records(object_labels, start_distance, start_heading_error, start_height, start_feet_height, success,
                  upright, lying, held, fell, first_time, closest, min_error, fall_time, depth) -> list[dict]:
    """One dict per trial with the `eval_report.TRIAL_COLUMNS` (None where the task has no such figure);
    `object_labels`: per trial the label of the object it started on, or None without objects."""
    def at(values, i, scale=1.0):
        if values is None or not np.isfinite(values[i]):
            return None
        return round(float(values[i]) * scale, 4)

    def flag(values, i):
        return None if values is None else bool(values[i])

    return [{"trial": i, "object": None if object_labels is None else object_labels[i],
             "start_distance_m": at(start_distance, i), "start_heading_error_deg": at(start_heading_error, i),
             "start_root_height_m": at(start_height, i), "start_feet_height_m": at(start_feet_height, i),
             "success": bool(success[i]), "upright": flag(upright, i), "lying": flag(lying, i), "held": flag(held, i),
             "fell": bool(fell[i]), "first_success_s": at(first_time, i), "closest_m": at(closest, i),
             "error_mm": at(min_error, i, 1000.0), "time_to_fall_s": at(fall_time, i),
             "max_penetration_mm": at(depth, i, 1000.0)} for i in range(len(success))]


def write_trials_csv(records: list[dict], path) -> None:
    """`records` (dicts with the `TRIAL_COLUMNS`) as CSV, booleans as 0/1 and missing values empty."""
    import csv

    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRIAL_COLUMNS)
        for record in records:
            writer.writerow(["" if record.get(c) is None else int(record[c]) if isinstance(record[c], bool)
                             else record[c] for c in TRIAL_COLUMNS])
