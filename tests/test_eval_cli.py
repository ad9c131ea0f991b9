import json

import pytest

from qantara.cli import main as cli
from qantara.train.loop import train

from .conftest import tiny_config


def test_eval_cli_writes_the_results_shape(tworoom_file, tmp_path, capsys):
    cfg = tiny_config()
    cfg.train.steps = 4
    train(tworoom_file, cfg, tmp_path / "run", progress=False)
    out = tmp_path / "res.json"
    rc = cli(
        [
            "eval",
            "--checkpoint",
            str(tmp_path / "run"),
            "--data",
            str(tworoom_file),
            "--paradigm",
            "all",
            "--episodes",
            "3",
            "--out",
            str(out),
            "--gif",
            str(tmp_path / "ep.gif"),
            "--plan.candidates",
            "16",
            "--plan.elites",
            "4",
            "--plan.iterations",
            "2",
            "--latency-episodes",
            "2",
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["command"].startswith("qantara eval")
    # the printed table names the host, as the saved one does (not "this machine")
    host = f"Host: {doc['provenance']['cpu']};"
    assert host in capsys.readouterr().out and host in out.with_suffix(".md").read_text()
    assert set(doc["paradigms"]) == {"cem", "bc", "video_inverse"}
    for r in doc["paradigms"].values():
        assert 0 <= r["success_rate"] <= 100 and r["episodes"] == 3
        assert 0 <= r["started_solved"] <= 3
        assert r["latency_ms_per_step"] > 0 and r["throughput_ms_per_step"] > 0
        assert len(r["latency_ms_per_step_episodes"]) == 2
        unsolved = [e for e in r["per_episode"] if not e["started_solved"]]
        if unsolved:
            won = sum(e["first_success_step"] is not None for e in unsolved)
            assert r["success_rate_unsolved_start"] == pytest.approx(100.0 * won / len(unsolved))
        for e in r["per_episode"]:
            assert set(e) >= {"start_row", "first_success_step", "env_steps", "policy_seconds"}
            assert 0 <= e["env_steps"] <= 50
    cem, bc = doc["paradigms"]["cem"], doc["paradigms"]["bc"]
    ratio = cem["latency_ms_per_step"] / bc["latency_ms_per_step"]
    assert doc["latency_ratio_cem_over_bc"] == ratio
    assert doc["plan"]["iterations"] == 2 and doc["config"]["plan"] == doc["plan"]
    prov = doc["provenance"]  # what made it: code, packages, machine, command
    assert prov["command"] == doc["command"] and prov["packages"]["torch"]
    assert {"git_commit", "git_dirty", "cpu", "torch_threads", "device"} <= set(prov)
    run_config = json.loads((tmp_path / "run" / "run_config.json").read_text())
    assert run_config["config"]["train"]["steps"] == doc["config"]["train"]["steps"]
    assert (tmp_path / "ep.gif").stat().st_size > 0 and out.with_suffix(".md").exists()


def test_eval_cli_rejects_a_missing_checkpoint(tworoom_file, tmp_path, capsys):
    rc = cli(["eval", "--checkpoint", str(tmp_path), "--data", str(tworoom_file)])
    assert rc == 2 and "no checkpoint" in capsys.readouterr().err


def test_train_cli_rejects_a_bad_override(tworoom_file, tmp_path, capsys):
    out = str(tmp_path / "r")
    rc = cli(["train", "--data", str(tworoom_file), "--out", out, "--objective.nope", "1"])
    assert rc == 2 and "Unrecognized options: --objective.nope" in capsys.readouterr().err


def test_demo_runs_end_to_end_at_toy_size(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = cli(
        ["demo", "--out", str(out), "--episodes", "12", "--steps", "3", "--eval-episodes", "2"]
    )
    assert rc == 0
    doc = json.loads((out / "eval.json").read_text())
    assert set(doc["paradigms"]) == {"cem", "bc", "video_inverse"}
    for name in ("losses.png", "success.png", "episodes.gif", "eval.md"):
        assert (out / name).stat().st_size > 0
    assert "| cem |" in capsys.readouterr().out


def test_a_saved_evaluation_is_reused_only_for_what_it_measured(tiny_run, tworoom_file, tmp_path):
    """saved_result: the entry comes back for the same weights, starts, episodes, seeds and
    latency episodes; any difference is named. An evaluation saved before evaluations
    recorded their weights' sha256 is matched by the weights committed with it."""
    import shutil
    import subprocess

    from qantara import checkpoint
    from qantara.eval.evaluate import evaluate, save_result, saved_result

    res = evaluate(tiny_run, tworoom_file, ["bc"], episodes=1, progress=False, latency_episodes=1)
    assert res["checkpoint_sha256"] == checkpoint.weights_sha256(tiny_run)
    from qantara.data.hdf5 import content_sha256

    assert res["data_sha256"] == content_sha256(tworoom_file)  # the episodes it measured
    saved = tmp_path / "cell.json"
    save_result(saved, res)
    args = (tiny_run, tworoom_file, "bc")
    entry, why = saved_result(saved, *args, 1, (0,), 1)
    assert why == "" and entry["success_rate"] == res["paradigms"]["bc"]["success_rate"]
    assert "episodes" in saved_result(saved, *args, 2, (0,), 1)[1]
    assert "eval seeds" in saved_result(saved, *args, 1, (0, 1), 1)[1]
    assert "latency episodes" in saved_result(saved, *args, 1, (0,), 5)[1]
    assert "paradigm" in saved_result(saved, tiny_run, tworoom_file, "cem", 1, (0,), 1)[1]
    assert "no such file" in saved_result(tmp_path / "none.json", *args, 1, (0,), 1)[1]
    other = checkpoint.export(tiny_run, tmp_path / "half", float16=("predictor",))
    assert "weights" in saved_result(saved, other, tworoom_file, "bc", 1, (0,), 1)[1]

    # the former kind of file, without a sha256: the weights committed with it decide
    repo = tmp_path / "repo"
    shutil.copytree(checkpoint.resolve(tiny_run), repo / "ckpt")
    doc = json.loads(saved.read_text())
    del doc["checkpoint_sha256"]
    (repo / "cell.json").write_text(json.dumps(doc))
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(git[:3] + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "cell"], check=True)
    cell = repo / "cell.json"
    assert saved_result(cell, repo / "ckpt", tworoom_file, "bc", 1, (0,), 1)[1] == ""
    shutil.copy(other / "model.safetensors", repo / "ckpt" / "model.safetensors")
    assert "weights" in saved_result(cell, repo / "ckpt", tworoom_file, "bc", 1, (0,), 1)[1]
