"""The paper's ablations at cpu scale: the sweep file (recipes, each a list of config flags,
and the cells: recipes x envs x train seeds) and Table 3 from the cells it made, beside the
paper's rows. benchmarks/experiments/sweep.py runs the cells; ablation_table.py writes the
table."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError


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


def _cell(files: list[Path], paradigm: str) -> dict | None:
    rates = []
    for f in files:
        doc = json.loads(f.read_text())
        if paradigm in doc.get("paradigms", {}):
            rates.append(doc["paradigms"][paradigm]["success_rate"])
    if not rates:
        return None
    return {"mean": float(np.mean(rates)), "std": float(np.std(rates)), "seeds": len(rates)}


def table(doc: dict, suite: Path) -> dict:
    ablations = Path(doc.get("results", "results/experiments/ablations")) / "suite"
    rows = {}
    for recipe in ["reference", *doc["recipes"]]:
        row = []
        for env, paradigm in COLUMNS:
            if recipe == "reference":
                pattern = re.compile(rf"^{env}-cpu-s\d+\.json$")
                files = [
                    f for f in sorted(suite.glob(f"{env}-cpu-s*.json")) if pattern.match(f.name)
                ]
            else:
                files = sorted(ablations.glob(f"{env}-{recipe}-cpu-s*.json"))
            row.append(_cell(files, paradigm))
        rows[recipe] = row
    return rows


def markdown(rows: dict) -> str:
    def fmt(c):
        if c is None:
            return "not run"
        mark = "+" if c["std"] > COLLAPSE_STD else ""
        return f"{c['mean']:.1f} +- {c['std']:.1f}{mark} ({c['seeds']})"

    head = " | ".join(f"{e} {p}" for e, p in COLUMNS)
    lines = [
        "Table 3 layout at cpu scale: SR % mean +- population std over training seeds "
        "(seeds in brackets; + marks std > 15, the paper's collapse), paper beside it",
        "",
        f"| recipe | {head} |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for recipe, row in rows.items():
        paper = PAPER.get(recipe)
        cells = []
        for i, c in enumerate(row):
            ref = "-" if paper is None else f"{paper[i][0]:.1f} +- {paper[i][1]:.1f}"
            cells.append(f"{fmt(c)} / paper {ref}")
        lines.append(f"| {recipe} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
