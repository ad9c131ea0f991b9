"""The paper's ablations at cpu scale: the sweep file (recipes, each a list of config flags,
and the cells: recipes x envs x train seeds; inference sweeps, a plan flag's values on the
suite's own checkpoints) and Table 3, the appendix rows and the K sweeps from the cells it
made, beside the paper's numbers. benchmarks/experiments/sweep.py runs the cells;
ablation_table.py writes the tables."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError
from .tables import data_digests, logged


def load(path: Path) -> dict:
    """The sweep file, checked: every cell names known recipes; flags are strings."""
    doc = yaml.safe_load(Path(path).read_text())
    recipes = doc.get("recipes") or {}
    for name, flags in recipes.items():
        if not isinstance(flags, list) or not all(isinstance(f, str) for f in flags):
            raise ConfigError(f"{path}: recipe {name!r} must be a list of strings (flags)")
    for cell in doc.get("cells") or []:
        unknown = [r for r in cell["recipes"] if r not in recipes]
        if unknown:
            raise ConfigError(f"{path}: unknown recipe(s) {unknown}; known: {sorted(recipes)}")
    for name, sweep in (doc.get("inference") or {}).items():
        need = {"flag", "values", "paradigm", "envs", "seeds"}
        if not isinstance(sweep, dict) or need - set(sweep):
            raise ConfigError(f"{path}: inference sweep {name!r} needs {sorted(need)}")
        if not str(sweep["flag"]).startswith("plan."):
            raise ConfigError(f"{path}: inference sweep {name!r} sets a plan.* flag only")
    return doc


def cells(doc: dict, only: list[str] | None = None) -> list[tuple[str, str, int]]:
    """(recipe, env, seed) in the file's order, each once."""
    out: list[tuple[str, str, int]] = []
    for cell in doc.get("cells") or []:
        for recipe in cell["recipes"]:
            if only and recipe not in only:
                continue
            for env in cell["envs"]:
                for seed in cell["seeds"]:
                    if (recipe, env, int(seed)) not in out:
                        out.append((recipe, env, int(seed)))
    return out


def result_path(doc: dict, recipe: str, env: str, seed: int) -> Path:
    return (
        Path(doc.get("results", "results/experiments/ablations"))
        / "suite"
        / f"{env}-{recipe}-cpu-s{seed}.json"
    )


def inference_cells(doc: dict, only: list[str] | None = None) -> list[tuple[str, str, int, str]]:
    """(sweep, env, seed, value) of every inference sweep, in the file's order."""
    out = []
    for name, sweep in (doc.get("inference") or {}).items():
        if only and name not in only:
            continue
        for env in sweep["envs"]:
            for seed in sweep["seeds"]:
                out += [(name, env, int(seed), str(v)) for v in sweep["values"]]
    return out


def inference_path(doc: dict, name: str, env: str, seed: int, value: str) -> Path:
    results = Path(doc.get("results", "results/experiments/ablations"))
    return results / "inference" / f"{env}-{name}{value}-cpu-s{seed}.json"


def suite_value(suite_cell: dict, flag: str) -> str:
    """The value of plan.KEY the suite cell was evaluated with, as the sweep file writes it."""
    return str(suite_cell["plan"][flag.removeprefix("plan.")])


def checkpoint_is_suite_cells(suite_cell: dict, suite_path: Path, ckpt: Path) -> bool:
    """Whether the shipped checkpoint holds the weights the suite cell measured (a former
    cell's checkpoint may still sit under the same name): by the sha256 the cell records,
    or for a cell saved before cells recorded one, by the weights committed with it."""
    from ..eval.evaluate import same_weights

    if not (ckpt / "model.safetensors").is_file():
        return False
    return same_weights(suite_cell, suite_path, ckpt)


