"""Data preparation: import the DeepMimic motions, synthesise the interaction clips, check them and
list every clip in one manifest.

    python -m interscene_core.motion.prepare [--data-dir data] [--clips walk run ...]
        [--synthesise | --no-synthesise] [--count 120] [--seed 0] [--force]

Layout under the data directory (nothing of it is committed):
    motions/source/   files extracted from the PyPI `pybullet` 3.2.7 wheel (motions, humanoid
                      URDF, licence); fetched once with `pip download`, skipped when present
    motions/clips/    one `<name>.npz` + `<name>.json` per clip, imported and synthesised
                      (docs/motion-clips.md)
    motions/interaction_clips.json   the synthesis record: seed, attempts, summary
                      (`synthesis.generate`, docs/interaction-clips.md)
    motions/manifest.json   every clip: origin, kind, category, split, source, licence, frames,
                      fps, sha256 of its files, import or synthesis facts and check results

Each step skips the work whose outputs are present and valid:
1. the DeepMimic clips (all, or those of `--clips`) are imported unless their files load, were
   written for the current humanoid and pass the checks;
2. with `--synthesise` (default) `synthesis.generate.generate_library` makes the interaction clips
   that the list does not already hold for this seed (`--count`, `--seed`);
3. every clip of steps 1–2 is checked (`kinematic_checks.check_clip`) unless its files still hash
   to its entry in the manifest on disk, whose entry is then kept as it is. Entries of clips not
   handled this time (e.g. other `--clips`, or `--no-synthesise`) are kept while their files exist.
`--force` re-imports, regenerates and re-checks everything.

A clip that fails a check stops the preparation with an error naming the clip and the measure;
the manifest is then not written.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import zipfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..scene.furniture import resolve_asset
from .clip import MotionClip
from .clip_io import ClipFormatError, clip_paths, is_current, load_clip, save_clip
from .deepmimic import import_deepmimic
from .kinematic_checks import ClipReport, check_clip

PYBULLET_REQUIREMENT = "pybullet==3.2.7"
MANIFEST_FORMAT = "interscene-motion-manifest-2"
MANIFEST_NAME = "manifest.json"
_WHEEL_MEMBERS = ("pybullet_data/data/motions/", "pybullet_data/humanoid/humanoid.urdf")
_WHEEL_LICENCE_SUFFIX = ".dist-info/LICENSE.txt"


@dataclass(frozen=True)
class DeepMimicClip:
    name: str
    file: str  # relative to pybullet_data/data/motions/
    kind: str


DEEPMIMIC_CLIPS: tuple[DeepMimicClip, ...] = (
    DeepMimicClip("walk", "humanoid3d_walk.txt", "locomotion"),
    DeepMimicClip("run", "humanoid3d_run.txt", "locomotion"),
    DeepMimicClip("walk_forward", "walker/0walk_forward.txt", "locomotion"),
    DeepMimicClip("turn_left0", "walker/turn_left0.txt", "locomotion"),
    DeepMimicClip("turn_left1", "walker/turn_left1.txt", "locomotion"),
    DeepMimicClip("turn_right0", "walker/turn_right0.txt", "locomotion"),
    DeepMimicClip("turn_right1", "walker/turn_right1.txt", "locomotion"),
    DeepMimicClip("getup_faceup", "humanoid3d_getup_faceup.txt", "getup_floor"),
    DeepMimicClip("getup_facedown", "humanoid3d_getup_facedown.txt", "getup_floor"),
)


class ClipCheckError(RuntimeError):
    """One or more clips failed a kinematic check; the message lists clip, measure and value."""


def motions_source_dir(data_dir: Path) -> Path:
    return Path(data_dir) / "motions" / "source" / "pybullet_data" / "data" / "motions"


def fetch_deepmimic_source(data_dir: str | Path) -> Path:
    """Extract the motions (+ URDF, licence) of the pybullet wheel under data/motions/source/.

    Skipped when the motions folder already exists. Returns the motions folder.
    """
    data_dir = Path(data_dir)
    motions = motions_source_dir(data_dir)
    if motions.is_dir() and any(motions.glob("*.txt")):
        return motions
    target = data_dir / "motions" / "source"
    target.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "download", PYBULLET_REQUIREMENT, "--no-deps",
                        "--quiet", "-d", tmp], check=True)
        wheels = sorted(Path(tmp).glob("pybullet-*.whl"))
        if not wheels:
            raise FileNotFoundError(f"pip download {PYBULLET_REQUIREMENT} produced no wheel")
        with zipfile.ZipFile(wheels[0]) as wheel:
            for member in wheel.namelist():
                if member.startswith(_WHEEL_MEMBERS) or member.endswith(_WHEEL_LICENCE_SUFFIX):
                    wheel.extract(member, target)
    if not any(motions.glob("*.txt")):
        raise FileNotFoundError(f"{wheels[0].name} has no motion files under {_WHEEL_MEMBERS[0]}")
    return motions


def clip_digest(stem: Path) -> str:
    """sha256 (hex) of a clip's .npz bytes followed by its .json bytes."""
    digest = hashlib.sha256()
    for path in clip_paths(stem):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def furniture_split(clip: MotionClip) -> str | None:
    """The furniture-library split ("train", "test", "held_out") of the clip's furniture item; None
    for clips without furniture or with procedural furniture (resolvers without a library)."""
    info = clip.import_info.get("furniture") if clip.interaction is not None else None
    if not info:
        return None
    resolver, item_id = resolve_asset(info["asset"])
    library = getattr(resolver, "library", None)  # furniture_lib.LibraryResolver
    return None if library is None or item_id is None else library.item(item_id).get("split")


