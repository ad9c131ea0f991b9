"""Tables from results files: the cpu-scale suite (every results/suite/ENV[-MODEL]-cpu-
sSEED.json in one table, in the paper's two layouts beside its numbers and the cpu targets)
and the mean of a logged training term over step windows.

A suite cell is the mean over training seeds of each run's success rate (each run's own
rate is already the mean over its eval seeds x episodes), with the population std over
training seeds and the per-seed rates."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

from qantara.timing import bf16_units

ENVS = ("tworoom", "pusht", "cube", "reacher")
PARADIGMS = ("cem", "bc", "video_inverse")
PAPER = {  # full scale, the paper's Tables 1-2 (three training seeds)
    "tworoom": {"cem": 100.0, "bc": 69.1, "video_inverse": 69.3},
    "pusht": {"cem": 90.1, "bc": 82.1, "video_inverse": 83.2},
    "cube": {"cem": 93.7, "bc": 70.8, "video_inverse": 72.8},
    "reacher": {"cem": 80.9, "bc": 6.1, "video_inverse": 4.8},
}
# the cpu-scale targets on the benchmark-like data; Cube's are on unsolved starts, and
# Push-T's CEM has a second one where the goal needs the block moved
TARGET = {
    "tworoom": {"cem": 90.0, "bc": 50.0, "video_inverse": 50.0},
    "pusht": {"cem": 60.0, "bc": 50.0, "video_inverse": 50.0},
    "cube": {"cem": 60.0, "bc": 40.0, "video_inverse": 40.0},
    "reacher": {"cem": 60.0},
}
TARGET_ON = {"cube": "unsolved starts"}  # where a target is not on every episode
TARGET_BLOCK_MUST_MOVE = {"pusht": {"cem": 50.0}}
RUN = re.compile(r"^(?P<env>[a-z]+)(-(?P<model>lewm|gcbc))?-cpu-s(?P<seed>\d+)\.json$")
BASELINES = {"lewm": ("cem",), "gcbc": ("gcbc",)}


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def _cells(runs: list, paradigms) -> dict:
    """Per paradigm: the mean and population std over training seeds of the runs' rates."""
    out = {}
    for p in paradigms:
        cells = [d["paradigms"][p] for _, _, d in runs if p in d["paradigms"]]
        if not cells:
            continue
        rates = [c["success_rate"] for c in cells]
        out[p] = {
            "success_rate": float(np.mean(rates)),
            "success_rate_std": float(np.std(rates)),
            "success_rate_unsolved_start": _mean([c["success_rate_unsolved_start"] for c in cells]),
            "per_seed": rates,
            "started_solved": int(sum(c["started_solved"] for c in cells)),
            "episodes": int(sum(c["episodes"] for c in cells)),
            "latency_ms_per_step": _mean([c.get("latency_ms_per_step") for c in cells]),
            "success_rate_block_must_move": _mean(
                [c.get("success_rate_block_must_move") for c in cells]
            ),
            "precisions": sorted({c.get("predictor_precision", "?") for c in cells}),
            "hosts": sorted({_host(d) for _, _, d in runs}),
            "dirty": any(_dirty(d) for _, _, d in runs),
        }
    return out


def _host(doc: dict) -> str:
    """The CPU model, and its bf16 units where the cell recorded its flags."""
    prov = doc.get("provenance") or {}
    cpu, flags = prov.get("cpu", "unrecorded"), prov.get("cpu_flags")
    return cpu if flags is None else f"{cpu} ({bf16_units(flags)})"


def _dirty(doc: dict) -> bool:
    """Made from uncommitted code: the source flag where recorded, else the whole tree's."""
    prov = doc.get("provenance") or {}
    flag = prov.get("git_dirty_source", prov.get("git_dirty"))
    return bool(flag)


def data_digests(runs: list) -> dict:
    """The evaluation data's content digests the runs (seed, file, doc) record, each with
    its files: one key where every run was measured on the same episodes; files made
    before evaluations recorded `data_sha256` are left out."""
    out: dict = {}
    for _, f, d in runs:
        if d.get("data_sha256"):
            out.setdefault(d["data_sha256"], []).append(str(f))
    return out


def _train_seconds(eval_json: Path) -> float | None:
    """The run's training wall time, from the summary suite_run.sh copies beside its eval."""
    f = eval_json.with_name(eval_json.stem + "-train.json")
    return json.loads(f.read_text())["seconds"] if f.exists() else None


