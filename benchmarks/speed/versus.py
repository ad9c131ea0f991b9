"""Any benchmark script of this repository, an earlier commit's code against this code.

    python benchmarks/speed/versus.py --baseline REV [--rounds 3] --out results/X.json \
        -- planning.py --presets cpu paper --episodes 1 --repeats 3

Both versions run the script of this checkout (the same measurement), each with its own
`src` first on the path (the earlier one from a temporary git worktree), as separate
processes in alternating rounds: this host's speed drifts by tens of percent over
minutes, and alternating makes the drift fall on both alike. Every timing leaf of the
script's JSON (a key ending in `_ms` or `_s`) is reported as the median over the rounds
for each version, with after / before.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # benchmarks/: _timing

from qantara.timing import median_leaves  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=True, help="the earlier commit")
    ap.add_argument(
        "--after", default=None, help="the later commit (default: this checkout's code)"
    )
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", required=True)
    ap.add_argument("script", nargs=argparse.REMAINDER, help="-- SCRIPT.py [its arguments]")
    args = ap.parse_args()
    script = args.script[1:] if args.script[:1] == ["--"] else args.script
    if not script or not (HERE / script[0]).is_file():
        ap.error("name a script under benchmarks/ after --")
    from _timing import worktree, write_result
    from tqdm import tqdm

    runs = {"before": [], "after": []}
    with contextlib.ExitStack() as stack:
        sha, tree = stack.enter_context(worktree(args.baseline))
        after_src = HERE.parents[1] / "src"
        if args.after:  # a recorded comparison is remade with the code it recorded
            after_src = stack.enter_context(worktree(args.after))[1] / "src"
        srcs = {"before": tree / "src", "after": after_src}
        for k, src in srcs.items():  # each version imports its own package
            probe = [sys.executable, "-c", "import qantara; print(qantara.__file__)"]
            env = {**os.environ, "PYTHONPATH": str(src)}
            got = subprocess.run(probe, env=env, capture_output=True, text=True, check=True)
            if not Path(got.stdout.strip()).is_relative_to(src):
                raise RuntimeError(f"{k}: imports {got.stdout.strip()}, not from {src}")
        for r in tqdm(range(args.rounds), desc="rounds"):
            for k in ("before", "after") if r % 2 == 0 else ("after", "before"):
                out = tree.parent / f"{k}-{r}.json"
                cmd = [sys.executable, str(HERE / script[0]), *script[1:], "--out", str(out)]
                env = {**os.environ, "PYTHONPATH": str(srcs[k])}
                subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
                runs[k].append(json.loads(out.read_text()))
    before, after = median_leaves(runs["before"]), median_leaves(runs["after"])
    write_result(
        args.out,
        {
            "command": "python benchmarks/speed/versus.py " + shlex.join(sys.argv[1:]),
            "baseline": sha,
            "rounds": args.rounds,
            "before": before,
            "after": after,
            "after_over_before": {k: after[k] / before[k] for k in before if k in after},
            "runs": runs,
        },
    )


if __name__ == "__main__":
    main()
