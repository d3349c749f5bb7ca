"""Root path planners on every approach-point pair of the bundled scenes, in one run.

For each planner: wall-clock planning time of ``plan_path`` (checks + back end + shortcut +
rounding + final check; the per-scene grid and visibility graph are built beforehand and
timed separately), and path lengths as ratios per query: vs the paper's grid A* (its final,
shortcut path) and vs the exact reference (the visibility graph's raw shortest path, within
~0.01 % of the true optimum). "raw" is the back end's own path, "final" what plan_path returns.
Then the escape: ``nearest_free`` from every sit and lie target of the scenes (a character still
over its seat) at the default radius, as a ratio to A*'s median planning time.
Prints a Markdown table (p50 / p90 over queries; a shared machine is noisy: read the ratios).

Usage: python bench/bench_planner.py [--planners rrtstar@1500,rrtconnect,astar] [--seed 1]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from interscene_core.planning import (ESCAPE_RADIUS, FreeSpace, PlannerSettings, grid_for, plan_path, polyline_length,
                                      visibility_graph_for)
from interscene_core.scene import bundled_scene_names, load_scene, scene_path

DEFAULT_PLANNERS = "astar,visibility,rrtconnect,rrtstar@500,rrtstar@1500,rrtstar@3000"


def settings_for(spec: str, seed: int) -> PlannerSettings:
    """``name`` or ``name@iterations`` (RRT* iteration cap) -> settings."""
    name, _, cap = spec.partition("@")
    extra = {"max_iterations": int(cap)} if cap else {}
    return PlannerSettings(planner=name, seed=seed, **extra)


def queries() -> list[tuple[str, FreeSpace, np.ndarray, np.ndarray]]:
    out = []
    for name in bundled_scene_names():
        scene = load_scene(scene_path(name))
        free = FreeSpace.from_scene(scene)
        points = [info.approach_point for info in scene.object_infos.values() if info.affordances]
        out += [(name, free, a, b) for a, b in itertools.combinations(points, 2)]
    return out


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def run_planner(settings: PlannerSettings, work) -> dict[str, np.ndarray]:
    """Per query: ok flag, planning time (ms), raw and final path length (m; NaN on failure)."""
    out = {"ok": [], "time_ms": [], "raw": [], "final": []}
    for _, free, a, b in work:
        result = plan_path(free, a, b, settings)
        out["ok"].append(result.ok)
        out["time_ms"].append(result.planning_time_s * 1e3)
        out["raw"].append(result.raw_length if result.ok else np.nan)
        out["final"].append(result.length if result.ok else np.nan)
    return {key: np.asarray(values) for key, values in out.items()}


def print_table(title: str, mask: np.ndarray, rows: dict, reference: np.ndarray) -> None:
    print(f"\n{title}\n")
    print("| planner | ok | time p50 (ms) | time p90 (ms) | time / A* p50 | raw / exact p50 | raw / exact p90 "
          "| final / exact p50 | final / exact p90 | final / exact max | final / A* p50 | final / A* p90 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    astar = rows["astar"]
    for spec, row in rows.items():
        good = mask & row["ok"] & astar["ok"]
        raw, final = row["raw"][good] / reference[good], row["final"][good] / reference[good]
        vs_astar = row["final"][good] / astar["final"][good]
        time_vs_astar = row["time_ms"][good] / astar["time_ms"][good]
        cells = [spec, f"{int((mask & row['ok']).sum())}/{int(mask.sum())}",
                 f"{percentile(row['time_ms'][mask], 50):.1f}", f"{percentile(row['time_ms'][mask], 90):.1f}",
                 f"{percentile(time_vs_astar, 50):.3f}", f"{percentile(raw, 50):.4f}", f"{percentile(raw, 90):.4f}",
                 f"{percentile(final, 50):.4f}", f"{percentile(final, 90):.4f}", f"{final.max():.4f}",
                 f"{percentile(vs_astar, 50):.4f}", f"{percentile(vs_astar, 90):.4f}"]
        print("| " + " | ".join(cells) + " |")


def print_escapes(astar_ms_p50: float) -> None:
    """``nearest_free`` at ESCAPE_RADIUS from every sit / lie target of the bundled scenes."""
    times, distances = [], []
    for name in bundled_scene_names():
        scene = load_scene(scene_path(name))
        free = FreeSpace.from_scene(scene)
        for info in scene.object_infos.values():
            for target in (info.sit_target, info.lie_target):
                if target is None:
                    continue
                start = np.asarray(target, dtype=float)[:2]
                t0 = time.perf_counter()
                escape = free.nearest_free(start, ESCAPE_RADIUS)
                times.append(1e3 * (time.perf_counter() - t0))
                distances.append(np.linalg.norm(escape - start) if escape is not None else np.nan)
    print(f"\nescape from {len(times)} seat targets (radius {ESCAPE_RADIUS:g} m)\n")
    print("| found | distance min-max (m) | time p50 (ms) | time p90 (ms) | time p50 / A* plan p50 |")
    print("|---|---|---|---|---|")
    print(f"| {int(np.isfinite(distances).sum())}/{len(times)} | {np.nanmin(distances):.2f}-{np.nanmax(distances):.2f} "
          f"| {percentile(times, 50):.1f} | {percentile(times, 90):.1f} | {percentile(times, 50) / astar_ms_p50:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planners", default=DEFAULT_PLANNERS, help="comma-separated planner specs")
    parser.add_argument("--seed", type=int, default=1, help="OMPL seed")
    args = parser.parse_args()
    work = queries()
    spaces = {id(free): (name, free) for name, free, _, _ in work}
    print("| scene | grid build (ms) | visibility graph build (ms) | vertices / edges |")
    print("|---|---|---|---|")
    for name, free in spaces.values():
        t0 = time.perf_counter()
        grid_for(free)
        t1 = time.perf_counter()
        graph = visibility_graph_for(free)
        t2 = time.perf_counter()
        print(f"| {name} | {1e3 * (t1 - t0):.0f} | {1e3 * (t2 - t1):.0f} | "
              f"{len(graph.vertices)} / {graph.edge_count} |")

    reference = np.array([polyline_length(visibility_graph_for(free).solve(a, b).path)
                          for _, free, a, b in work])
    blocked = np.array([r > np.linalg.norm(b - a) + 1e-6 for r, (_, _, a, b) in zip(reference, work)])
    specs = ["astar"] + [s for s in args.planners.split(",") if s != "astar"]
    rows = {spec: run_planner(settings_for(spec, args.seed), work) for spec in specs}
    print_table(f"all {len(work)} queries ({len(spaces)} scenes)", np.ones(len(work), bool), rows, reference)
    print_table(f"the {blocked.sum()} queries without a straight line of sight", blocked, rows, reference)
    print_escapes(percentile(rows["astar"]["time_ms"], 50))


if __name__ == "__main__":
    main()