def collect(suite: Path) -> dict:
    found: dict = {}
    for f in sorted(suite.glob("*-cpu-s*.json")):
        m = RUN.match(f.name)
        if not m or m["env"] not in ENVS:
            continue
        doc = json.loads(f.read_text())
        found.setdefault((m["env"], m["model"] or "qantara"), []).append((int(m["seed"]), f, doc))
    out = {}
    for env in ENVS:
        runs = sorted(found.get((env, "qantara"), []))
        row: dict = {}
        if runs:
            row = {"train_seeds": [s for s, _, _ in runs], "files": [str(f) for _, f, _ in runs]}
            row["paradigms"] = _cells(runs, PARADIGMS)
            row["eval_wall_seconds"] = [d.get("wall_seconds_total") for _, _, d in runs]
            row["train_wall_seconds"] = [_train_seconds(f) for _, f, _ in runs]
            row["wall_hosts"] = [_host(d) for _, _, d in runs]
        for model, paradigms in BASELINES.items():
            b = sorted(found.get((env, model), []))
            if b:
                row.setdefault("baselines", {})[model] = {
                    "train_seeds": [s for s, _, _ in b],
                    "train_wall_seconds": [_train_seconds(f) for _, f, _ in b],
                    "eval_wall_seconds": [d.get("wall_seconds_total") for _, _, d in b],
                    "wall_hosts": [_host(d) for _, _, d in b],
                    **_cells(b, paradigms),
                }
        every = [r for key, rs in found.items() if key[0] == env for r in rs]
        if len(data_digests(every)) > 1:  # a row must compare runs on the same episodes
            row["eval_data_sha256"] = data_digests(every)
        if row:
            out[env] = row
    return out


def target(env: str, paradigm: str) -> str:
    """The cpu target of a cell as the table prints it, naming the episodes it is on."""
    t = TARGET[env].get(paradigm)
    if t is None:
        return "-"
    on = [TARGET_ON[env]] if env in TARGET_ON else []
    if paradigm in TARGET_BLOCK_MUST_MOVE.get(env, {}):
        on.append(f"{TARGET_BLOCK_MUST_MOVE[env][paradigm]:g} block must move")
    return f"{t:g}" + (f" ({'; '.join(on)})" if on else "")


def _fmt(r) -> str:
    if r is None:
        return "not run"
    n = len(r["per_seed"])
    mark = " *" if r.get("dirty") else ""  # a run made from uncommitted code
    if n == 1:  # no spread over training seeds to show yet
        return f"{r['success_rate']:.1f} (1 seed){mark}"
    return f"{r['success_rate']:.1f} +- {r['success_rate_std']:.1f} ({n} seeds){mark}"


