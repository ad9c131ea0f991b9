"""Shared benchmark helpers: timing (warm-up, then the median of repeats: machines are
noisy) and writing a result file."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from qantara import atomic
from qantara.provenance import provenance


def median_seconds(fn, repeats: int = 5, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def write_result(path, doc: dict) -> None:
    """Write `doc` as JSON (atomically: a killed run leaves the old file) and print it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {**doc, "provenance": provenance(doc.get("command"))}
    atomic.write_json(path, doc)
    print(json.dumps(doc, indent=2))
