"""Generate the library of synthesised interaction clips.

    python -m interscene_core.motion.synthesis.generate [--data-dir data] [--count N] [--seed S]

Writes `<data-dir>/motions/clips/<name>.npz|.json` (next to the imported clips) and the list
`<data-dir>/motions/interaction_clips.json`: {"format", "seed", "count", "clips": [{"name",
"file" (relative to the list), "kind", "category", "seat_height", "attempts", "checks"}],
"summary"}. Clip i is drawn from its own generator seeded with (seed, i), so a clip depends only
on the seed and its index. Every clip is checked (`kinematic_checks.check_clip`, with the
furniture checks of `motion.interaction`); a failing draw is redrawn (a seat fit that does not
exist lowers the seat by SEAT_STEP) up to MAX_ATTEMPTS times, then the seat is lowered by
SEAT_STEP for as many more (the furniture itself fails, e.g. a leg swing that clips an armrest);
the failures are recorded with the clip; a clip that still fails stops the generation with an
error naming the clip and the measures.

Re-running is cheap: a clip that the list on disk records for the same seed, index and kind, and
whose files load (written for the current humanoid), is kept with its list entry; a list that
already holds exactly the clips asked for is not rewritten. `--force` regenerates every clip.
`python -m interscene_core.motion.prepare` runs this step and lists the clips in the manifest.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...scene.furniture import PRIMITIVE_DIMENSIONS
from ..clip import MotionClip
from ..clip_io import ClipFormatError, is_current, load_clip, save_clip
from ..kinematic_checks import check_clip
from .interaction_clips import KINDS, InteractionSpec, build_clip
from .locomotion import GaitParams

LIST_FORMAT = "interscene-interaction-clip-list-5"
"""-2: centred sofa sit clips; -3: stand-ups balanced over the feet; -4: sit-downs balanced too;
-5: sit and get-up clips sit over the target with the feet hanging from high seats (an older
list regenerates)."""
KIND_SHARES = {"sit": 0.3, "getup": 0.3, "lie": 0.2, "getup_lying": 0.2}
SIT_CATEGORIES = {"chair": 0.4, "stool": 0.3, "sofa": 0.3}
LIE_CATEGORIES = {"bed": 0.5, "sofa": 0.5}
MAX_ATTEMPTS = 6
SEAT_STEP = 0.05  # m the seat is lowered after a draw with no seated pose
SIT_MAX_SEAT_OFFSET = 0.08
"""m: sit clips on sofas sit at most this far to the side of the seat centre (the sit target's
centre; the seated pelvis is also ~0.1 m in front of and ~0.07 m below the target, so a seated
frame stays within the 0.2 m success radius). Get-up clips keep the whole sofa."""
LIST_NAME = "interaction_clips.json"


class InteractionCheckError(ValueError):
    """No draw of a clip passed the checks; the message names the clip and the measures."""


def kind_schedule(count: int) -> list[str]:
    """`count` kinds in KIND_SHARES proportions (largest remainder), interleaved."""
    exact = {k: share * count for k, share in KIND_SHARES.items()}
    counts = {k: int(v) for k, v in exact.items()}
    for k in sorted(exact, key=lambda k: exact[k] - counts[k], reverse=True)[:count - sum(counts.values())]:
        counts[k] += 1
    schedule, used = [], dict.fromkeys(KINDS, 0)
    for i in range(count):  # pick the kind furthest behind its share
        kind = max(KINDS, key=lambda k: (counts[k] * (i + 1) / count - used[k], -KINDS.index(k)))
        schedule.append(kind)
        used[kind] += 1
    return schedule


def _pick(rng: np.random.Generator, shares: dict[str, float]) -> str:
    names = list(shares)
    return names[int(rng.choice(len(names), p=np.array(list(shares.values())) / sum(shares.values())))]


def draw_spec(kind: str, rng: np.random.Generator) -> InteractionSpec:
    """A random spec of `kind`: furniture from the primitive ranges, approach, gait, timing."""
    category = _pick(rng, SIT_CATEGORIES if kind in ("sit", "getup") else LIE_CATEGORIES)
    dims = {k: float(rng.uniform(spec.low, spec.high)) for k, spec in PRIMITIVE_DIMENSIONS[category].items()}
    seat_offset = 0.0
    if category == "sofa" and kind in ("sit", "getup"):
        room = dims["width"] / 2 - 0.15 - 0.35  # stay 0.35 m clear of the armrests
        if kind == "sit":  # the sit target is the seat centre: a seated pelvis must stay inside its radius
            room = min(room, SIT_MAX_SEAT_OFFSET)
        seat_offset = float(rng.uniform(-room, room))
    gait = GaitParams(step_length=float(rng.uniform(0.45, 0.6)), step_period=float(rng.uniform(0.5, 0.6)))
    return InteractionSpec(
        kind=kind, category=category, dimensions=dims, approach_angle=float(rng.uniform(-np.pi / 2, np.pi / 2)),
        walk_distance=float(rng.uniform(1.5, 3.0)), path_bend=float(rng.uniform(-0.4, 0.4)),
        seat_offset=seat_offset, lie_side=int(rng.choice([-1, 1])), seated_time=float(rng.uniform(0.8, 1.6)),
        gait=gait)


def _lower_seat(spec: InteractionSpec) -> InteractionSpec:
    key = "mattress_height" if spec.category == "bed" else "seat_height"
    low = PRIMITIVE_DIMENSIONS[spec.category][key].low
    return replace(spec, dimensions={**spec.dimensions, key: max(spec.dimensions[key] - SEAT_STEP, low)})


def generate_one(name: str, kind: str, rng: np.random.Generator) -> tuple[MotionClip, dict, list[str]]:
    """A passing clip, its check values and the failures of earlier attempts."""
    spec, failures = draw_spec(kind, rng), []
    for attempt in range(1, 2 * MAX_ATTEMPTS + 1):
        if attempt == MAX_ATTEMPTS + 1:  # no draw passed on this furniture: try it a seat step lower
            spec = _lower_seat(spec)
        try:
            clip = build_clip(name, spec)
        except ValueError as err:  # no seated / lying pose fits this furniture
            failures.append(f"attempt {attempt}: {err}")
            spec = _lower_seat(spec)
            continue
        report = check_clip(clip)
        if report.passed:
            clip.import_info["generation_attempts"] = failures
            return clip, {r.measure: r.value for r in report.results}, failures
        failures.append(f"attempt {attempt}: " + "; ".join(report.failures()))
        redraw = draw_spec(kind, rng)  # same furniture, new approach, gait and timing
        spec = replace(redraw, category=spec.category, dimensions=spec.dimensions)
    raise InteractionCheckError(f"{name}: no passing clip in {2 * MAX_ATTEMPTS} attempts: " + " | ".join(failures))


def clip_name(kind: str, index: int) -> str:
    return f"synth_{kind}_{index:03d}"


def read_listing(motions_dir: str | Path) -> dict | None:
    """The list `<motions_dir>/interaction_clips.json`, or None if absent or not this format."""
    path = Path(motions_dir) / LIST_NAME
    if not path.is_file():
        return None
    try:
        listing = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return listing if isinstance(listing, dict) and listing.get("format") == LIST_FORMAT else None


def _reusable_entries(motions_dir: Path, seed: int) -> dict[str, dict]:
    """Entries of the list on disk made with `seed` whose clip files load for the current humanoid."""
    listing = read_listing(motions_dir)
    if listing is None or listing.get("seed") != seed:
        return {}
    kept = {}
    for entry in listing.get("clips", []):
        try:
            path = motions_dir / entry["file"]
            clip = load_clip(path) if is_current(path) else None  # else: made for another humanoid
        except (ClipFormatError, KeyError, TypeError):
            continue
        if clip is not None and clip.name == entry["name"] and clip.kind == entry["kind"]:
            kept[entry["name"]] = entry
    return kept


def generate_library(data_dir: str | Path, count: int, seed: int, log=print, reuse: bool = True) -> dict:
    """Generate, check and write `count` clips; returns the list (see module doc).

    With `reuse`, clips already made for this seed (module doc) are kept, not regenerated.
    """
    motions = Path(data_dir) / "motions"
    clips_dir = motions / "clips"
    previous = read_listing(motions) if reuse else None
    kept = _reusable_entries(motions, seed) if reuse else {}
    entries, started = [], time.perf_counter()
    for index, kind in enumerate(kind_schedule(count)):
        name = clip_name(kind, index)
        if name in kept:
            entries.append(kept[name])
            continue
        rng = np.random.default_rng([seed, index])
        clip, checks, failures = generate_one(name, kind, rng)
        save_clip(clip, clips_dir)
        entries.append({"name": name, "file": f"clips/{name}.npz", "kind": kind,
                        "category": clip.interaction.category,
                        "seat_height": round(clip.interaction.dimensions["seat_height"], 4),
                        "num_frames": clip.num_frames, "attempts": len(failures) + 1,
                        "checks": {k: round(v, 5) for k, v in checks.items()}})
        log(f"[{index + 1}/{count}] {name}: {clip.interaction.category}, {clip.num_frames} frames, "
            f"{len(failures) + 1} attempt(s)")
    reused = sum(e["name"] in kept for e in entries)
    if previous is not None and reused == count and previous.get("count") == count:
        log(f"{motions / LIST_NAME}: all {count} clips present and valid, nothing to do")
        return previous
    summary = summarise(entries, time.perf_counter() - started)
    summary["reused_clips"] = reused
    listing = {"format": LIST_FORMAT, "seed": seed, "count": count, "clips": entries, "summary": summary}
    motions.mkdir(parents=True, exist_ok=True)
    (motions / LIST_NAME).write_text(json.dumps(listing, indent=2) + "\n")
    return listing


def summarise(entries: list[dict], seconds: float) -> dict:
    """Counts per kind and category, worst check values, attempts and generation time."""
    def worst(measure):
        values = [e["checks"][measure] for e in entries if measure in e["checks"]]
        return round(max(values), 5) if values else None

    counts: dict[str, int] = {}
    for e in entries:
        key = f"{e['kind']}/{e['category']}"
        counts[key] = counts.get(key, 0) + 1
    return {"per_kind": {k: sum(e["kind"] == k for e in entries) for k in KINDS},
            "per_kind_category": dict(sorted(counts.items())),
            "max": {m: worst(m) for m in ("furniture_penetration", "seat_gap", "lying_gap", "rise_tip_back", "sit_drop",
                                          "planted_foot_sliding", "foot_penetration", "joint_limit_excess")},
            "seat_height_range": [min(e["seat_height"] for e in entries), max(e["seat_height"] for e in entries)],
            "redrawn_clips": sum(e["attempts"] > 1 for e in entries),
            "generation_seconds": round(seconds, 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m interscene_core.motion.synthesis.generate",
                                     description="Synthesise and check interaction clips.")
    parser.add_argument("--data-dir", type=Path, default=Path("data"), help="data folder (default: data)")
    parser.add_argument("--count", type=int, default=120, help="number of clips (default 120)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--force", action="store_true", help="regenerate clips already present and valid")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error("--count must be at least 1")
    listing = generate_library(args.data_dir, args.count, args.seed, reuse=not args.force)
    print(json.dumps(listing["summary"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