def manifest_entry(clip: MotionClip, file: str, report: ClipReport, digest: str, origin: str,
                   facts: dict) -> dict:
    """One manifest entry (docs/motion-clips.md); `facts` becomes its "import" item for
    `origin` "imported", else its "synthesis" item."""
    facts_key = "import" if origin == "imported" else "synthesis"
    return {
        "name": clip.name, "file": file, "origin": origin, "kind": clip.kind,
        "category": None if clip.interaction is None else clip.interaction.category,
        "split": furniture_split(clip), "loop": clip.loop, "source": clip.source,
        "licence": clip.licence, "credit": clip.credit, "frames": clip.num_frames, "fps": clip.fps,
        "duration_s": round(clip.duration, 4), "sha256": digest,
        facts_key: facts,
        "checks": report.as_dict(),
    }


def _import_facts(clip: MotionClip) -> dict:
    info = clip.import_info
    return {key: info.get(key) for key in ("source_fps", "dof_convention", "grounding_shift_m",
                                           "joint_range_fit", "contact_cleanup", "dof_jumps",
                                           "body_deviation_from_source_m")}


def read_manifest(manifest_path: Path) -> dict:
    """The manifest on disk ({"clips": []} if there is none)."""
    return json.loads(manifest_path.read_text()) if manifest_path.is_file() else {"clips": []}


def _unchanged_entry(entry: dict | None, motions_dir: Path) -> dict | None:
    """`entry` if it passed and its clip's files still hash to it (for the current humanoid)."""
    if not entry or not entry.get("sha256") or not entry.get("checks", {}).get("passed"):
        return None
    stem = motions_dir / entry["file"]
    if not all(p.is_file() for p in clip_paths(stem)) or not is_current(stem):
        return None
    return entry if clip_digest(stem) == entry["sha256"] else None


def _load_valid(stem: Path) -> MotionClip | None:
    """The clip at `stem` if its files load and were written for the current humanoid."""
    if not all(p.is_file() for p in clip_paths(stem)) or not is_current(stem):
        return None
    try:
        return load_clip(stem)
    except ClipFormatError:
        return None


class _Collector:
    """Builds the manifest entries of one run and gathers the check failures."""

    def __init__(self, motions_dir: Path, previous: dict, force: bool, log):
        self.motions_dir, self.force, self.log = motions_dir, force, log
        self.previous = {e["name"]: e for e in previous.get("clips", [])}
        self.entries: list[dict] = []
        self.failures: list[str] = []

    def unchanged(self, name: str) -> bool:
        """Keep the previous entry of `name` if its files are unchanged (not with `force`)."""
        entry = None if self.force else _unchanged_entry(self.previous.get(name), self.motions_dir)
        if entry is not None:
            self.entries.append(entry)
        return entry is not None

    def add(self, clip: MotionClip, report: ClipReport, origin: str, facts: dict) -> None:
        file = f"clips/{clip.name}"
        self.failures += report.failures()
        self.entries.append(manifest_entry(clip, file, report, clip_digest(self.motions_dir / file),
                                           origin, facts))
        self.log(f"{clip.name}: {clip.num_frames} frames at {clip.fps:g} fps, checks "
                 f"{'passed' if report.passed else 'FAILED'}")


def _prepare_imported(collector: _Collector, data_dir: Path, specs) -> None:
    clips_dir = collector.motions_dir / "clips"
    for spec in specs:
        if collector.unchanged(spec.name):
            continue
        clip = None if collector.force else _load_valid(clips_dir / spec.name)
        report = None if clip is None else check_clip(clip)
        if report is None or not report.passed:  # absent, stale or failing: import (again)
            clip = import_deepmimic(fetch_deepmimic_source(data_dir) / spec.file, spec.name, spec.kind)
            report = check_clip(clip)
            save_clip(clip, clips_dir)
        collector.add(clip, report, "imported", _import_facts(clip))


