import h5py
import numpy as np
import pytest

from qantara.cli import main as cli
from qantara.data.clips import ClipDataset, stats_path
from qantara.data.hdf5 import DatasetError, EpisodeWriter, content_sha256


def _episode(n, A=2, H=8, seed=0):
    rng = np.random.default_rng(seed)
    act = rng.normal(size=(n, A)).astype(np.float32)
    act[-1] = np.nan
    return {
        "pixels": rng.integers(0, 255, (n, H, H, 3), dtype=np.uint8),
        "action": act,
        "state": rng.normal(size=(n, 2)).astype(np.float32),
    }


def _write(path, lengths=(30, 25)):
    with EpisodeWriter(path, {"env": "tworoom"}) as w:
        for i, n in enumerate(lengths):
            w.append(_episode(n, seed=i))
    return path


def test_round_trip_and_clip_contents(tmp_path):
    path = _write(tmp_path / "d.h5")
    ds = ClipDataset(path, num_frames=4, frameskip=5)
    assert len(ds) == (30 - 15) + (25 - 15)  # every start offset with 16 rows left
    with h5py.File(path) as f:
        px, act = f["pixels"][()], f["action"][()]
        assert f["ep_offset"][()].tolist() == [0, 30]
        assert f["step_idx"][()][30] == 0 and f["ep_idx"][()][30] == 1
    b = ds.batch([3])
    assert np.array_equal(b["pixels"][0].numpy(), px[[3, 8, 13, 18]])
    m, s = ds.normaliser.mean["action"], ds.normaliser.std["action"]
    expect = ((act[3:18] - m) / s).reshape(3, 10)
    np.testing.assert_allclose(b["action"][0].numpy(), expect, rtol=1e-5, atol=1e-6)
    assert stats_path(path).exists()


def test_last_row_nan_becomes_zero_in_clips(tmp_path):
    path = _write(tmp_path / "d.h5", lengths=(16,))
    ds = ClipDataset(path)
    assert np.isfinite(ds.batch([0])["action"].numpy()).all()


def test_lazy_reading_matches_in_memory(tmp_path):
    path = _write(tmp_path / "d.h5")
    a = ClipDataset(path).batch([0, 7, 20])
    b = ClipDataset(path, max_memory_bytes=0).batch([0, 7, 20])
    assert np.array_equal(a["pixels"].numpy(), b["pixels"].numpy())


def test_killed_writer_leaves_no_file(tmp_path):
    path = tmp_path / "x.h5"
    with pytest.raises(RuntimeError):
        with EpisodeWriter(path) as w:
            w.append(_episode(20))
            raise RuntimeError("killed")
    assert not path.exists() and list(tmp_path.iterdir()) == []


def test_missing_file():
    with pytest.raises(DatasetError, match="no such file"):
        ClipDataset("/nonexistent/data.h5")


def _corrupt(path, fn):
    with h5py.File(path, "a") as f:
        fn(f)
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda f: f.__delitem__("action"), "missing column 'action'"),
        (
            lambda f: (
                f.__delitem__("pixels"),
                f.create_dataset("pixels", data=np.zeros((55, 8, 8, 3), np.float32)),
            ),
            "'pixels' must be .* uint8",
        ),
        (
            lambda f: (
                f.__delitem__("pixels"),
                f.create_dataset("pixels", data=np.zeros((55, 8, 8), np.uint8)),
            ),
            "'pixels' must be",
        ),
        (lambda f: f["ep_len"].__setitem__(0, 31), "ep_len sums to 56"),
        (lambda f: f["ep_offset"].__setitem__(1, 29), r"ep_offset\[1\] = 29"),
        (lambda f: f["action"].__setitem__(5, [np.nan, 0]), "NaN at row 5 .episode 0, step 5"),
        (
            lambda f: (f.__delitem__("state"), f.create_dataset("state", data=np.zeros((54, 2)))),
            "'state' has 54 rows",
        ),
    ],
)
def test_bad_input_names_the_problem(tmp_path, edit, message):
    path = _corrupt(_write(tmp_path / "d.h5"), edit)
    with pytest.raises(DatasetError, match=message):
        ClipDataset(path)


def test_short_episodes_are_skipped_and_counted_not_rejected(tmp_path):
    path = _write(tmp_path / "d.h5", lengths=(30, 12, 16, 15))
    ds = ClipDataset(path)  # span 16 rows: episodes of 12 and 15 rows hold no clip
    assert ds.skipped_episodes == 2
    assert len(ds) == (30 - 16 + 1) + 1
    only_short = _write(tmp_path / "short.h5", lengths=(12, 15))
    with pytest.raises(DatasetError, match="no episode is long enough for one clip"):
        ClipDataset(only_short)


def test_eval_starts_skip_episodes_too_short_for_a_goal():
    from qantara.eval.protocol import sample_starts

    ep_len = np.array([30, 20, 26, 25])
    ep_off = np.concatenate([[0], np.cumsum(ep_len)[:-1]])
    st = sample_starts(ep_len, ep_off, 200, seed=0)
    assert st.skipped_episodes == 2 and set(st.episode) == {0, 2}


