"""The evaluation report: the seeds' results combined (trial-weighted) and written as a markdown
table with the breakdowns (`eval_breakdown.py`). Rates are shares in [0, 1], times in s, errors
and penetrations in mm, distances in m; None where the task does not judge a metric or no trial
succeeded."""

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
