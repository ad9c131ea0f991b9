"""Which clips each step trains on, and reading them off the critical path.

Step s's global batch is a fixed function of (seed, s): consecutive slices of one
permutation per epoch, so a resumed run and N data-parallel ranks see exactly the
batches of one uninterrupted process. The permutation is drawn once per epoch (not per
step), and a background thread reads the next batches while the current step computes.
"""

from __future__ import annotations

import queue
import threading
import time

import numpy as np
import torch


class BatchPlan:
    """Global batch indices per step: slices of the per-epoch permutations of n clips."""

    def __init__(self, n: int, global_batch: int, seed: int):
        self.n, self.global_batch, self.seed = n, global_batch, seed
        self._perms: dict[int, np.ndarray] = {}

    def permutation(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            if len(self._perms) >= 2:  # a batch spans at most two epochs
                self._perms.pop(min(self._perms))
            self._perms[epoch] = np.random.default_rng([self.seed, epoch]).permutation(self.n)
        return self._perms[epoch]

    def indices(self, step: int) -> np.ndarray:
        start = step * self.global_batch
        out: list[np.ndarray] = []
        got = 0
        while got < self.global_batch:
            epoch, pos = divmod(start + got, self.n)
            part = self.permutation(epoch)[pos : pos + self.global_batch - got]
            out.append(part)
            got += len(part)
        return np.concatenate(out)


def batch_indices(step: int, global_batch: int, n: int, seed: int) -> np.ndarray:
    """Global batch of step `step` (one-off form of BatchPlan.indices)."""
    return BatchPlan(n, global_batch, seed).indices(step)


class Prefetcher:
    """Reads the batches of steps start..end-1 in a background thread, `depth` ahead.

    `read(step)` -> dict of CPU tensors; on CUDA they are pinned so the copy to the
    device overlaps. `wait_seconds` adds up the time the training loop waited for data:
    the data share of a step. An error in the thread is raised in the loop.
    """

    def __init__(self, read, start: int, end: int, depth: int = 2, pin: bool = False):
        self._read, self._pin = read, pin
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self.wait_seconds = 0.0
        self._thread = threading.Thread(target=self._run, args=(start, end), daemon=True)
        self._thread.start()

    def _run(self, start: int, end: int) -> None:
        try:
            for step in range(start, end):
                batch = self._read(step)
                if self._pin:
                    batch = {k: v.pin_memory() for k, v in batch.items()}
                while not self._stop.is_set():
                    try:
                        self._queue.put((step, batch, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
        except BaseException as e:  # noqa: BLE001  (handed to the loop, raised there)
            self._queue.put((None, None, e))

    def get(self, step: int) -> dict[str, torch.Tensor]:
        t0 = time.perf_counter()
        got, batch, error = self._queue.get()
        self.wait_seconds += time.perf_counter() - t0
        if error is not None:
            raise error
        assert got == step, f"prefetched step {got}, expected {step}"
        return batch

    def close(self) -> None:
        self._stop.set()
        while True:  # unblock a producer waiting on a full queue
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        self._thread.join(timeout=5)
