"""Build the furniture library end to end: sources, items, procedural fill, manifest, contact sheet.

    source env.sh && python -m interscene_core.furniture_lib.prepare [--data-dir data] [--held-out]

1. Sources: the Debian packages ``sweethome3d-furniture`` and ``sweethome3d`` (``apt-get download``
   + ``dpkg -x`` into ``<data>/furniture/source/``, skipped when already there). Train / test
   items come from BlendSwap-CC-0, BlendSwap-CC-BY and the jar's default catalogue; Scopia and
   KatorLegaz are read only with ``--held-out`` and their items are split "held_out".
2. Every chair, stool, sofa, bed and table becomes an item (importer.import_sh3f).
3. Procedural items fill chair, stool and sofa to >= 30 train and >= 10 test, beds to
   >= 10 / >= 3 (procedural.py).
4. ``<data>/furniture/manifest.json`` and ``contact_sheet.png``.

Re-running is cheap and gives the same manifest: CoACD hulls come from the cache and every
other step is deterministic. Items imported with importer.import_mesh ("user") are kept.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from .collision import COACD_PARAMS, OBSTACLE_COACD_PARAMS, REFINED_COACD_PARAMS, coacd_version
from .importer import import_sh3f
from .library import FurnitureLibrary, read_manifest, split_for, write_manifest
from .procedural import PROCEDURAL_CATEGORIES, procedural_record

DEBIAN_PACKAGES = ("sweethome3d-furniture", "sweethome3d")
SH3D_SHARE = Path("usr/share/sweethome3d")
TRAIN_ARCHIVES = ("furniture/BlendSwap-CC-0.sh3f", "furniture/BlendSwap-CC-BY.sh3f", "sweethome3d.jar")
HELD_OUT_ARCHIVES = ("furniture/Scopia.sh3f", "furniture/KatorLegaz.sh3f")
MIN_COUNTS = {"chair": (30, 10), "stool": (30, 10), "sofa": (30, 10), "bed": (10, 3)}
"""Least (train, test) items per category after the procedural fill."""


def ensure_sources(source_dir: Path, log=print) -> Path:
    """The extracted ``usr/share/sweethome3d`` tree, downloading the Debian packages if needed."""
    share = source_dir / "extract" / SH3D_SHARE
    if all((share / name).is_file() for name in TRAIN_ARCHIVES):
        return share
    system = Path("/") / SH3D_SHARE
    if all((system / name).is_file() for name in TRAIN_ARCHIVES):
        return system
    source_dir.mkdir(parents=True, exist_ok=True)
    log(f"downloading {', '.join(DEBIAN_PACKAGES)} into {source_dir}")
    subprocess.run(["apt-get", "download", *DEBIAN_PACKAGES], cwd=source_dir, check=True)
    for deb in sorted(source_dir.glob("*.deb")):
        subprocess.run(["dpkg", "-x", str(deb), str(source_dir / "extract")], check=True)
    missing = [name for name in TRAIN_ARCHIVES if not (share / name).is_file()]
    if missing:
        raise FileNotFoundError(f"not in the Debian packages: {', '.join(missing)}")
    return share


def fill_procedural(records: list[dict], min_counts=MIN_COUNTS) -> list[dict]:
    """Procedural records, index 0, 1, ... per category until ``records`` plus them reach the
    (train, test) minimum of every category."""
    added = []
    for category in PROCEDURAL_CATEGORIES:
        need_train, need_test = min_counts[category]
        counts = Counter(r["split"] for r in records if r["category"] == category)
        index = 0
        while counts["train"] < need_train or counts["test"] < need_test:
            record = procedural_record(category, index)
            record["split"] = split_for(record["id"])
            counts[record["split"]] += 1
            added.append(record)
            index += 1
    return added


def summarise(items: list[dict]) -> str:
    """Counts per category and split, seat-height disagreements and CoACD timings."""
    lines = ["category  source      train  test  held_out"]
    for category in sorted({i["category"] for i in items}):
        for kind in ("mesh", "procedural"):
            c = Counter(i["split"] for i in items if i["category"] == category and i["kind"] == kind)
            if c:
                lines.append(f"{category:9s} {kind:10s} {c['train']:6d} {c['test']:5d} {c['held_out']:9d}")
    reported = [i for i in items if i["checks"].get("seat_disagreement_reported")]
    lines.append(f"catalogue vs ray-cast seat height: {len(reported)} disagree by more than 3 cm")
    for i in reported:
        c = i["checks"]
        lines.append(f"  {i['id']}: catalogue {c['catalogue_seat_height']:.3f} m, ray cast "
                     f"{c['raycast_seat_height']:.3f} m, kept {c['seat_source']} ({i['seat_height']:.3f} m)")
    meshes = [i["checks"] for i in items if "coacd_seconds" in i["checks"]]
    for key, what in (("coacd_seconds", "wall"), ("coacd_cpu_seconds", "CPU")):
        seconds = np.array([c[key] for c in meshes if c.get(key) is not None])
        if seconds.size:
            lines.append(f"CoACD {what} time of the kept hulls, {seconds.size} meshes: {seconds.sum():.0f} s in all, "
                         f"median {np.median(seconds):.1f} s, max {seconds.max():.1f} s (when first computed)")
    refined = [i["id"] for i in items if i["checks"].get("coacd_first_attempt")]
    kept = [i["id"] for i in items if i["checks"].get("coacd_settings") == "seat_refined"]
    lines.append(f"hulls refined: {len(refined)} tried ({', '.join(refined)}), {len(kept)} kept")
    return "\n".join(lines)


def prepare(data_dir: Path, held_out: bool = False, extra_sh3f=(), contact_sheet: bool = True,
            log=print) -> list[dict]:
    """Build ``<data_dir>/furniture`` (see the module docstring); returns the manifest items."""
    library_dir = data_dir / "furniture"
    share = ensure_sources(library_dir / "source", log)
    archives = [share / name for name in TRAIN_ARCHIVES]
    if held_out:
        archives += [share / name for name in HELD_OUT_ARCHIVES]
    archives += [Path(p) for p in extra_sh3f]
    records = []
    for archive in archives:
        log(f"== {archive.name}")
        records += import_sh3f(archive, library_dir, held_out=held_out, log=log)
    kept_user = [i for i in read_manifest(library_dir, check_version=False)["items"]
                 if i.get("source", {}).get("library") == "user"]
    records += kept_user
    records += fill_procedural([r for r in records if r["split"] != "held_out"])
    write_manifest(library_dir, records, {"coacd": {"version": coacd_version(), "seat": COACD_PARAMS,
                                                    "seat_refined": REFINED_COACD_PARAMS,
                                                    "obstacle": OBSTACLE_COACD_PARAMS}})
    log(summarise(records))
    if contact_sheet:
        from .contact_sheet import write_contact_sheet
        try:
            log(f"contact sheet: {write_contact_sheet(FurnitureLibrary(library_dir), library_dir / 'contact_sheet.png')}")
        except Exception as error:  # rendering needs a GL context; the library itself is complete
            log(f"contact sheet skipped ({error}); set MUJOCO_GL=egl (source env.sh) and run contact_sheet")
    return records


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data-dir", type=Path, default=Path("data"), help="data directory (git-ignored)")
    parser.add_argument("--held-out", action="store_true",
                        help="also import the held-out libraries (Scopia, KatorLegaz) as split held_out")
    parser.add_argument("--sh3f", action="append", default=[], help="another .sh3f library to import")
    parser.add_argument("--no-contact-sheet", action="store_true", help="skip the PNG")
    args = parser.parse_args(argv)
    prepare(args.data_dir, held_out=args.held_out, extra_sh3f=args.sh3f,
            contact_sheet=not args.no_contact_sheet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