def test_reads_stable_worldmodel_layout(tmp_path):
    """No ep_idx/step_idx, nested `a/b` keys: still readable."""
    path = tmp_path / "swm.h5"
    ep = _episode(20)
    with h5py.File(path, "w") as f:
        f["ep_len"] = np.array([20], np.int32)
        f["ep_offset"] = np.array([0], np.int64)
        f["pixels"] = ep["pixels"]
        f["action"] = ep["action"]
        f.create_group("observation")["proprio"] = ep["state"]
    ds = ClipDataset(path)
    assert len(ds) == 5 and "observation_proprio" in ds.columns


def test_inspect_prints_columns(tworoom_file, capsys):
    assert cli(["inspect", str(tworoom_file)]) == 0
    out = capsys.readouterr().out
    assert "episodes: 40" in out and "pixels" in out and "uint8" in out


def test_inspect_reports_a_file_training_would_refuse(tworoom_file, tmp_path, capsys):
    import shutil

    bad = tmp_path / "bad.h5"
    shutil.copy(tworoom_file, bad)
    with h5py.File(bad, "r+") as f:
        ep_len = f["ep_len"][()]
        ep_len[0] += 1  # ep_len now sums to one row more than the columns hold
        f["ep_len"][...] = ep_len
    assert cli(["inspect", str(bad)]) == 2
    run = capsys.readouterr()
    assert "episodes: 40" in run.out  # the summary is still shown
    assert "not a usable dataset" in run.err and "ep_len sums to" in run.err
    assert cli(["inspect", str(tworoom_file)]) == 0
    assert "layout: ok" in capsys.readouterr().out


def test_inspect_missing_file_is_a_clear_error(capsys):
    assert cli(["inspect", "/nope.h5"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_collect_cli_writes_file_and_rate(tmp_path):
    out, res = tmp_path / "c.h5", tmp_path / "rate.json"
    assert (
        cli(
            [
                "collect",
                "tworoom",
                "--episodes",
                "3",
                "--out",
                str(out),
                "--workers",
                "1",
                "--max-steps",
                "20",
                "--results",
                str(res),
            ]
        )
        == 0
    )
    import json

    doc = json.loads(res.read_text())
    assert 3 <= doc["env_steps"] <= 60 and doc["env_steps_per_s"] > 0 and "command" in doc
    assert doc["data_sha256"] == content_sha256(out)


def test_the_content_digest_names_the_values_not_the_files_bytes(tmp_path):
    """Written again with other chunks and compression, a file keeps its digest; one
    changed value, and it changes."""
    a = _write(tmp_path / "a.h5")
    b = tmp_path / "b.h5"
    with h5py.File(a) as src, h5py.File(b, "w") as dst:
        for name in src:
            arr = src[name][()]
            rows = min(7, len(arr)) if arr.ndim else 0
            kw = dict(chunks=(rows,) + arr.shape[1:], compression="gzip") if rows else {}
            dst.create_dataset(name, data=arr, **kw)
    assert a.read_bytes() != b.read_bytes()
    assert content_sha256(a) == content_sha256(b) == content_sha256(a, rows_per_read=5)
    with h5py.File(b, "r+") as f:
        f["state"][3, 1] += 1.0
    assert content_sha256(b) != content_sha256(a)
    with pytest.raises(DatasetError, match="no such file"):
        content_sha256(tmp_path / "missing.h5")


def test_the_first_episode_fixes_the_columns(tmp_path):
    with pytest.raises(DatasetError, match="episode 1 lacks column 'state'"):
        with EpisodeWriter(tmp_path / "a.h5") as w:
            w.append(_episode(20))
            ep = _episode(20)
            del ep["state"]
            w.append(ep)
    with pytest.raises(DatasetError, match="episode 1 has a new column 'qpos'"):
        with EpisodeWriter(tmp_path / "b.h5") as w:
            w.append(_episode(20))
            w.append(_episode(20) | {"qpos": np.zeros((20, 3), np.float32)})
    with pytest.raises(DatasetError, match="column 'state' of episode 1 is float32 rows of"):
        with EpisodeWriter(tmp_path / "c.h5") as w:
            w.append(_episode(20))
            w.append(_episode(20) | {"state": np.zeros((20, 3), np.float32)})
    assert not list(tmp_path.iterdir())  # a failed writer leaves no file behind


def test_a_non_numeric_column_is_a_dataset_error(tmp_path):
    with pytest.raises(DatasetError, match="column 'note' of episode 0 is not numeric"):
        with EpisodeWriter(tmp_path / "a.h5") as w:
            w.append(_episode(20) | {"note": np.array(["x"] * 20)})
    path = _corrupt(
        _write(tmp_path / "b.h5"),
        lambda f: (f.__delitem__("state"), f.create_dataset("state", data=np.array([b"s"] * 55))),
    )
    with pytest.raises(DatasetError, match="column 'state' must be numeric"):
        ClipDataset(path)


@pytest.mark.parametrize("column, row", [("ep_idx", 30), ("step_idx", 31)])
def test_episode_and_step_indices_must_agree_with_the_offsets(tmp_path, column, row):
    def shift(f):
        v = f[column][()]
        v[row] += 1
        f[column][...] = v

    path = _corrupt(_write(tmp_path / "d.h5"), shift)
    with pytest.raises(DatasetError, match=f"column '{column}' is .* at row {row}"):
        ClipDataset(path)
