"""Nothing is lost to a kill: atomic writes, stale temporaries cleared, no unpickling."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from qantara import atomic
from qantara.data.collect import collect

SRC = Path(__file__).parents[1] / "src" / "qantara"


def test_the_package_never_unpickles():
    pattern = re.compile(r"torch\.load|\bpickle\b|allow_pickle\s*=\s*True|cloudpickle|joblib")
    hits = [
        f"{p.relative_to(SRC)}:{i}: {line.strip()}"
        for p in SRC.rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not hits, hits


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "r.json"
    atomic.write_json(path, {"v": 1})

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        atomic.write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temporary left


def test_a_killed_collection_leaves_no_file_and_the_next_one_cleans_up(tmp_path):
    path = tmp_path / "d.h5"
    code = (
        "from qantara.data.collect import collect; "
        f"collect('tworoom', 100000, {str(path)!r}, workers=1, progress=False)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 60
    while not list(tmp_path.rglob(".episodes-*.h5.tmp*")) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)  # mid-collection
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not path.exists()
    assert list(tmp_path.rglob(".episodes-*.h5.tmp*"))  # what the kill left
    collect("tworoom", 2, path, workers=1, progress=False)
    assert path.exists() and list(tmp_path.iterdir()) == [path]  # shards and leftovers gone


def test_a_collection_resumed_after_a_kill_makes_the_same_file_and_redoes_no_shard(
    tmp_path, monkeypatch
):
    """Finished shards survive a crash; the next run generates only the missing episodes
    and joins a file equal, column by column, to an uninterrupted collection's."""
    import h5py

    from qantara.data import collect as collect_module
    from qantara.errors import ConfigError

    whole = tmp_path / "whole.h5"
    collect("tworoom", 5, whole, seed=3, workers=1, progress=False, shard_episodes=2)
    real_run, ran = collect_module._run, []

    def crash_at_episode_3(job):
        if job[1] == 3:
            raise RuntimeError("killed")
        ran.append(job[1])
        return real_run(job)

    path = tmp_path / "resumed.h5"
    monkeypatch.setattr(collect_module, "_run", crash_at_episode_3)
    with pytest.raises(RuntimeError, match="killed"):
        collect("tworoom", 5, path, seed=3, workers=1, progress=False, shard_episodes=2)
    parts = collect_module.parts_folder(path)
    assert not path.exists() and ran == [0, 1, 2]
    assert sorted(p.name for p in parts.glob("episodes-*.h5")) == ["episodes-0000000-0000002.h5"]
    with pytest.raises(ConfigError, match="seed: 3 there, 4 now"):  # another collection
        collect("tworoom", 5, path, seed=4, workers=1, progress=False, shard_episodes=2)
    ran.clear()
    monkeypatch.setattr(collect_module, "_run", lambda job: ran.append(job[1]) or real_run(job))
    stats = collect("tworoom", 5, path, seed=3, workers=1, progress=False, shard_episodes=2)
    assert ran == [2, 3, 4] and stats["resumed_episodes"] == 2 and not parts.exists()
    with h5py.File(whole, "r") as a, h5py.File(path, "r") as b:
        assert sorted(a) == sorted(b) and dict(a.attrs) == dict(b.attrs)
        for k in a:
            assert np.array_equal(a[k][()], b[k][()], equal_nan=a[k].dtype.kind == "f"), k
    assert stats["env_steps"] == int(h5py.File(path, "r")["ep_len"][()].sum()) - 5


def test_a_killed_checkpoint_write_is_cleared_by_the_next_save(tworoom_file, tmp_path):
    from qantara import checkpoint
    from qantara.train.loop import train

    from .conftest import tiny_config

    cfg = tiny_config()
    cfg.train.steps = 6
    run = tmp_path / "run"
    train(tworoom_file, cfg, run, progress=False, stop_after=5)
    (run / ".step_0000010.tmp").mkdir()  # as a kill during a checkpoint write leaves it
    (run / ".step_0000010.tmp" / "model.safetensors").write_bytes(b"half")
    (run / ".latest.tmp-123").write_text("step_0000010")
    checkpoint.load(run)  # the last complete checkpoint is unaffected
    train(tworoom_file, cfg, run, progress=False, resume=True)
    assert not [p for p in run.iterdir() if ".tmp" in p.name]
    assert (run / "latest").read_text() == "step_0000006"


