"""Learning curves from the TensorBoard logs of one or more runs, as a PNG.

``python -m interscene_training curves --runs runs/sit[:label] [runs/other[:label] ...] --out curve.png``
plots, against environment steps (the TensorBoard step of every scalar the trainer writes), the
episode statistics a run logs (task return, success, length, falls, style reward by default;
``--tags`` picks others). Several runs share the axes, e.g. an ablation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

DEFAULT_TAGS = ("episode/task_return", "episode/success", "episode/length", "episode/fall", "reward/style")


def read_scalars(run_dir: str | Path, tags) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{tag: (env steps, values)} of a run directory (its ``tb/`` folder), sorted by step.

    A resumed run writes a new event file whose first steps repeat the last ones logged after its
    checkpoint; TensorBoard's default would then purge the earlier file's points from that step on
    (and, where the step counter went back, most of the run). Here nothing is purged: every
    point is kept and, for a step logged twice, the later write wins."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir = Path(run_dir)
    events = EventAccumulator(str(run_dir / "tb"), size_guidance={"scalars": 0}, purge_orphaned_data=False)
    events.Reload()
    available = set(events.Tags()["scalars"])
    out = {}
    for tag in tags:
        if tag in available:
            latest = {s.step: s.value for s in sorted(events.Scalars(tag), key=lambda s: s.wall_time)}
            steps = sorted(latest)
            out[tag] = (np.array(steps, dtype=float), np.array([latest[k] for k in steps], dtype=float))
    return out


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over `window` points (NaNs skipped); same length as `values`."""
    if window <= 1 or len(values) == 0:
        return values
    finite = np.isfinite(values)
    sums = np.cumsum(np.where(finite, values, 0.0))
    counts = np.cumsum(finite)
    lagged_sums = np.concatenate((np.zeros(window), sums[:-window]))[: len(values)]
    lagged_counts = np.concatenate((np.zeros(window), counts[:-window]))[: len(values)]
    n = counts - lagged_counts
    return np.divide(sums - lagged_sums, n, out=np.full(len(values), np.nan), where=n > 0)


def plot_runs(runs: list[tuple[str, str]], out_png: str | Path, tags=DEFAULT_TAGS, window: int = 10,
              title: str = "") -> Path:
    """Plot (run directory, label) pairs into `out_png`, one panel per tag."""
    curve_figure(runs, tags, window, title).savefig(str(out_png))
    return Path(out_png)


def curve_figure(runs: list[tuple[str, str]], tags=DEFAULT_TAGS, window: int = 10, title: str = ""):
    """The matplotlib Figure of `plot_runs`: one panel per tag, one colour per run."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    data = [(label, read_scalars(run, tags)) for run, label in runs]
    figure = Figure(figsize=(4.2 * len(tags), 3.4), dpi=110)
    FigureCanvasAgg(figure)
    handles = {}
    for k, tag in enumerate(tags):
        axis = figure.add_subplot(1, len(tags), k + 1)
        for run_index, (label, scalars) in enumerate(data):
            if tag in scalars:  # a run keeps its colour in every panel, also beside runs without the tag
                steps, values = scalars[tag]
                handles[label], = axis.plot(steps / 1e6, smooth(values, window), label=label,
                                            linewidth=1.2, color=f"C{run_index % 10}")
        axis.set_title(tag, fontsize=9)
        axis.set_xlabel("env steps (millions)", fontsize=8)
        axis.tick_params(labelsize=7)
        axis.grid(alpha=0.3)
    ordered = [label for label, _ in data if label in handles]
    figure.axes[0].legend([handles[label] for label in ordered], ordered, fontsize=7)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return figure


def curves_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training curves", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run directories, each optionally :label")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--tags", default=",".join(DEFAULT_TAGS), help="comma-separated scalar tags")
    parser.add_argument("--window", type=int, default=10, help="moving-average window (iterations)")
    parser.add_argument("--title", default="")
    args = parser.parse_args(argv)
    runs = []
    for entry in args.runs:
        path, _, label = entry.partition(":")
        if not (Path(path) / "config.json").is_file():
            raise SystemExit(f"{path}: not a run directory (no config.json)")
        runs.append((path, label or Path(path).name))
    tags = tuple(t.strip() for t in args.tags.split(",") if t.strip())
    print(plot_runs(runs, args.out, tags, args.window, args.title))
