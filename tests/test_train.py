import csv
import json

import numpy as np
import pytest
import torch

from qantara import checkpoint
from qantara.data.clips import ClipDataset
from qantara.train import loop
from qantara.train.loop import TrainingDiverged, step_generator, train
from qantara.train.objective import compute_losses
from qantara.train.optim import lr_at

from .conftest import randomise_zero_init, tiny_config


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
    first = train(tworoom_file, cfg, tmp_path / "resumed", progress=False, stop_after=5)
    assert (tmp_path / "resumed" / "latest").read_text() == "step_0000005"
    second = train(tworoom_file, cfg, tmp_path / "resumed", progress=False, resume=True)
    a, b = _losses(tmp_path / "straight"), _losses(tmp_path / "resumed")
    assert [s for s, _ in a] == [s for s, _ in b] == list(range(1, 11))
    np.testing.assert_allclose([v for _, v in a], [v for _, v in b], rtol=1e-5)
    # the run's time spans both processes: the summary's and metrics.csv's seconds go on
    # from the checkpoint's, they do not restart at 0
    saved = checkpoint.read_doc(tmp_path / "resumed" / "step_0000005")["meta"]["train_seconds"]
    assert 0 < saved <= first["seconds"]
    assert second["start_step"] == 5
    assert second["seconds"] == pytest.approx(saved + second["seconds_this_process"])
    with open(tmp_path / "resumed" / "metrics.csv") as f:
        seconds = [float(r["seconds"]) for r in csv.DictReader(f)]
    assert seconds == sorted(seconds) and seconds[5] > saved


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


def test_loaded_checkpoint_takes_the_plan_defaults_of_its_env(tmp_path):
    from qantara.model.world_model import WorldModel
    from qantara.normaliser import Normaliser

    cfg = tiny_config()
    cfg.plan.iterations = None
    norm = Normaliser({"action": np.zeros(2, np.float32)}, {"action": np.ones(2, np.float32)})
    model = WorldModel(cfg)
    for env, expected in (("pusht", 30), ("tworoom", 10), ("reacher", 10)):
        meta = {"dataset_attrs": {"env": env}}
        checkpoint.save(tmp_path / env, model, cfg, norm, 1, meta=meta)
        assert checkpoint.load(tmp_path / env)[1].plan.iterations == expected
    cfg.plan.iterations = 4  # an explicit value wins over the table
    checkpoint.save(tmp_path / "explicit", model, cfg, norm, 1, meta=meta | {})
    checkpoint.save(
        tmp_path / "explicit", model, cfg, norm, 1, meta={"dataset_attrs": {"env": "pusht"}}
    )
    assert checkpoint.load(tmp_path / "explicit")[1].plan.iterations == 4