def markdown(envs: dict) -> str:
    def cell(env, p, model=None):
        row = envs.get(env, {})
        if model:
            return _fmt(row.get("baselines", {}).get(model, {}).get(p))
        return _fmt(row.get("paradigms", {}).get(p))

    lines = [
        "**Table 1 layout**: CEM planning, success rate % "
        "(mean +- population std over training seeds)",
        "",
        "| env | Qantara cpu | LeWM cpu (same pipeline) | target (cpu) | paper Qantara "
        "(full scale) | paper LeWM (reproduction) |",
        "|---|---|---|---|---|---|",
    ]
    lewm_paper = {"tworoom": 89.9, "pusht": 92.3, "cube": 76.7, "reacher": 64.3}
    for env in ENVS:
        lines.append(
            f"| {env} | {cell(env, 'cem')} | {cell(env, 'cem', 'lewm')} | "
            f"{target(env, 'cem')} | {PAPER[env]['cem']} | {lewm_paper[env]} |"
        )
    lines += [
        "",
        "**Table 2 layout**: three paradigms from one checkpoint, and GCBC (cpu / target / paper)",
        "",
        "| env | CEM | BC | video-inverse | GCBC (cpu) |",
        "|---|---|---|---|---|",
    ]
    for env in ENVS:
        cells = [f"{cell(env, p)} / {target(env, p)} / {PAPER[env][p]}" for p in PARADIGMS]
        lines.append(f"| {env} | " + " | ".join(cells) + f" | {cell(env, 'gcbc', 'gcbc')} |")
    lines += [
        "",
        "**What was hard**: Qantara's cells by start kind (SR %, mean over training seeds): "
        "every episode (the protocol's headline), unsolved starts only, Push-T's goals that "
        "need the block moved; the host CPU and predictor precision of each cell",
        "",
        "| env | paradigm | SR | SR unsolved starts | started solved / episodes | "
        "SR block must move | hosts | precision |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def pct(x):
        return "-" if x is None else f"{x:.1f}"

    for env in ENVS:
        for p, r in envs.get(env, {}).get("paradigms", {}).items():
            lines.append(
                f"| {env} | {p} | {pct(r['success_rate'])} | "
                f"{pct(r['success_rate_unsolved_start'])} | "
                f"{r['started_solved']} / {r['episodes']} | "
                f"{pct(r.get('success_rate_block_must_move'))} | "
                f"{'; '.join(r.get('hosts', []))} | {', '.join(r.get('precisions', []))} |"
            )
    lines += [
        "",
        "**Wall time** on 2-core hosts, minutes per run, one figure per train seed (training; "
        "evaluation of every paradigm the checkpoint serves, 50 episodes x 3 eval seeds); "
        "compare only runs of one host",
        "",
        "| env | model | train seeds | training | evaluation | hosts |",
        "|---|---|---|---|---|---|",
    ]
    for env in ENVS:
        row = envs.get(env, {})
        models = [("qantara", row)] if "paradigms" in row else []
        models += list(row.get("baselines", {}).items())
        for model, r in models:
            train, run_eval = (
                _minutes(r.get("train_wall_seconds")),
                _minutes(r.get("eval_wall_seconds")),
            )
            seeds = ", ".join(map(str, r["train_seeds"]))
            hosts = " / ".join(r.get("wall_hosts", [])) or "-"
            lines.append(f"| {env} | {model} | {seeds} | {train} | {run_eval} | {hosts} |")
    cells = [
        c
        for row in envs.values()
        for group in (row.get("paradigms", {}), *row.get("baselines", {}).values())
        for c in group.values()
        if isinstance(c, dict)
    ]
    mixed = [env for env, row in envs.items() if len(row.get("eval_data_sha256", {})) > 1]
    if mixed:
        lines += [
            "",
            "**Not comparable**: the runs of "
            + ", ".join(mixed)
            + " were evaluated on different data (their `data_sha256` differ; the files "
            "under `eval_data_sha256` in the JSON)",
        ]
    if any(c.get("dirty") for c in cells):
        lines += [
            "",
            "\\* a cell with a run made from uncommitted code (`git_dirty_source` in its "
            "provenance; `git_dirty` for files older than that flag)",
        ]
    return "\n".join(lines) + "\n"


def _minutes(xs) -> str:
    xs = [x for x in xs or [] if x is not None]
    return " / ".join(f"{x / 60:.1f}" for x in xs) if xs else "-"


README_BEGIN = (
    "<!-- results/suite-cpu.md begin: python benchmarks/suite/suite_table.py --readme README.md -->"
)
README_END = "<!-- results/suite-cpu.md end -->"


def splice(text: str, table: str) -> str:
    """`text` with what lies between the README's two markers replaced by `table`."""
    if text.count(README_BEGIN) != 1 or text.count(README_END) != 1:
        raise SystemExit(f"the README needs exactly one {README_BEGIN!r} and one {README_END!r}")
    head, rest = text.split(README_BEGIN)
    _, tail = rest.split(README_END)
    return f"{head}{README_BEGIN}\n{table}{README_END}{tail}"


def logged(path: Path, column: str) -> list[tuple[int, float]]:
    """(step, value) of every row of a metrics.csv that logged `column` (none for a run
    without that term, e.g. a baseline's `loss_a`)."""
    with open(path, newline="") as f:
        rows = csv.DictReader(f)
        return [(int(float(r["step"])), float(r[column])) for r in rows if r.get(column)]


def window_means(path: Path, column: str, windows: list[tuple[int, int]]) -> dict:
    """{"LO:HI": mean of `column` over logged rows with LO < step <= HI}, to 4 places.

    A run without that term leaves its cells empty: None."""
    rows = logged(path, column)
    out = {}
    for lo, hi in windows:
        vals = [v for s, v in rows if lo < s <= hi]
        out[f"{lo}:{hi}"] = round(sum(vals) / len(vals), 4) if vals else None
    return out