def test_a_nan_in_a_batch_stops_training_naming_the_step(tworoom_file, tmp_path, monkeypatch):
    import torch

    from qantara import checkpoint
    from qantara.data.clips import ClipDataset
    from qantara.train.loop import TrainingDiverged, train

    from .conftest import tiny_config

    cfg = tiny_config()
    cfg.train.steps, cfg.train.ckpt_every = 10, 2
    real, calls = ClipDataset.batch, {"n": 0}

    def poisoned(self, index):
        out = real(self, index)
        calls["n"] += 1
        if calls["n"] == 4:  # step 3
            out["action"][0, 0, 0] = torch.nan
        return out

    monkeypatch.setattr(ClipDataset, "batch", poisoned)
    with pytest.raises(TrainingDiverged, match="loss became nan at step 3"):
        train(tworoom_file, cfg, tmp_path / "run", progress=False)
    model, *_ = checkpoint.load(tmp_path / "run")  # the step-2 checkpoint, finite
    assert (tmp_path / "run" / "latest").read_text() == "step_0000002"
    assert all(torch.isfinite(p).all() for p in model.parameters())
    monkeypatch.setattr(ClipDataset, "batch", real)
    train(tworoom_file, cfg, tmp_path / "run", progress=False, resume=True)  # and resumable
    assert (tmp_path / "run" / "latest").read_text() == "step_0000010"


def test_two_kills_and_resumes_give_the_uninterrupted_run(tmp_path):
    """benchmarks/reliability/kill_resume.py at 2 kills (mid-checkpoint, mid-batch), tiny model."""
    out = tmp_path / "kr.json"
    bench = Path(__file__).parents[1] / "benchmarks" / "reliability" / "kill_resume.py"
    cmd = [sys.executable, str(bench), "--kills", "2", "--kinds", "save,data", "--tiny"]
    cmd += ["--steps", "30", "--ckpt-every", "5", "--workdir", str(tmp_path), "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    doc = json.loads(out.read_text())
    assert doc["kills"] == 2 and [k["kind"] for k in doc["per_kill"]] == ["save", "data"]
    assert doc["identical"] and doc["max_abs_weight_diff"] == 0.0 and doc["loss_rows"] == 30
    assert doc["lost_steps_max"] <= 5 and not doc["temporaries_left_at_end"]


def test_fuzzed_files_all_end_in_a_clear_error(tmp_path):
    """A fixed-seed subset of benchmarks/reliability/fuzz.py: datasets, stats JSON, checkpoints,
    overrides, each malformed; every case must end in a QantaraError naming the file."""
    out = tmp_path / "fuzz.json"
    bench = Path(__file__).parents[1] / "benchmarks" / "reliability" / "fuzz.py"
    cmd = [sys.executable, str(bench), "--cases", "150", "--seed", "1", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    doc = json.loads(out.read_text())
    assert doc["cases"] >= 150 and doc["failures"] == [], doc["failures"][:3]
    assert doc["clear_errors"] == doc["cases"] and doc["tracebacks"] == doc["hangs"] == 0
    assert all(doc["per_family"][f]["clear_error"] > 0 for f in doc["per_family"])


def test_the_cli_prints_a_project_error_as_one_line_and_exits_2(tmp_path, capsys):
    from qantara import cli

    (tmp_path / "bad.h5").write_bytes(b"not hdf5 at all")
    assert cli.main(["inspect", str(tmp_path / "bad.h5")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.h5: not a readable HDF5 file" in err
    assert cli.main(["train", "--data", str(tmp_path / "none.h5"), "--out", str(tmp_path)]) == 2
    assert "none.h5: no such file" in capsys.readouterr().err


def test_any_other_exception_is_a_bug_and_keeps_its_traceback(monkeypatch, tmp_path):
    from qantara import cli
    from qantara.data import hdf5

    def broken(path):
        raise KeyError("a bug, not bad input")

    monkeypatch.setattr(hdf5, "describe", broken)
    monkeypatch.setattr("qantara.data.describe", broken)
    with pytest.raises(KeyError, match="a bug"):
        cli.main(["inspect", str(tmp_path / "x.h5")])
