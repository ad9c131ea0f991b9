"""LeRobot v3.0 folders in and out. The fixture was written by the `lerobot` package itself
(benchmarks/data/lerobot_fixture.py, versions in its MADE_BY.json), so the reader is checked
against LeRobot's writer, not against our own."""

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from qantara.cli import main as cli
from qantara.data import lerobot
from qantara.errors import DatasetError

FIXTURE = Path(__file__).parent / "fixtures" / "lerobot-v3"
LENGTHS = [25, 12, 20, 16]


@pytest.fixture(scope="module")
def expected():
    with np.load(FIXTURE / "expected.npz") as z:
        return {k: z[k] for k in z.files}


def test_the_fixture_was_written_by_lerobot():
    made = json.loads((FIXTURE / "MADE_BY.json").read_text())
    assert made["packages"]["lerobot"].startswith("0.")
    assert lerobot.read_info(FIXTURE)["codebase_version"] == "v3.0"


@pytest.mark.parametrize("key", ["observation.images.top", "observation.image"])
def test_convert_reads_lerobots_images_and_videos_with_their_episodes(tmp_path, expected, key):
    out = tmp_path / "data.h5"
    done = lerobot.convert(FIXTURE, out, image_key=key, state_key="observation.state")
    assert done == {"episodes": 4, "frames": sum(LENGTHS)}
    own = frames = 0
    with h5py.File(out) as f:
        assert f["ep_len"][:].tolist() == LENGTHS
        assert f.attrs["image_key"] == key and f.attrs["fps"] == 10.0
        for e, (o, n) in enumerate(zip(f["ep_offset"][:], f["ep_len"][:])):
            act, want = f["action"][o : o + n], expected[f"action_{e}"]
            assert np.array_equal(act[:-1], want[:-1]) and np.isnan(act[-1]).all()
            assert np.array_equal(f["proprio"][o : o + n], expected[f"state_{e}"])
            px, ex = f["pixels"][o : o + n].astype(float), expected[f"frames_{e}"].astype(float)
            if key == "observation.images.top":
                assert np.array_equal(px, ex)  # PNG in the parquet rows: lossless
                continue
            assert np.abs(px - ex).mean() < 2  # AV1 video: lossy (mean error about 1.2)
            # frame for frame: each decoded frame is nearest its own among the episode's
            dist = np.abs(px[:, None] - ex[None]).mean(axis=(2, 3, 4))
            own, frames = own + (dist.argmin(1) == np.arange(n)).sum(), frames + n
    if frames:
        assert own >= 0.95 * frames  # a dot that did not move makes two frames alike


def test_a_few_training_steps_on_the_converted_fixture(tmp_path):
    from .conftest import tiny_config

    out = tmp_path / "data.h5"
    lerobot.convert(FIXTURE, out, image_key="observation.image")
    from qantara.train.loop import train

    cfg = tiny_config()
    cfg.frameskip = 2  # the fixture's 10 fps: a clip reads every other frame
    cfg.train.steps, cfg.train.batch_size = 3, 4
    summary = train(out, cfg.with_action_dim(2).validate(), tmp_path / "run", progress=False)
    assert summary["steps"] == 3 and np.isfinite(summary["last"]["loss"])


def test_export_then_convert_gives_back_the_same_file(tworoom_file, tmp_path):
    folder = tmp_path / "lerobot"
    assert (
        cli(["export-dataset", str(tworoom_file), "--format", "lerobot", "--out", str(folder)]) == 0
    )
    info = lerobot.read_info(folder)
    assert info["features"]["observation.image"]["dtype"] == "image"
    back = tmp_path / "back.h5"
    assert cli(["convert", str(folder), "--out", str(back), "--image-size", "0"]) == 0
    with h5py.File(tworoom_file) as a, h5py.File(back) as b:
        assert np.array_equal(a["ep_len"][:], b["ep_len"][:])
        assert np.array_equal(a["pixels"][:], b["pixels"][:])
        assert np.array_equal(a["action"][:], b["action"][:], equal_nan=True)
    stats = json.loads((folder / "meta" / "stats.json").read_text())
    assert np.isfinite(stats["action"]["mean"]).all()  # our NaN rows left out
    # a second export replaces the folder whole; an unrelated folder is never replaced
    assert cli(["export-dataset", str(tworoom_file), "--out", str(folder)]) == 0
    (tmp_path / "mine").mkdir()
    with pytest.raises(DatasetError, match="not a LeRobot dataset; not replacing it"):
        lerobot.export(tworoom_file, tmp_path / "mine")


def _copy(tmp_path) -> Path:
    root = tmp_path / "copy"
    shutil.copytree(FIXTURE, root)
    return root


def test_another_version_is_refused_by_name(tmp_path):
    root = _copy(tmp_path)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["codebase_version"] = "v2.1"
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="version 'v2.1'; this reader reads v3.0"):
        lerobot.convert(root, tmp_path / "x.h5")
    with pytest.raises(DatasetError, match="not a LeRobot dataset"):
        lerobot.convert(tmp_path, tmp_path / "x.h5")


def test_missing_keys_and_two_cameras_are_named(tmp_path):
    with pytest.raises(DatasetError, match="2 camera features .* choose one with --image-key"):
        lerobot.convert(FIXTURE, tmp_path / "x.h5")
    with pytest.raises(DatasetError, match="no camera feature 'wrist'"):
        lerobot.convert(FIXTURE, tmp_path / "x.h5", image_key="wrist")
    with pytest.raises(DatasetError, match="no feature 'act' for --action-key"):
        lerobot.convert(FIXTURE, tmp_path / "x.h5", image_key="observation.image", action_key="act")
    assert not (tmp_path / "x.h5").exists()


def test_an_undecodable_video_is_a_clear_error_and_leaves_no_file(tmp_path):
    root = _copy(tmp_path)
    (video,) = (root / "videos" / "observation.image").glob("chunk-*/file-*.mp4")
    video.write_bytes(b"\0" * 2048)
    with pytest.raises(DatasetError, match="undecodable video"):
        lerobot.convert(root, tmp_path / "x.h5", image_key="observation.image")
    assert not (tmp_path / "x.h5").exists()