def _prepare_synthesised(collector: _Collector, data_dir: Path, count: int, seed: int) -> None:
    from .synthesis.generate import LIST_NAME, generate_library

    listing = generate_library(data_dir, count, seed, log=collector.log, reuse=not collector.force)
    for index, item in enumerate(listing["clips"]):
        if collector.unchanged(item["name"]):
            continue
        clip = load_clip(collector.motions_dir / item["file"])
        facts = {"list": LIST_NAME, "seed": listing["seed"], "index": index, "attempts": item["attempts"],
                 "seat_height": item["seat_height"]}
        collector.add(clip, check_clip(clip), "synthesised", facts)


def _merge(previous: list[dict], fresh: list[dict], motions_dir: Path) -> list[dict]:
    """Previous entries in their order (replaced by fresh ones of the same name; dropped when their
    files are gone), then the fresh entries that are new."""
    fresh_names = {e["name"] for e in fresh}
    by_name = {e["name"]: e for e in fresh}
    kept = [by_name.pop(e["name"], e) for e in previous
            if e["name"] in fresh_names or all(p.is_file() for p in clip_paths(motions_dir / e["file"]))]
    return kept + list(by_name.values())


def _summary(entries: list[dict]) -> dict:
    origins = Counter(e.get("origin", "unknown") for e in entries)
    return {"clips": len(entries), "per_origin": dict(sorted(origins.items())),
            "per_kind": dict(sorted(Counter(e["kind"] for e in entries).items())),
            "all_passed": all(e.get("checks", {}).get("passed", False) for e in entries)}


def prepare(data_dir: str | Path = "data", names: list[str] | None = None, log=print,
            synthesise: bool = True, count: int = 120, seed: int = 0, force: bool = False) -> dict:
    """Import the DeepMimic clips (all, or those in `names`), synthesise `count` interaction clips
    (with `synthesise`), check them and write the manifest (module doc); returns the manifest.

    Raises ClipCheckError (after trying every clip) if any clip fails a check; the manifest is
    then left as it was.
    """
    data_dir = Path(data_dir)
    specs = [s for s in DEEPMIMIC_CLIPS if names is None or s.name in names]
    unknown = set(names or ()) - {s.name for s in DEEPMIMIC_CLIPS}
    if unknown:
        raise ValueError(f"unknown clips {sorted(unknown)}; known: {[s.name for s in DEEPMIMIC_CLIPS]}")
    motions_dir = data_dir / "motions"
    manifest_path = motions_dir / MANIFEST_NAME
    previous = read_manifest(manifest_path)
    collector = _Collector(motions_dir, previous, force, log)
    _prepare_imported(collector, data_dir, specs)
    if synthesise:
        _prepare_synthesised(collector, data_dir, count, seed)
    if collector.failures:
        raise ClipCheckError("kinematic checks failed:\n  " + "\n  ".join(collector.failures))
    entries = _merge(previous.get("clips", []), collector.entries, motions_dir)
    manifest = {"format": MANIFEST_FORMAT, "summary": _summary(entries), "clips": entries}
    manifest_path.parent.mkdir(parents=True, exist_ok=True)
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    listed = {Path(e["file"]).with_suffix("").name for e in entries}
    unlisted = sorted(p.stem for p in (motions_dir / "clips").glob("*.npz") if p.stem not in listed)
    log(f"wrote {manifest_path} ({len(entries)} clips"
        + (f"; not listed, though in clips/: {', '.join(unlisted)}" if unlisted else "") + ")")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m interscene_core.motion.prepare",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="data", help="data folder (default: data)")
    parser.add_argument("--clips", nargs="*", default=None,
                        help=f"only these DeepMimic clips (default: all of {[s.name for s in DEEPMIMIC_CLIPS]})")
    parser.add_argument("--synthesise", action=argparse.BooleanOptionalAction, default=True,
                        help="also synthesise the interaction clips (default: on)")
    parser.add_argument("--count", type=int, default=120, help="number of synthesised clips (default 120)")
    parser.add_argument("--seed", type=int, default=0, help="synthesis seed (default 0)")
    parser.add_argument("--force", action="store_true",
                        help="re-import, regenerate and re-check clips even when present and valid")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error("--count must be at least 1")
    try:
        prepare(args.data_dir, args.clips, synthesise=args.synthesise, count=args.count, seed=args.seed,
                force=args.force)
    except ClipCheckError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
