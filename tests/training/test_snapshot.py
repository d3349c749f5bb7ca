"""Run snapshots: a run cut down to its latest checkpoint continues with `--init-from`."""

import json

import pytest
import torch

from interscene_training import checkpointing
from interscene_training.snapshot import snapshot_run
from interscene_training.train import Trainer, main

from test_trainer import small_config


def _amp_config():
    config = small_config(style_weight=0.5, task_weight=0.5)
    config.env.num_envs, config.ppo.horizon = 8, 8
    return config


def test_a_snapshot_keeps_one_checkpoint_and_continues_the_run_exactly(tmp_path):
    source = Trainer(_amp_config(), tmp_path / "run")
    for _ in range(3):
        source.iterate()
        checkpointing.save_training_state(tmp_path / "run", source)
    assert len(list((tmp_path / "run" / "checkpoints").glob("iter_*"))) == checkpointing.KEEP_CHECKPOINTS
    record = snapshot_run(tmp_path / "run", tmp_path / "lineage")
    kept = sorted(p.name for p in (tmp_path / "lineage" / "checkpoints").iterdir())
    assert kept == ["iter_00000003", "latest"]
    assert record["iteration"] == 3 and record["env_steps"] == 3 * 64
    assert record == json.loads((tmp_path / "lineage" / "snapshot.json").read_text())
    assert record["bytes"] == sum(record["files"].values()) > 0
    assert any(name.startswith("tb/") for name in record["files"])

    config = _amp_config()
    config.init_from = str(tmp_path / "lineage")
    continued = Trainer(config, tmp_path / "next")
    assert continued.counters() == source.counters()
    for a, b in ((source.model, continued.model), (source.disc, continued.disc)):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            assert torch.equal(x, y), name
    for optimizer in ("policy_optimizer", "disc_optimizer"):  # bfloat16 in the snapshot, float32 again
        moments_a = getattr(source.learner, optimizer).state_dict()["state"]
        moments_b = getattr(continued.learner, optimizer).state_dict()["state"]
        for k in moments_a:
            for key in ("exp_avg", "exp_avg_sq"):
                assert moments_b[k][key].dtype == torch.float32
                torch.testing.assert_close(moments_b[k][key], moments_a[k][key], rtol=2 ** -8, atol=0)
            assert torch.equal(torch.as_tensor(moments_a[k]["step"]), torch.as_tensor(moments_b[k]["step"]))
    assert record["adam_moments"] == "bfloat16"
    assert source.env.rng.random() == continued.env.rng.random()
    for trainer in (source, continued):
        trainer.env.close()


def test_a_new_snapshot_replaces_the_old_one_and_bad_sources_are_refused(tmp_path, capsys):
    trainer = Trainer(_amp_config(), tmp_path / "run")
    trainer.iterate()
    checkpointing.save_training_state(tmp_path / "run", trainer)
    main(["snapshot", "--run-dir", str(tmp_path / "run"), "--out", str(tmp_path / "lineage"), "--no-tb",
          "--exact-moments"])
    assert "iter_00000001" in capsys.readouterr().out
    config = _amp_config()
    config.init_from = str(tmp_path / "lineage")
    exact = Trainer(config, tmp_path / "exact")
    moments_a = trainer.learner.policy_optimizer.state_dict()["state"]
    moments_b = exact.learner.policy_optimizer.state_dict()["state"]
    assert all(torch.equal(moments_a[k]["exp_avg_sq"], moments_b[k]["exp_avg_sq"]) for k in moments_a)
    exact.env.close()
    trainer.iterate()
    checkpointing.save_training_state(tmp_path / "run", trainer)
    snapshot_run(tmp_path / "run", tmp_path / "lineage", with_tb=False)
    assert sorted(p.name for p in (tmp_path / "lineage" / "checkpoints").iterdir()) == [
        "iter_00000002", "latest"]
    assert not (tmp_path / "lineage" / "tb").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exact", "lineage", "run"]  # no .tmp / .old left
    trainer.env.close()
    with pytest.raises(SystemExit, match="no complete checkpoint"):
        snapshot_run(tmp_path / "lineage" / "tb", tmp_path / "other")
    with pytest.raises(SystemExit, match="must differ"):
        snapshot_run(tmp_path / "run", tmp_path / "run")
