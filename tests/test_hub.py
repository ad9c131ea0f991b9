"""Checkpoints in the Hub's layout: config.json, model.safetensors and a model card;
loaded from a folder or a repo id, offline tests only."""

import json
from pathlib import Path

import numpy as np
import pytest

from qantara import hub
from qantara.errors import CheckpointError
from qantara.infer.policy import Policy

SHIPPED = sorted((Path(__file__).parents[1] / "checkpoints").iterdir())


def test_save_pretrained_writes_the_hub_layout_and_loads_back(tiny_run, tmp_path):
    result = {
        "command": "qantara eval ...",
        "paradigms": {"bc": {"success_rate": 40.0, "success_rate_std": 2.0, "episodes": 10}},
        "provenance": {"cpu": "a test CPU"},
    }
    (tmp_path / "eval.json").write_text(json.dumps(result))
    out = hub.save_pretrained(tiny_run, tmp_path / "ckpt", ("predictor",), tmp_path / "eval.json")
    assert sorted(p.name for p in out.iterdir()) == [
        "README.md",
        "config.json",
        "model.safetensors",
    ]
    card = (out / "README.md").read_text()
    assert card.startswith("---\nlibrary_name: qantara\nlicense: mit")
    assert "| bc | 40.0 +- 2.0 |" in card and "training commit `" in card
    assert "stored in float16: predictor" in card
    model, cfg, norm, doc = hub.from_pretrained(out)
    assert doc["export"]["float16"] == ["predictor"]
    policy = Policy.from_pretrained(out, paradigm="bc")
    S = cfg.encoder.image_size
    assert np.isfinite(policy.act(np.zeros((S, S, 3), np.uint8))).all()


def test_a_repo_id_offline_is_a_clear_error(monkeypatch):
    pytest.importorskip("huggingface_hub")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(CheckpointError, match="HF_HUB_OFFLINE") as e:
        hub.resolve("someone/qantara-tworoom-cpu-s11")
    assert "\n" not in str(e.value)


def test_a_repo_id_without_the_hub_extra_says_how_to_get_it(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_hub(name, *a, **k):
        if name.startswith("huggingface_hub"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_hub)
    with pytest.raises(CheckpointError, match=r"qantara\[hub\]"):
        hub.resolve("someone/no-such-folder")


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_checkpoint_has_a_model_card_the_hub_parses(folder):
    text = (folder / "README.md").read_text()
    assert "license: mit" in text and "## Metrics" in text and "## Provenance" in text
    modelcard = pytest.importorskip("huggingface_hub").ModelCard
    assert modelcard(text).data.license == "mit"


def test_policy_from_pretrained_on_a_shipped_folder():
    policy = Policy.from_pretrained("checkpoints/tworoom-cpu-s11", paradigm="bc")
    S = policy.cfg.encoder.image_size
    assert policy.act(np.zeros((S, S, 3), np.uint8)).shape == (2,)
