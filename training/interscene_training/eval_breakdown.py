"""Get-up evaluation results broken down by how high the character sat when the trial started.

Why: the seated root of a high stool (~0.75-0.8 m) is close to the standing root height (0.89 m),
so standing up from it takes hardly more than straightening; from a chair or sofa (seated root
~0.45-0.6 m) the character has to bring its weight over the feet and lift it. A single success
rate over a database that mixes both hides which of the two a policy can do.

Bands of the start root height (m, world frame, the floor at z = 0): `SEAT_HEIGHT_BANDS`. Each row:
band label, trials, and the shares of those trials with success, upright success, held success
and a fall (as `evaluate.EvalResult` defines them).
"""

from __future__ import annotations

import numpy as np

SEAT_HEIGHT_BANDS = ((0.0, 0.6), (0.6, 0.7), (0.7, np.inf))
"""[low, high) start root heights (m): chairs and sofas, high chairs, high stools."""

RATES = ("success_rate", "upright_success_rate", "held_success_rate", "fall_rate")


def band_label(low: float, high: float) -> str:
    return f"root < {high:.2f} m" if low <= 0 else f"root >= {low:.2f} m" if not np.isfinite(high) else \
        f"{low:.2f}-{high:.2f} m"


def seat_height_breakdown(start_height: np.ndarray, success: np.ndarray, upright: np.ndarray,
                          held: np.ndarray | None, fell: np.ndarray) -> list[dict]:
    """Rows per band (module docstring) from per-trial arrays (n,); bands without trials are kept
    with 0 trials and None rates."""
    rows = []
    for low, high in SEAT_HEIGHT_BANDS:
        mine = (start_height >= low) & (start_height < high)
        count = int(mine.sum())
        values = (success, upright, held, fell)
        rates = {name: (float(v[mine].mean()) if count and v is not None else None)
                 for name, v in zip(RATES, values)}
        rows.append({"band": band_label(low, high), "trials": count} | rates)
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

    lines = ["| start root height | trials | success | upright | held | falls |",
             "|---|---:|---:|---:|---:|---:|"]
    for row in rows:
        lines.append(f"| {row['band']} | {row['trials']} | " + " | ".join(cell(row[k]) for k in RATES) + " |")
    return "\n".join(lines) + "\n"
