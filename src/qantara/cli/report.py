"""`qantara rollouts` and `qantara report`."""

from __future__ import annotations

import json
import sys


def cmd_rollouts(args) -> int:
    from .. import checkpoint
    from ..report.rollouts import decoded_rollouts, plot_rollouts

    model, cfg, norm, _ = checkpoint.load(args.checkpoint)
    r = decoded_rollouts(model, cfg, norm, args.data, args.episodes, args.steps, args.seed)
    plot_rollouts(r, args.out, f"{args.checkpoint}: open-loop rollouts from one frame")
    print(json.dumps({"latent_mse_per_step": r["latent_mse_per_step"]}, indent=1))
    print(f"wrote {args.out}")
    return 0


def cmd_report(args) -> int:
    from ..report.page import build_report

    index = build_report(args.run, args.eval or [], args.out, args.data)
    print(f"wrote {index}")
    if args.screenshot:
        from ..report.browser import missing_images, screenshot

        shot = index.parent / "screenshot.png"
        seen = screenshot(index, shot)
        print(f"wrote {shot}: {json.dumps(seen)}")
        missing = missing_images(index)
        if missing or seen["complaints"] or seen["broken_images"] or seen["pixel_std"] < 10:
            print(f"the page has problems: missing images {missing}", file=sys.stderr)
            return 1
    return 0


def add_commands(sub) -> None:
    r = sub.add_parser(
        "rollouts",
        help="decoded open-loop rollouts under dataset, BC and video-inverse actions (PNG)",
    )
    r.add_argument("--checkpoint", required=True, help="run directory or checkpoint folder")
    r.add_argument("--data", required=True, help="dataset the start frames and actions come from")
    r.add_argument("--out", required=True, help="the PNG to write")
    r.add_argument("--episodes", type=int, default=3)
    r.add_argument("--steps", type=int, default=6, help="rollout steps after the context frame")
    r.add_argument("--seed", type=int, default=0, help="picks the episodes and the noises")
    r.set_defaults(fn=cmd_rollouts)

    p = sub.add_parser("report", help="a static HTML report of a run (config, curves, SR, GIFs)")
    p.add_argument("run", help="run directory or checkpoint folder")
    p.add_argument("--eval", nargs="*", help="evaluation JSONs (qantara eval --out) to include")
    p.add_argument("--out", help="folder of index.html and its images (default RUN/report)")
    p.add_argument("--data", help="dataset for the decoded rollouts (default: the eval's)")
    p.add_argument(
        "--screenshot",
        action="store_true",
        help="also render the page in headless Chromium to screenshot.png and check it",
    )
    p.set_defaults(fn=cmd_report)
