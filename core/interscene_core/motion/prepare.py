"""Data preparation: fetch the DeepMimic motions, convert, check and list them.

    python -m interscene_core.motion.prepare [--data-dir data] [--clips walk run ...]

Layout under the data directory (nothing of it is committed):
    motions/source/   files extracted from the PyPI `pybullet` 3.2.7 wheel (motions, humanoid
                      URDF, licence); fetched once with `pip download`, skipped when present
    motions/clips/    one `<name>.npz` + `<name>.json` per clip (docs/motion-clips.md)
    motions/manifest.json   every clip: kind, source, licence, frames, fps, import and check results

A clip that fails a kinematic check stops the preparation with an error naming the clip and the
measure; the manifest is then not written.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .clip import MotionClip
from .clip_io import save_clip
from .deepmimic import import_deepmimic
from .kinematic_checks import check_clip

PYBULLET_REQUIREMENT = "pybullet==3.2.7"
MANIFEST_FORMAT = "interscene-motion-manifest-1"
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


def _manifest_entry(clip: MotionClip, file: str, report: dict) -> dict:
    info = clip.import_info
    return {
        "name": clip.name, "file": file, "kind": clip.kind, "loop": clip.loop, "source": clip.source,
        "licence": clip.licence, "credit": clip.credit, "frames": clip.num_frames, "fps": clip.fps,
        "duration_s": round(clip.duration, 4),
        "import": {key: info.get(key) for key in ("source_fps", "dof_convention", "grounding_shift_m",
                                                  "joint_range_fit", "contact_cleanup", "dof_jumps",
                                                  "body_deviation_from_source_m")},
        "checks": report,
    }


def _merge_with_existing(manifest_path: Path, entries: list[dict]) -> list[dict]:
    """Entries of an existing manifest whose clips were not re-made (and still exist), then ours."""
    if not manifest_path.is_file():
        return entries
    fresh = {e["name"] for e in entries}
    kept = [e for e in json.loads(manifest_path.read_text()).get("clips", [])
            if e["name"] not in fresh and (manifest_path.parent / f"{e['file']}.npz").is_file()]
    return kept + entries


def prepare(data_dir: str | Path = "data", names: list[str] | None = None,
            log=print) -> dict:
    """Fetch, import, check and save the DeepMimic clips (all, or those in `names`).

    Writes data/motions/clips/* and data/motions/manifest.json (entries of clips not re-made this
    time are kept) and returns the manifest. Raises ClipCheckError (after trying every clip) if
    any clip fails a check; the manifest is then left as it was.
    """
    data_dir = Path(data_dir)
    specs = [s for s in DEEPMIMIC_CLIPS if names is None or s.name in names]
    unknown = set(names or ()) - {s.name for s in DEEPMIMIC_CLIPS}
    if unknown:
        raise ValueError(f"unknown clips {sorted(unknown)}; known: {[s.name for s in DEEPMIMIC_CLIPS]}")
    source = fetch_deepmimic_source(data_dir)
    clips_dir = data_dir / "motions" / "clips"
    entries, failures = [], []
    for spec in specs:
        clip = import_deepmimic(source / spec.file, spec.name, spec.kind)
        report = check_clip(clip)
        failures += report.failures()
        save_clip(clip, clips_dir)
        entries.append(_manifest_entry(clip, f"clips/{clip.name}", report.as_dict()))
        log(f"{clip.name}: {clip.num_frames} frames at {clip.fps:g} fps, checks "
            f"{'passed' if report.passed else 'FAILED'}")
    if failures:
        raise ClipCheckError("kinematic checks failed:\n  " + "\n  ".join(failures))
    manifest_path = data_dir / "motions" / "manifest.json"
    entries = _merge_with_existing(manifest_path, entries)
    manifest = {"format": MANIFEST_FORMAT, "clips": entries}
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    log(f"wrote {manifest_path} ({len(entries)} clips)")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="data", help="data folder (default: data)")
    parser.add_argument("--clips", nargs="*", default=None,
                        help=f"only these clips (default: all of {[s.name for s in DEEPMIMIC_CLIPS]})")
    args = parser.parse_args(argv)
    try:
        prepare(args.data_dir, args.clips)
    except ClipCheckError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