def test_resume_refuses_a_config_that_differs_and_names_the_key(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps = 8
    train(tworoom_file, cfg, tmp_path / "run", progress=False, stop_after=5)
    other = tiny_config()
    other.train.steps, other.objective.gamma = 8, 0.5
    with pytest.raises(loop.ResumeConfigMismatch, match="objective.gamma: checkpoint 1.0, now 0.5"):
        train(tworoom_file, other, tmp_path / "run", progress=False, resume=True)
    assert (tmp_path / "run" / "latest").read_text() == "step_0000005"  # nothing was touched
    train(
        tworoom_file,
        other,
        tmp_path / "run",
        progress=False,
        resume=True,
        allow_config_change=True,
    )
    assert checkpoint.load(tmp_path / "run")[1].objective.gamma == 0.5


def test_train_cli_resume_uses_the_checkpoint_config(tworoom_file, tmp_path, capsys):
    from qantara.cli import main as cli

    out = str(tmp_path / "r")
    base = ["train", "--data", str(tworoom_file), "--out", out, "--steps", "3"]
    tiny = ["--encoder.cnn_channels", "8", "8", "16", "16", "--train.batch_size", "8"]
    tiny += ["--train.ckpt_every", "2"]
    assert cli(base + tiny) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 3  # stdout is the summary alone
    # no overrides: the checkpoint's config, not the cpu preset's, so nothing differs
    assert cli(["train", "--data", str(tworoom_file), "--out", out, "--resume"]) == 0
    run = capsys.readouterr()
    assert "resuming from" in run.err and json.loads(run.out)["steps"] == 3
    rc = cli(base + ["--resume", "--objective.gamma", "0.5"])
    assert rc == 2 and "objective.gamma" in capsys.readouterr().err
    rc = cli(base + ["--resume", "--preset", "paper"])
    assert rc == 2 and "--preset cpu" in capsys.readouterr().err


def test_a_killed_run_resumes_without_duplicated_metric_rows(tworoom_file, tmp_path, monkeypatch):
    cfg = tiny_config()
    cfg.train.steps = 12
    train(tworoom_file, cfg, tmp_path / "straight", progress=False)
    real = loop.compute_losses
    calls = {"n": 0}

    def dies_at_step_8(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 9:  # steps 0..7 done and logged; the checkpoint is at 5
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(loop, "compute_losses", dies_at_step_8)
    with pytest.raises(KeyboardInterrupt):
        train(tworoom_file, cfg, tmp_path / "run", progress=False)
    assert [s for s, _ in _losses(tmp_path / "run")] == list(range(1, 9))
    monkeypatch.setattr(loop, "compute_losses", real)
    train(tworoom_file, cfg, tmp_path / "run", progress=False, resume=True)
    a, b = _losses(tmp_path / "straight"), _losses(tmp_path / "run")
    assert [s for s, _ in b] == list(range(1, 13))
    np.testing.assert_allclose([v for _, v in a], [v for _, v in b], rtol=1e-5)


def test_a_nan_gradient_stops_training_before_the_update(tworoom_file, tmp_path, monkeypatch):
    cfg = tiny_config()
    cfg.train.steps = 12
    train(tworoom_file, cfg, tmp_path / "run", progress=False, stop_after=5)
    real = loop.compute_losses

    def nan_gradient(model, *args, **kw):
        out = real(model, *args, **kw)
        p = next(model.parameters())
        # value 0, gradient 0 * inf = nan: the loss stays finite, its gradient does not
        out["loss"] = out["loss"] + torch.sqrt(p.sum() * 0)
        return out

    monkeypatch.setattr(loop, "compute_losses", nan_gradient)
    with pytest.raises(TrainingDiverged, match="gradient norm became nan at step 5"):
        train(tworoom_file, cfg, tmp_path / "run", progress=False, resume=True)
    assert (tmp_path / "run" / "latest").read_text() == "step_0000005"
    model, *_ = checkpoint.load(tmp_path / "run")
    assert all(torch.isfinite(p).all() for p in model.parameters())


def _diverging_worker(rank, world, init_file, data_path, out_dir, result_dir):
    import pathlib

    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    torch.set_num_threads(1)
    real = loop.compute_losses

    def poisoned_on_rank_1(*args, **kw):
        out = real(*args, **kw)
        if rank == 1:
            out["loss"] = out["loss"] * float("nan")
        return out

    loop.compute_losses = poisoned_on_rank_1
    cfg = tiny_config()
    cfg.train.steps = 4
    try:
        train(data_path, cfg, out_dir, progress=False)
        msg = "finished"
    except TrainingDiverged as e:
        msg = str(e)
    pathlib.Path(result_dir, f"rank{rank}.txt").write_text(msg)
    dist.destroy_process_group()


def test_under_ddp_a_nan_on_one_rank_stops_every_rank(tworoom_file, tmp_path):
    ctx = torch.multiprocessing.spawn(
        _diverging_worker,
        args=(2, str(tmp_path / "init"), str(tworoom_file), str(tmp_path / "run"), str(tmp_path)),
        nprocs=2,
        join=False,
    )
    import time

    deadline = time.monotonic() + 120
    while not ctx.join(timeout=5):  # returns as each process ends; True once all have
        if time.monotonic() > deadline:
            for p in ctx.processes:
                p.kill()
            pytest.fail("a rank hung")
    msgs = [(tmp_path / f"rank{r}.txt").read_text() for r in (0, 1)]
    assert all("loss became" in m and "at step 0" in m for m in msgs), msgs
    assert not (tmp_path / "run" / "latest").exists()


def test_keep_every_spares_checkpoints_from_pruning(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps, cfg.train.ckpt_every, cfg.train.keep_every = 12, 2, 4
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    kept = sorted(int(p.name[5:]) for p in (tmp_path / "run").glob("step_*"))
    assert kept == [4, 8, 10, 12]  # multiples of 4, and the last two


def test_export_stores_named_modules_in_float16_and_loads_them_back(tmp_path, capsys):
    from safetensors import safe_open

    from qantara.cli import main
    from qantara.model.world_model import WorldModel
    from qantara.normaliser import Normaliser

    cfg = tiny_config()
    norm = Normaliser({"action": np.zeros(2, np.float32)}, {"action": np.ones(2, np.float32)})
    model = randomise_zero_init(WorldModel(cfg))
    opt = torch.optim.Adam(model.parameters())
    for p in model.parameters():
        p.grad = torch.zeros_like(p)
    opt.step()  # optimiser state to leave behind
    checkpoint.save(tmp_path / "run", model, cfg, norm, 7, optimizer=opt)
    out = tmp_path / "shipped"
    assert (
        main(
            [
                "export",
                str(tmp_path / "run"),
                "--out",
                str(out),
                "--float16",
                "predictor",
                "decoder",
            ]
        )
        == 0
    )
    assert "predictor decoder in float16" in capsys.readouterr().out
    # the Hub's layout: weights, config and the model card (tests/test_hub.py)
    assert sorted(p.name for p in out.iterdir()) == [
        "README.md",
        "config.json",
        "model.safetensors",
    ]
    with safe_open(out / "model.safetensors", "pt") as f:
        dtypes = {k: f.get_slice(k).get_dtype() for k in f.keys()}
    ref = model.state_dict()
    for k, dt in dtypes.items():
        want = (
            "F16"
            if k.split(".")[0] in ("predictor", "decoder") and ref[k].is_floating_point()
            else None
        )
        assert dt == (want or {torch.float32: "F32", torch.int64: "I64"}[ref[k].dtype]), k
    loaded, cfg2, _, doc = checkpoint.load(out)
    assert doc["step"] == 7 and doc["export"]["float16"] == ["decoder", "predictor"]
    for k, v in loaded.state_dict().items():
        assert v.dtype == ref[k].dtype, k  # loaded back into the fp32 model
        if k.split(".")[0] in ("predictor", "decoder") and v.is_floating_point():
            torch.testing.assert_close(v, ref[k].half().float(), rtol=0, atol=0)
        else:
            torch.testing.assert_close(v, ref[k], rtol=0, atol=0)  # the encoder untouched
    size = lambda p: (p / "model.safetensors").stat().st_size  # noqa: E731
    assert size(out) < 0.75 * size(checkpoint.resolve(tmp_path / "run"))

    (tmp_path / ".shipped.old.tmp-1").mkdir()  # what an export killed mid-swap leaves
    (tmp_path / ".shipped.tmp-2").mkdir()
    doc = json.loads((out / "config.json").read_text())
    doc["export"]["float16"] = ["decoder"]  # float16 predictor tensors no export declared
    (out / "config.json").write_text(json.dumps(doc))
    with pytest.raises(checkpoint.CheckpointError, match="tensor 'predictor.* is F16"):
        checkpoint.load(out)
    checkpoint.export(tmp_path / "run", out)  # replaces the earlier export: all float32 now
    assert checkpoint.read_doc(out)["export"]["float16"] == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left
    with pytest.raises(checkpoint.CheckpointError, match="no module \\['predictr'\\]"):
        checkpoint.export(tmp_path / "run", tmp_path / "x", float16=("predictr",))
    (tmp_path / "notackpt").mkdir()
    with pytest.raises(checkpoint.CheckpointError, match="not a checkpoint folder"):
        checkpoint.export(tmp_path / "run", tmp_path / "notackpt")


def test_a_mode_set_without_forward_still_trains_the_decoder(tworoom_file):
    """{video, inverse} has no forward replica: the decoder learns from the first mode's
    predictions (as the release), so every parameter gets a gradient (DDP needs one)."""
    from qantara.model.world_model import WorldModel

    cfg = tiny_config()
    cfg.objective.modes = ("video", "inverse")
    ds = ClipDataset(tworoom_file)
    torch.manual_seed(0)
    model = WorldModel(cfg)
    B = cfg.train.batch_size
    batch = ds.batch(loop.batch_indices(0, B, len(ds), 0))
    terms = compute_losses(model, batch, cfg, step_generator(0, 0), B, 0, 1)
    assert "decoder" in terms
    terms["loss"].backward()
    for name, p in model.decoder.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_resume_with_more_steps_extends_a_finished_run(tworoom_file, tmp_path, capsys):
    cfg = tiny_config()
    cfg.train.steps = 4
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    longer = tiny_config()
    longer.train.steps = 6
    summary = train(tworoom_file, longer, tmp_path / "run", progress=False, resume=True)
    assert summary["steps"] == 6 and "extending" in capsys.readouterr().err
    assert checkpoint.load(tmp_path / "run")[1].train.steps == 6
    with open(tmp_path / "run" / "metrics.csv") as f:
        steps = [int(r["step"]) for r in csv.DictReader(f)]
    assert steps == sorted(set(steps)) and steps[-1] == 6  # rows 5 and 6 appended once
    other = tiny_config()
    other.train.steps, other.objective.gamma = 8, 0.5  # length and more: still refused
    with pytest.raises(loop.ResumeConfigMismatch, match="objective.gamma"):
        train(tworoom_file, other, tmp_path / "run", progress=False, resume=True)


def test_a_run_names_its_data_and_a_resume_on_other_data_says_so(tworoom_file, tmp_path, capsys):
    import shutil

    import h5py

    from qantara.data.hdf5 import content_sha256

    cfg = tiny_config()
    cfg.train.steps = 2
    first = train(tworoom_file, cfg, tmp_path / "run", progress=False)
    digest = content_sha256(tworoom_file)
    assert first["data_sha256"] == digest
    assert checkpoint.read_doc(tmp_path / "run")["meta"]["data_sha256"] == digest
    other = tmp_path / "other.h5"
    shutil.copy(tworoom_file, other)
    with h5py.File(other, "r+") as f:
        f["pixels"][0, 0, 0, 0] ^= 1
    longer = tiny_config()
    longer.train.steps = 3
    capsys.readouterr()
    again = train(other, longer, tmp_path / "run", progress=False, resume=True)
    err = capsys.readouterr().err
    assert again["data_sha256"] != digest and "is not the data" in err and digest[:12] in err


def test_resuming_a_finished_run_reports_its_last_logged_terms(tworoom_file, tmp_path):
    cfg = tiny_config()
    cfg.train.steps, cfg.train.log_every = 4, 2
    first = train(tworoom_file, cfg, tmp_path / "run", progress=False)
    same = tiny_config()
    same.train.steps, same.train.log_every = 4, 2
    again = train(tworoom_file, same, tmp_path / "run", progress=False, resume=True)
    assert again["start_step"] == 4 and first["last"]
    with open(tmp_path / "run" / "metrics.csv") as f:
        row = list(csv.DictReader(f))[-1]
    assert int(row["step"]) == 4 and set(again["last"]) and "step" not in again["last"]
    assert again["last"]["loss"] == pytest.approx(float(row["loss"]))


def test_an_exported_checkpoint_names_the_commit_and_machine_that_trained_it(
    tworoom_file, tmp_path
):
    cfg = tiny_config()
    cfg.train.steps = 2
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    out = checkpoint.export(tmp_path / "run", tmp_path / "shipped")
    meta = json.loads((out / "config.json").read_text())["meta"]
    prov = meta["provenance"]
    assert prov["cpu"] and "torch" in prov["packages"] and "git_commit" in prov
