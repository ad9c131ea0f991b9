import csv
import json

import numpy as np
import pytest
import torch

from qantara import checkpoint
from qantara.data.clips import ClipDataset
from qantara.train import loop
from qantara.train.loop import TrainingDiverged, compute_losses, lr_at, step_generator, train

from .conftest import tiny_config


def _losses(run):
    with open(run / "metrics.csv") as f:
        return [(int(r["step"]), float(r["loss"])) for r in csv.DictReader(f)]


def test_schedule_warms_up_then_decays_to_zero():
    assert lr_at(0, 1000, 1.0, 0.01) == 0.0
    assert lr_at(10, 1000, 1.0, 0.01) == pytest.approx(1.0)
    assert lr_at(1000, 1000, 1.0, 0.01) == pytest.approx(0.0, abs=1e-9)


def test_loss_falls_on_a_tiny_tworoom_dataset(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps, cfg.train.lr, cfg.train.batch_size = 60, 3e-3, 16
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    losses = [v for _, v in _losses(tmp_path / "run")]
    assert np.mean(losses[-10:]) < 0.8 * np.mean(losses[:5])


def test_resumed_run_repeats_the_uninterrupted_losses(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps = 10
    train(tworoom_file, cfg, tmp_path / "straight", progress=False)
    train(tworoom_file, cfg, tmp_path / "resumed", progress=False, stop_after=5)
    assert (tmp_path / "resumed" / "latest").read_text() == "step_0000005"
    train(tworoom_file, cfg, tmp_path / "resumed", progress=False, resume=True)
    a, b = _losses(tmp_path / "straight"), _losses(tmp_path / "resumed")
    assert [s for s, _ in a] == [s for s, _ in b] == list(range(1, 11))
    np.testing.assert_allclose([v for _, v in a], [v for _, v in b], rtol=1e-5)


def test_checkpoint_is_tensors_and_json_and_reloads_exactly(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps = 3
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    folder = checkpoint.resolve(tmp_path / "run")
    assert sorted(p.name for p in folder.iterdir()) == [
        "config.json",
        "model.safetensors",
        "optim.safetensors",
    ]
    doc = json.loads((folder / "config.json").read_text())
    assert doc["step"] == 3 and "action" in doc["normaliser"]["mean"]
    model, cfg2, norm, _ = checkpoint.load(tmp_path / "run")
    px = torch.randint(0, 255, (2, 64, 64, 3), dtype=torch.uint8)
    model2, *_ = checkpoint.load(folder)
    torch.testing.assert_close(model.encode(px), model2.encode(px))
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load(tmp_path)


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tworoom_file, tmp_path, monkeypatch):
    cfg = tiny_config()
    cfg.train.steps = 12
    train(tworoom_file, cfg, tmp_path / "run", progress=False, stop_after=5)
    real = loop.compute_losses

    def poisoned(*args, **kw):
        out = real(*args, **kw)
        out["loss"] = out["loss"] * float("nan")
        return out

    monkeypatch.setattr(loop, "compute_losses", poisoned)
    with pytest.raises(TrainingDiverged, match="loss became nan at step 5"):
        train(tworoom_file, cfg, tmp_path / "run", progress=False, resume=True)
    assert (tmp_path / "run" / "latest").read_text() == "step_0000005"
    checkpoint.load(tmp_path / "run")


def _grads(model):
    return {n: p.grad.detach().clone() for n, p in model.named_parameters() if p.grad is not None}


def _ddp_worker(rank, world, init_file, data_path, out_path):
    import torch.distributed as dist

    from qantara.model.world_model import WorldModel

    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    torch.set_num_threads(1)
    cfg = tiny_config()
    ds = ClipDataset(data_path)
    torch.manual_seed(0)
    model = WorldModel(cfg)
    net = torch.nn.parallel.DistributedDataParallel(loop._EncodeWrapper(model))
    B = cfg.train.batch_size
    idx = loop.batch_indices(0, B, len(ds), 0)[rank * B // world : (rank + 1) * B // world]
    terms = compute_losses(
        net, ds.batch(idx), cfg, step_generator(0, 0), B, rank * B // world, world
    )
    terms["loss"].backward()
    if rank == 0:
        torch.save({"grads": _grads(model), "loss": terms["loss"].detach()}, out_path)
    dist.destroy_process_group()


def test_two_process_gloo_step_matches_one_process(tworoom_file, tmp_path):
    from qantara.model.world_model import WorldModel

    cfg = tiny_config()
    ds = ClipDataset(tworoom_file)
    torch.manual_seed(0)
    model = WorldModel(cfg)
    B = cfg.train.batch_size
    terms = compute_losses(
        model, ds.batch(loop.batch_indices(0, B, len(ds), 0)), cfg, step_generator(0, 0), B, 0, 1
    )
    terms["loss"].backward()
    single = _grads(model)
    out = tmp_path / "ddp.pt"
    torch.multiprocessing.spawn(
        _ddp_worker,
        args=(2, str(tmp_path / "init"), str(tworoom_file), str(out)),
        nprocs=2,
        join=True,
    )
    ddp = torch.load(out)["grads"]
    assert set(ddp) == set(single)
    # relative to the largest gradient: biases in front of a normalisation have a true
    # gradient of ~0, where only float noise is left to compare
    scale = max(float(g.abs().max()) for g in single.values())
    for name in single:
        torch.testing.assert_close(ddp[name], single[name], rtol=1e-3, atol=1e-4 * scale, msg=name)
