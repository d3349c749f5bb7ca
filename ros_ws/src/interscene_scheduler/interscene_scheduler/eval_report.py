"""The scene evaluation's report, ROS-free: trial records -> per-plan rows -> a Markdown table.

A trial record is the JSON object a worker returns (see scene_eval): ``scene``, ``plan``,
``success``, ``error_name``, ``error_msg`` and ``steps``, one per executed step of the expanded
plan, each with ``action``, ``success``, ``not_run``, ``error_name`` and ``reason``.

Rows (the paper's Table 3, one per scene x plan): trials, the success rate of the whole plan,
per step type "succeeded / attempted" (a step never reached because an earlier one failed is not
attempted) and the most common failure reasons with counts. A trial's failure reason is the one of
its first failed step ("<action>: <ERROR_NAME>: <reason>"), "trial wall time-out" when the trial
was cancelled for its time-out, or the trial's own error when no step failed (an evaluation
problem); numbers with a decimal point are replaced by "#" so that reasons that differ only in
positions or times are counted together.
"""

from __future__ import annotations

import collections
import re
from dataclasses import dataclass, field

STEP_TYPES = ("follow", "sit", "lie", "tuck", "getup", "wait", "recover")
"""Column order of the step types (the executable actions of the scheduler)."""
_DECIMAL = re.compile(r"-?\d+\.\d+")
MAX_REASON_CHARS = 240


def normalise_reason(text: str) -> str:
    return _DECIMAL.sub("#", " ".join(text.split()))


def failure_key(trial: dict) -> str:
    """Why the trial failed, normalised ("" for a successful trial)."""
    if trial["success"]:
        return ""
    if trial.get("timed_out"):
        running = next((s["action"] for s in trial.get("steps", []) if s["error_name"] == "CANCELED"), None)
        return "trial wall time-out" + (f" (cancelled during {running})" if running else "")
    for step in trial.get("steps", []):
        if not step["success"] and not step["not_run"]:
            return f"{step['action']}: {step['error_name']}: {normalise_reason(step['reason'])}"
    return f"{trial.get('error_name') or 'UNKNOWN'}: {normalise_reason(trial.get('error_msg', ''))}"


@dataclass
class PlanRow:
    scene: str
    plan: str
    trials: int = 0
    successes: int = 0
    steps: dict[str, list[int]] = field(default_factory=dict)  # action -> [succeeded, attempted] (or not run)
    failures: collections.Counter = field(default_factory=collections.Counter)
    wall_s: float = 0.0  # summed over trials
    sim_s: float = 0.0

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    def add(self, trial: dict) -> None:
        self.trials += 1
        self.successes += bool(trial["success"])
        self.wall_s += float(trial.get("wall_s", 0.0))
        self.sim_s += float(trial.get("sim_s", 0.0))
        for step in trial.get("steps", []):
            counts = self.steps.setdefault(step["action"], [0, 0])
            if not step["not_run"]:
                counts[0] += bool(step["success"])
                counts[1] += 1
        if not trial["success"]:
            self.failures[failure_key(trial)] += 1

    def to_json(self) -> dict:
        return {"scene": self.scene, "plan": self.plan, "trials": self.trials, "successes": self.successes,
                "success_rate": round(self.success_rate, 4),
                "steps": {a: {"succeeded": s, "attempted": n} for a, (s, n) in self.steps.items()},
                "failures": [{"reason": r, "count": c} for r, c in self.failures.most_common()],
                "mean_wall_s": round(self.wall_s / self.trials, 3) if self.trials else None,
                "mean_sim_s": round(self.sim_s / self.trials, 3) if self.trials else None}


def aggregate(trials: list[dict], order: list[tuple[str, str]] | None = None) -> list[PlanRow]:
    """One row per (scene, plan), in ``order`` (then in order of appearance)."""
    rows: dict[tuple[str, str], PlanRow] = {key: PlanRow(*key) for key in (order or [])}
    for trial in trials:
        key = (trial["scene"], trial["plan"])
        rows.setdefault(key, PlanRow(*key)).add(trial)
    return [row for row in rows.values() if row.trials]


def overall(rows: list[PlanRow]) -> dict:
    """Mean and min of the plans' success rates (each plan counts once) and where the min is."""
    if not rows:
        return {"plans": 0, "trials": 0, "mean_success": None, "min_success": None, "min_plan": None}
    worst = min(rows, key=lambda r: r.success_rate)
    return {"plans": len(rows), "trials": sum(r.trials for r in rows),
            "mean_success": round(sum(r.success_rate for r in rows) / len(rows), 4),
            "min_success": round(worst.success_rate, 4), "min_plan": f"{worst.scene}/{worst.plan}"}


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _percent(rate: float) -> str:
    return f"{100.0 * rate:.0f} %"


def _reasons(counter: collections.Counter, top: int) -> str:
    parts = []
    for reason, count in counter.most_common(top):
        short = reason if len(reason) <= MAX_REASON_CHARS else reason[:MAX_REASON_CHARS - 1] + "…"
        parts.append(f"{count}× {short}")
    rest = sum(counter.values()) - sum(c for _, c in counter.most_common(top))
    if rest:
        parts.append(f"{rest}× other")
    return "<br>".join(_cell(p) for p in parts) or "–"


def render_table(rows: list[PlanRow], header_lines: list[str] = (), top_reasons: int = 3) -> str:
    """The Markdown report: header lines, the table (with an "all plans" row of step totals), and
    the mean / min success over plans."""
    types = [t for t in STEP_TYPES if any(t in r.steps for r in rows)]
    types += sorted({a for r in rows for a in r.steps} - set(types))
    head = ["scene", "plan", "trials", "plan success"] + types + ["most common failures"]
    lines = [*header_lines, "" if header_lines else None, "| " + " | ".join(head) + " |",
             "|" + "|".join("---" for _ in head) + "|"]
    lines = [line for line in lines if line is not None]
    totals: dict[str, list[int]] = {}
    for row in rows:
        cells = [row.scene, row.plan, str(row.trials), f"{_percent(row.success_rate)} ({row.successes}/{row.trials})"]
        for action in types:
            done, tried = row.steps.get(action, (0, 0))
            total = totals.setdefault(action, [0, 0])
            total[0], total[1] = total[0] + done, total[1] + tried
            cells.append(f"{done}/{tried}" if tried else "–")
        cells.append(_reasons(row.failures, top_reasons))
        lines.append("| " + " | ".join(_cell(c) if i < len(cells) - 1 else c for i, c in enumerate(cells)) + " |")
    if rows:
        trials, successes = sum(r.trials for r in rows), sum(r.successes for r in rows)
        cells = ["**all**", f"{len(rows)} plans", str(trials), f"{_percent(successes / trials)} ({successes}/{trials})"]
        cells += [f"{totals[a][0]}/{totals[a][1]}" if totals.get(a, [0, 0])[1] else "–" for a in types]
        lines.append("| " + " | ".join(cells + [""]) + " |")
    summary = overall(rows)
    lines.append("")
    if rows:
        lines.append(f"Success over plans (each plan counts once): mean {_percent(summary['mean_success'])}, "
                     f"min {_percent(summary['min_success'])} ({summary['min_plan']}).")
    else:
        lines.append("No trial ran.")
    lines.append("Step columns: succeeded / attempted steps of that type in the expanded plans (follow steps "
                 "are inserted before sit / lie, and a sit before a lie on a sofa or bed; a step never reached is "
                 "not attempted); – = none attempted.")
    return "\n".join(lines) + "\n"
