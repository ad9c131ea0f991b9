"""Table 3 at cpu scale beside the paper's: results/ablations-cpu.json and .md.

Reads the sweep's cells (RESULTS/suite/ENV-RECIPE-cpu-sSEED.json, benchmarks/experiments/sweep.py)
and the reference row from the suite's own cells (results/suite/ENV-cpu-sSEED.json); then the
appendix rows (residual, gamma, dropout: Push-T) and the inference sweeps (K of CEM's state
axis, of BC's and video-inverse's action axis: RESULTS/inference/), each beside the paper's.
Per recipe and column: the mean and population std over training seeds, the number of
seeds, and a dagger where the std exceeds 15 SR (the paper's collapse mark); last, each
trained cell's final state loss against the reference's (RESULTS/suite/*-metrics.csv).

    python benchmarks/experiments/ablation_table.py [--sweep benchmarks/experiments/ablations.yaml]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import atomic  # noqa: E402
from qantara.report.ablations import (  # noqa: E402
    COLUMNS,
    PAPER,
    PAPER_APPENDIX,
    PAPER_K_CEM,
    appendix,
    appendix_markdown,
    eval_data,
    inference_table,
    load,
    markdown,
    state_loss_markdown,
    state_losses,
    table,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", type=Path, default=Path("benchmarks/experiments/ablations.yaml"))
    ap.add_argument("--suite", type=Path, default=Path("results/suite"))
    ap.add_argument("--out", type=Path, default=Path("results/ablations-cpu.json"))
    ap.add_argument("--results", help="the sweep's results folder (default: the file's)")
    args = ap.parse_args()
    doc = load(args.sweep)
    if args.results:
        doc["results"] = args.results
    rows = table(doc, args.suite)
    extra, k_rows = appendix(doc, args.suite), inference_table(doc, args.suite)
    losses = state_losses(doc, args.suite)
    mixed = eval_data(doc, args.suite)
    write_result(
        args.out,
        {
            "command": "python benchmarks/experiments/ablation_table.py " + " ".join(sys.argv[1:]),
            "columns": [f"{e}/{p}" for e, p in COLUMNS],
            "rows": rows,
            "paper": PAPER,
            "appendix_rows": extra,
            "paper_appendix_pusht_cem": PAPER_APPENDIX,
            "inference": k_rows,
            "paper_k_cem": PAPER_K_CEM,
            "final_state_loss": losses,
            # env -> data_sha256 -> files, where cells were evaluated on different data
            "eval_data_sha256_mixed": mixed,
        },
    )
    note = "".join(
        f"\n**Not comparable**: {env}'s cells were evaluated on different data "
        f"({len(d)} `data_sha256` values; `eval_data_sha256_mixed` in the JSON)\n"
        for env, d in mixed.items()
    )
    atomic.write_text(
        args.out.with_suffix(".md"),
        markdown(rows)
        + "\n"
        + appendix_markdown(extra, k_rows)
        + state_loss_markdown(losses)
        + note,
    )


if __name__ == "__main__":
    main()