# (env, paradigm) columns of the paper's Table 3
COLUMNS = [("pusht", "cem"), ("cube", "cem"), ("reacher", "cem")]
COLUMNS += [("pusht", "bc"), ("pusht", "video_inverse")]
PAPER = {  # mean, pop-std over 3 train seeds (Table 3)
    "reference": [(90.1, 1.1), (93.7, 0.7), (80.9, 1.8), (82.1, 1.0), (83.2, 0.6)],
    "uniform5": [(53.3, 9.6), (86.9, 1.0), (57.5, 6.9), (81.6, 1.0), (49.7, 1.3)],
    "drop-policy": [(27.2, 32.5), (89.9, 4.5), (82.3, 4.0), (20.4, 21.3), (21.7, 22.9)],
    "drop-inverse": [(69.1, 23.7), (89.9, 0.9), (78.9, 2.2), (65.5, 25.6), (35.3, 15.7)],
    "drop-video": [(87.3, 1.7), (93.7, 0.2), (80.1, 1.7), (81.6, 1.2), (81.6, 0.3)],
    "drop-joint": [(61.7, 41.1), (91.2, 2.3), (76.7, 2.2), (56.7, 38.1), (56.8, 37.3)],
    "fwd-policy": [(88.5, 1.4), (91.9, 0.2), (76.4, 0.6), (82.3, 0.8), (7.5, 1.5)],
    "video-inverse": [(10.4, 7.7), (67.9, 4.8), (26.3, 2.2), (20.5, 9.2), (37.6, 22.4)],
    "forward-only": [(62.0, 33.9), (76.3, 7.6), (56.0, 23.4), (2.4, 0.0), (2.0, 0.0)],
}
COLLAPSE_STD = 15.0
# the appendix rows, Push-T CEM (mean, pop-std over 3 train seeds; the paper's reference there
# is 89.3 +- 1.7, its gamma table at K = 1); dropout 0.1 is reported as a suite average only
# (84.9 against 88.3 at p = 0)
APPENDIX_COLUMNS = [("pusht", "cem"), ("pusht", "bc"), ("pusht", "video_inverse")]
PAPER_APPENDIX = {
    "residual-off": (74.1, 12.3),
    "gamma0": (31.5, 43.4),
    "gamma2": (53.6, 44.9),
    "dropout0.1": None,
}
# CEM's state-axis K on the trained checkpoints (gamma 1), per env; the paper's BC K sweep is
# a sentence (Push-T BC within 2.9 SR over K in {1, 2, 4, 8}, best at 4)
_K_ENVS = ("pusht", "tworoom", "cube", "reacher")
PAPER_K_CEM = {
    k: dict(zip(_K_ENVS, row, strict=True))
    for k, row in {
        "1": [(89.1, 1.3), (100.0, 0.0), (93.3, 0.7), (80.5, 3.0)],
        "2": [(88.0, 0.9), (100.0, 0.0), (93.3, 2.1), (80.1, 1.9)],
        "4": [(90.1, 1.1), (100.0, 0.0), (93.7, 0.7), (80.9, 1.8)],
        "8": [(87.2, 1.4), (100.0, 0.0), (93.2, 0.6), (78.7, 1.9)],
    }.items()
}


def _stats(rates: list[float]) -> dict | None:
    if not rates:
        return None
    return {"mean": float(np.mean(rates)), "std": float(np.std(rates)), "seeds": len(rates)}


def _rate(paradigm: dict, first_seeds: int | None = None) -> float:
    """A paradigm's success rate; with `first_seeds`, the mean over its first that many eval
    seeds (a suite cell ran 3, an ablation or inference cell the first 2)."""
    per_seed = paradigm.get("success_rate_per_seed")
    if first_seeds and per_seed and len(per_seed) > first_seeds:
        return float(np.mean(per_seed[:first_seeds]))
    return paradigm["success_rate"]


def _cell(files: list[Path], paradigm: str, first_seeds: int | None = None) -> dict | None:
    rates = []
    for f in files:
        doc = json.loads(f.read_text())
        if paradigm in doc.get("paradigms", {}):
            rates.append(_rate(doc["paradigms"][paradigm], first_seeds))
    return _stats(rates)


def _suite_files(suite: Path, env: str) -> list[Path]:
    """The suite's own Qantara cells of env (no baseline, no variant)."""
    pattern = re.compile(rf"^{env}-cpu-s\d+\.json$")
    return [f for f in sorted(suite.glob(f"{env}-cpu-s*.json")) if pattern.match(f.name)]


def table(doc: dict, suite: Path, columns=None, recipes=None) -> dict:
    """Per recipe (the reference first: the suite's cells, over the same first eval seeds as
    the ablation cells), one cell per (env, paradigm) of `columns` (Table 3's by default)
    over every recipe of the file not in the appendix."""
    columns = columns or COLUMNS
    recipes = recipes or [r for r in doc["recipes"] if r not in PAPER_APPENDIX]
    ablations = Path(doc.get("results", "results/experiments/ablations")) / "suite"
    rows = {}
    for recipe in ["reference", *recipes]:
        row = []
        for env, paradigm in columns:
            if recipe == "reference":
                files = _suite_files(suite, env)
                row.append(_cell(files, paradigm, int(doc.get("eval_seeds", 2))))
            else:
                files = sorted(ablations.glob(f"{env}-{recipe}-cpu-s*.json"))
                row.append(_cell(files, paradigm))
        rows[recipe] = row
    return rows


