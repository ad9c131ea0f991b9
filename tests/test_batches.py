"""Batches: the same clips per step as the reference definition, read in the background."""

import numpy as np
import pytest
import torch

from qantara.train.batches import BatchPlan, Prefetcher, batch_indices


def reference(step, global_batch, n, seed):
    """The definition: consecutive slices of a fresh permutation per epoch."""
    start, out = step * global_batch, []
    while len(out) < global_batch:
        epoch, pos = divmod(start + len(out), n)
        perm = np.random.default_rng([seed, epoch]).permutation(n)
        out.extend(perm[pos : pos + global_batch - len(out)].tolist())
    return np.asarray(out)


@pytest.mark.parametrize("n,batch", [(100, 8), (50, 64), (7, 3)])
def test_the_plan_draws_each_epoch_once_and_matches_the_definition(n, batch):
    plan = BatchPlan(n, batch, seed=5)
    for step in range(40):
        np.testing.assert_array_equal(plan.indices(step), reference(step, batch, n, 5))
        np.testing.assert_array_equal(
            batch_indices(step, batch, n, 5), reference(step, batch, n, 5)
        )
    assert len(plan._perms) <= 2


def test_the_prefetcher_yields_every_step_in_order_and_raises_the_readers_error():
    reads = []

    def read(step):
        reads.append(step)
        if step == 7:
            raise OSError("disk gone at step 7")
        return {"x": torch.full((2,), float(step))}

    loader = Prefetcher(read, 3, 10, depth=2)
    for step in range(3, 7):
        assert loader.get(step)["x"][0].item() == step
    with pytest.raises(OSError, match="step 7"):
        loader.get(7)
    loader.close()
    assert reads[:5] == [3, 4, 5, 6, 7]


def test_closing_early_stops_the_thread():
    loader = Prefetcher(lambda s: {"x": torch.zeros(1)}, 0, 10_000, depth=2)
    loader.get(0)
    loader.close()
    assert not loader._thread.is_alive()


def test_training_reports_the_time_it_waited_for_data(tworoom_file, tmp_path):
    from qantara.train.loop import train

    from .conftest import tiny_config

    cfg = tiny_config()
    cfg.train.steps = 4
    summary = train(tworoom_file, cfg, tmp_path / "run", progress=False)
    assert 0 <= summary["data_wait_seconds"] < summary["seconds"]
