"""Run snapshots: a run directory cut down to what a later `train --init-from` needs.

A training lineage outlives the machine it ran on only if its training state does: the critic,
the discriminator that co-adapted with the actor, the normalisers, the optimiser moments, the
curriculum counters. The exported policy alone (actor + observation statistics) restarts the
critic and the discriminator, which costs a sit policy about half of its approach successes
(docs/training.md, "Continuing from the exported checkpoint: negative").

``python -m interscene_training snapshot --run-dir runs/x --out lineages/x`` writes

    lineages/x/config.json                    the run's TrainConfig
    lineages/x/checkpoints/latest             the one checkpoint kept
    lineages/x/checkpoints/iter_<k>/state.*   networks, normalisers, Adam moments, RNG states, counters
    lineages/x/checkpoints/iter_<k>/policy.*  the deployable policy of that iteration
    lineages/x/tb/                            the TensorBoard events (learning curves), unless --no-tb
    lineages/x/snapshot.json                  source run, iteration, env steps, sizes

which is a run directory itself: ``train --run-dir runs/y --init-from lineages/x <the options>``
continues the lineage as it would from the source run. The Adam moments (two thirds of a training
state: 10.6 of 15.9 MB for the sit run's (512, 256) networks) are stored as bfloat16 unless
`exact_moments`; the optimiser casts them back to float32 on loading, so a continuation differs
from the source run's own only by that rounding (relative 2^-8 on the moments; weights, normalisers,
RNG states and counters are exact). Nothing is pickled, and the snapshot is written beside its
destination and renamed into place, so an interrupted snapshot leaves any earlier one intact.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from . import checkpointing

SNAPSHOT_FORMAT = "interscene-run-snapshot"


MOMENT_KEYS = ("exp_avg", "exp_avg_sq")


def _compact_moments(state_file: Path) -> None:
    """Rewrite a training state with its Adam moments (opt.<group>.<index>.exp_avg[_sq]) in bfloat16."""
    tensors = load_file(str(state_file))
    for name, value in tensors.items():
        if name.startswith("opt.") and name.rsplit(".", 1)[-1] in MOMENT_KEYS:
            tensors[name] = value.to(torch.bfloat16)
    save_file(tensors, str(state_file))


def snapshot_run(run_dir: Path, out_dir: Path, with_tb: bool = True, exact_moments: bool = False) -> dict:
    """Copy config, the latest complete checkpoint (Adam moments in bfloat16 unless
    `exact_moments`) and (optionally) the TensorBoard events of `run_dir` into `out_dir` (replaced
    if it exists); returns the record written to snapshot.json."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    latest = checkpointing.latest_checkpoint(run_dir)
    if latest is None:
        raise SystemExit(f"{run_dir}: no complete checkpoint to snapshot")
    if not (run_dir / "config.json").exists():
        raise SystemExit(f"{run_dir}: no config.json (not a run directory)")
    if out_dir.resolve() == run_dir.resolve():
        raise SystemExit("--out must differ from --run-dir")
    tmp = out_dir.parent / (out_dir.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "checkpoints").mkdir(parents=True)
    shutil.copyfile(run_dir / "config.json", tmp / "config.json")
    shutil.copytree(latest, tmp / "checkpoints" / latest.name)
    if not exact_moments:
        _compact_moments(tmp / "checkpoints" / latest.name / "state.safetensors")
    (tmp / "checkpoints" / "latest").write_text(latest.name)
    if with_tb and (run_dir / "tb").is_dir():
        shutil.copytree(run_dir / "tb", tmp / "tb")
    counters = json.loads((latest / "state.json").read_text())["counters"]
    sizes = {str(p.relative_to(tmp)): p.stat().st_size for p in sorted(tmp.rglob("*")) if p.is_file()}
    record = {"format": SNAPSHOT_FORMAT, "source_run": run_dir.name, "checkpoint": latest.name,
              "iteration": counters["iteration"], "env_steps": counters["env_steps"],
              "wall_hours": round(counters["wall_seconds"] / 3600, 3),
              "cpu_hours": round(counters.get("cpu_seconds", 0.0) / 3600, 3),
              "adam_moments": "float32" if exact_moments else "bfloat16",
              "bytes": sum(sizes.values()), "files": sizes}
    (tmp / "snapshot.json").write_text(json.dumps(record, indent=1))
    if out_dir.exists():
        old = out_dir.parent / (out_dir.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        out_dir.rename(old)
        tmp.rename(out_dir)
        shutil.rmtree(old)
    else:
        tmp.rename(out_dir)
    return record


def snapshot_command(argv) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m interscene_training snapshot",
        description="cut a run directory down to its latest checkpoint (+ config, curves) so that "
                    "`train --init-from <out>` continues the lineage elsewhere")
    parser.add_argument("--run-dir", required=True, help="the run to snapshot")
    parser.add_argument("--out", required=True, help="destination folder (replaced)")
    parser.add_argument("--no-tb", action="store_true", help="leave the TensorBoard events out")
    parser.add_argument("--exact-moments", action="store_true",
                        help="keep the Adam moments in float32 (default: bfloat16, half the size)")
    args = parser.parse_args(argv)
    record = snapshot_run(Path(args.run_dir), Path(args.out), with_tb=not args.no_tb,
                          exact_moments=args.exact_moments)
    print(f"snapshot of {args.run_dir} at {record['checkpoint']} ({record['env_steps']} env steps) "
          f"-> {args.out}: {record['bytes'] / 1e6:.1f} MB")