def eval_data(doc: dict, suite: Path) -> dict:
    """Per env whose cells (the suite's reference cells, the sweep's trained and inference
    cells) record more than one evaluation-data digest: digest -> files. Empty when every
    row compares runs on the same episodes."""
    results = Path(doc.get("results", "results/experiments/ablations"))
    cell = re.compile(r"-cpu-s\d+\.json$")  # evaluations, not the training summaries beside
    envs = {e for e, _ in COLUMNS + APPENDIX_COLUMNS}
    envs |= {e for sweep in (doc.get("inference") or {}).values() for e in sweep["envs"]}
    out = {}
    for env in sorted(envs):
        files = _suite_files(suite, env)
        for sub in ("suite", "inference"):
            files += sorted((results / sub).glob(f"{env}-*-cpu-s*.json"))
        files = [f for f in files if cell.search(f.name) and f.stat().st_size]
        runs = [(None, f, json.loads(f.read_text())) for f in files]
        digests = data_digests(runs)
        if len(digests) > 1:
            out[env] = digests
    return out


def appendix(doc: dict, suite: Path) -> dict:
    """The appendix recipes of the file (residual, gamma, dropout) on Push-T's paradigms."""
    recipes = [r for r in doc["recipes"] if r in PAPER_APPENDIX]
    return table(doc, suite, APPENDIX_COLUMNS, recipes) if recipes else {}


def inference_table(doc: dict, suite: Path) -> dict:
    """sweep -> value -> env -> cell over training seeds. A training seed's rate is the mean
    over the sweep's eval seeds; at the value the suite cell planned with, it is the suite
    cell's own rate over the same first eval seeds (marked "suite": True)."""
    n_seeds = int(doc.get("eval_seeds", 2))
    cells: dict[Path, dict | None] = {}  # each suite cell read once, not once per value

    def suite_cell(f: Path) -> dict | None:
        if f not in cells:
            cells[f] = json.loads(f.read_text()) if f.exists() else None
        return cells[f]

    out: dict = {}
    for name, sweep in (doc.get("inference") or {}).items():
        p = sweep["paradigm"]
        out[name] = {}
        for value in map(str, sweep["values"]):
            row = {}
            for env in sweep["envs"]:
                rates, from_suite = [], False
                for seed in sweep["seeds"]:
                    cell = suite_cell(suite / f"{env}-cpu-s{seed}.json")
                    if cell is None:
                        continue
                    if suite_value(cell, sweep["flag"]) == value:
                        rates.append(_rate(cell["paradigms"][p], n_seeds))
                        from_suite = True
                        continue
                    g = inference_path(doc, name, env, int(seed), value)
                    if g.exists() and g.stat().st_size:
                        rates.append(json.loads(g.read_text())["paradigms"][p]["success_rate"])
                stats = _stats(rates)
                row[env] = stats and {**stats, "suite": from_suite}
            out[name][value] = row
    return out


# the paper's collapse by loss: a collapsed seed's state loss plateaus near 10x the reference's
COLLAPSE_LOSS_RATIO = 10.0
FINAL_STEPS = 500  # the window a run's final state loss is averaged over


def final_state_loss(metrics: Path, steps: int = FINAL_STEPS) -> float | None:
    """loss_z averaged over a run's last `steps` logged steps (its metrics.csv), or None."""
    rows = logged(metrics, "loss_z") if metrics.is_file() else []
    if not rows:
        return None
    last = rows[-1][0]
    return float(np.mean([v for s, v in rows if s > last - steps]))


def state_losses(doc: dict, suite: Path) -> dict:
    """env -> recipe -> {seed: final state loss, "ratio": {seed: its ratio to the reference
    mean}} for the reference (the suite's cells) and every recipe run on env. A recipe that
    samples other taus averages its state loss over other points, so a ratio near 1 says
    "no collapse", not "the same fit"."""
    ablations = Path(doc.get("results", "results/experiments/ablations")) / "suite"
    out: dict = {}
    for recipe, env, seed in cells(doc):
        refs = out.setdefault(env, {"reference": {}})["reference"]
        if str(seed) not in refs:  # each reference run read once, not once per recipe
            ref = final_state_loss(suite / f"{env}-cpu-s{seed}-metrics.csv")
            if ref is not None:
                refs[str(seed)] = ref
        loss = final_state_loss(ablations / f"{env}-{recipe}-cpu-s{seed}-metrics.csv")
        if loss is not None:
            out[env].setdefault(recipe, {})[str(seed)] = loss
    for by_recipe in out.values():
        ref = list(by_recipe["reference"].values())
        mean = float(np.mean(ref)) if ref else None
        for recipe, seeds in by_recipe.items():
            ratio = {s: v / mean for s, v in seeds.items()} if mean else {}
            by_recipe[recipe] = {"seeds": seeds, "ratio": ratio}
    return {env: r for env, r in out.items() if len(r) > 1}


