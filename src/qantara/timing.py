"""Timing that holds on a noisy machine: warm-up then the median of repeats, variants
alternated repeat by repeat (a host's speed drifts by tens of percent within minutes), the
median of each timing across rounds, and which precisions a CPU is worth timing in."""

from __future__ import annotations

import statistics
import time


def bf16_units(flags: list[str]) -> str:
    """Which bf16 matrix units the CPU flags name: "amx", "avx512_bf16" or "no bf16" (one
    model name, such as "AMD EPYC", covers hosts with and without them)."""
    for flag, name in (("amx_bf16", "amx"), ("avx512_bf16", "avx512_bf16")):
        if flag in flags:
            return name
    return "no bf16"


def precisions(flags: list[str], force_bf16: bool = False) -> list[str]:
    """fp32 always; bf16 only on a CPU with bf16 units, where it is a real option: without
    them (an AVX2-only host) a bf16 matmul runs two orders of magnitude slower than fp32
    (`bf16_probe_512` in results/speed/matmul-ceiling.json), so timing it at the paper's sizes
    takes many minutes and says only that."""
    has_units = force_bf16 or bf16_units(flags) != "no bf16"
    return ["fp32", "bf16"] if has_units else ["fp32"]


def bf16_refusal(flags: list[str], force_bf16: bool = False) -> str | None:
    """Why a bf16-only measurement should not start on this CPU (None: it may)."""
    if "bf16" in precisions(flags, force_bf16):
        return None
    return (
        f"this CPU has no bf16 matrix units (flags: {' '.join(flags) or 'none found'}), "
        "so bf16 would run emulated, ~100x slower than fp32; --bf16 runs it anyway"
    )


def median_seconds(fn, repeats: int = 5, warmup: int = 1) -> float:
    """Seconds per call of `fn`: `warmup` calls untimed, then the median of `repeats`."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved(steps: dict, repeats: int) -> dict:
    """Seconds per call of each callable, median over repeats: one warm-up call each, then
    the callables in turn, the order reversed every other repeat so drift falls on all."""
    times = {k: [] for k in steps}
    for fn in steps.values():
        fn()
    for r in range(repeats):
        order = list(steps) if r % 2 == 0 else list(steps)[::-1]
        for k in order:
            t0 = time.perf_counter()
            steps[k]()
            times[k].append(time.perf_counter() - t0)
    return {k: {"median_s": statistics.median(v), "runs_s": v} for k, v in times.items()}


def timing_leaves(doc, prefix: str = "") -> dict[str, float]:
    """{path: value} of every number under a key ending in _ms or _s; list items are
    named by their `preset` (or their index)."""
    out = {}
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for key, value in items:
        if isinstance(value, dict) and "preset" in value:
            key = value["preset"]
        path = f"{prefix}{key}"
        if isinstance(value, dict | list):
            out.update(timing_leaves(value, path + "."))
        elif isinstance(value, int | float) and str(key).endswith(("_ms", "_s")):
            out[path] = float(value)
    return out


def median_leaves(rounds: list[dict]) -> dict[str, float]:
    """Each timing leaf of several rounds' documents, as its median over the rounds."""
    leaves = [timing_leaves(r) for r in rounds]
    return {k: statistics.median(d[k] for d in leaves) for k in leaves[0]}


def median_rows(rounds: list[dict], keys: dict[str, str]) -> dict:
    """One document from several rounds: under each section named in `keys` (a row, or a
    list of rows), each row is the median round's by that section's timing key, taken row
    by row (not all from one round); everything else is the first round's."""
    out = dict(rounds[0])
    mid = len(rounds) // 2
    for name, t in keys.items():
        if name not in out:
            continue
        if isinstance(out[name], dict):
            out[name] = sorted((d[name] for d in rounds), key=lambda r: r[t])[mid]
        else:
            out[name] = [
                sorted(rows, key=lambda r: r[t])[mid] for rows in zip(*(d[name] for d in rounds))
            ]
    return out