def state_loss_markdown(losses: dict) -> str:
    """One line per (env, recipe): each seed's final state loss and its ratio."""
    if not losses:
        return ""
    lines = [
        f"Final state loss (loss_z over the last {FINAL_STEPS} steps) per train seed and "
        f"its ratio to the reference's mean on that env; ! marks >= "
        f"{COLLAPSE_LOSS_RATIO:g}x (the paper's collapsed seeds plateau near 10x)",
        "",
        "| env | recipe | per seed: loss (ratio) |",
        "|---|---|---|",
    ]
    for env, by_recipe in losses.items():
        for recipe, c in by_recipe.items():
            parts = []
            for s, v in c["seeds"].items():
                r = c["ratio"].get(s)
                mark = "" if r is None else f" ({r:.2f}x{'!' if r >= COLLAPSE_LOSS_RATIO else ''})"
                parts.append(f"s{s} {v:.4f}{mark}")
            lines.append(f"| {env} | {recipe} | {', '.join(parts)} |")
    return "\n".join(lines) + "\n"


def _fmt(c) -> str:
    if c is None:
        return "not run"
    mark = "+" if c["std"] > COLLAPSE_STD else ""
    return f"{c['mean']:.1f} +- {c['std']:.1f}{mark} ({c['seeds']})"


def _paper(p) -> str:
    return "-" if p is None else f"{p[0]:.1f} +- {p[1]:.1f}"


def appendix_markdown(rows: dict, k_rows: dict) -> str:
    lines = []
    if rows:
        head = " | ".join(f"{e} {p}" for e, p in APPENDIX_COLUMNS)
        lines += [
            "Appendix rows at cpu scale (residual, gamma, dropout): SR %, seeds in brackets "
            "(the reference over the cells' eval seeds); "
            "the paper's Push-T CEM beside (its reference there: 89.3 +- 1.7; dropout 0.1 it "
            "gives as a suite average only, 84.9 against 88.3 at p = 0)",
            "",
            f"| recipe | {head} | paper pusht cem |",
            "|---|" + "---|" * (len(APPENDIX_COLUMNS) + 1),
        ]
        for recipe, row in rows.items():
            paper = (89.3, 1.7) if recipe == "reference" else PAPER_APPENDIX.get(recipe)
            cells = " | ".join(_fmt(c) for c in row)
            lines.append(f"| {recipe} | {cells} | {_paper(paper)} |")
        lines.append("")
    for name, by_value in k_rows.items():
        envs = list(next(iter(by_value.values()), {}))
        paper = PAPER_K_CEM if name == "cem-K" else {}
        lines += [
            f"{name} on the suite's checkpoints: SR %, seeds in brackets; * the suite cell's "
            "own value (its first eval seeds)" + ("; paper beside (gamma 1)" if paper else ""),
            "",
            "| value | " + " | ".join(envs) + " |",
            "|---|" + "---|" * len(envs),
        ]
        for value, row in by_value.items():
            cells = []
            for env in envs:
                c = row.get(env)
                text = _fmt(c) + ("*" if c and c.get("suite") else "")
                if paper:
                    text += f" / paper {_paper(paper.get(value, {}).get(env))}"
                cells.append(text)
            lines.append(f"| {value} | " + " | ".join(cells) + " |")
        lines.append("")
    # a blank line after the last table, so the section that follows is not read as its row
    return "\n".join(lines) + "\n" if lines else ""


def markdown(rows: dict) -> str:
    head = " | ".join(f"{e} {p}" for e, p in COLUMNS)
    lines = [
        "Table 3 layout at cpu scale: SR % mean +- population std over training seeds "
        "(seeds in brackets; + marks std > 15, the paper's collapse), paper beside it; the "
        "reference is the suite's cells over the first eval seeds, the ones each cell ran",
        "",
        f"| recipe | {head} |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for recipe, row in rows.items():
        paper = PAPER.get(recipe)
        cells = [f"{_fmt(c)} / paper {_paper(paper and paper[i])}" for i, c in enumerate(row)]
        lines.append(f"| {recipe} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
