"""The `eval` and `demo` subcommands."""

from __future__ import annotations

from ..errors import ConfigError


def plan_from_flags(checkpoint_path: str, flags: list[str]) -> dict:
    """`--plan.key VALUE` flags over the checkpoint's plan -> the values that change."""
    import dataclasses

    from .. import checkpoint
    from ..config.flags import parse_flags

    bad = [f for f in flags if f.startswith("--") and not f.startswith("--plan.")]
    if bad:
        raise ConfigError(f"eval takes plan.* config flags only, got {bad[0]}")
    base = checkpoint.config_of(checkpoint.read_doc(checkpoint_path))
    new = parse_flags(base, flags, "qantara eval").plan
    old = base.plan
    return {
        f.name: getattr(new, f.name)
        for f in dataclasses.fields(new)
        if getattr(new, f.name) != getattr(old, f.name)
    }


def cmd_eval(args) -> int:
    import time

    from ..eval.evaluate import evaluate, markdown_table, save_result, with_provenance

    t0 = time.perf_counter()

    names = [args.paradigm]
    if args.paradigm == "all":  # every paradigm the checkpoint's model serves
        from .. import checkpoint
        from ..model.world_model import MODEL_PARADIGMS

        model = checkpoint.read_doc(args.checkpoint)["config"].get("model", "qantara")
        names = list(MODEL_PARADIGMS.get(model, ()))
    plan = plan_from_flags(args.checkpoint, args.config_flags)
    seeds = tuple(range(args.seed, args.seed + args.eval_seeds))
    res = evaluate(
        args.checkpoint,
        args.data,
        names,
        episodes=args.episodes,
        seeds=seeds,
        cached=not args.full_recompute,
        gif=args.gif,
        plan_overrides=plan,
        latency_episodes=args.latency_episodes,
    )
    res["command"] = args.command_line
    res["wall_seconds_total"] = time.perf_counter() - t0  # load, every paradigm, GIF
    res = with_provenance(res)  # so the printed table names the host, as the saved one does
    print(markdown_table(res))
    if args.out:
        save_result(args.out, res)
        print(f"wrote {args.out}")
    return 0


def cmd_demo(args) -> int:
    from ..demo import demo

    demo(args.out, episodes=args.episodes, steps=args.steps, eval_episodes=args.eval_episodes)
    return 0


def add_commands(sub) -> None:
    e = sub.add_parser(
        "eval",
        help="evaluate a checkpoint's paradigms (LeWM-suite protocol)",
        allow_abbrev=False,
        description="Evaluate a checkpoint. Any plan value is a flag, --plan.key VALUE (e.g. "
        "--plan.candidates 100 --plan.precision fp32; `qantara train --help` lists them); "
        "unset keys keep the checkpoint's.",
    )
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--data", required=True, help="dataset whose episodes give starts and goals")
    e.add_argument(
        "--paradigm",
        choices=["cem", "bc", "video_inverse", "gcbc", "bc_rank", "bc_cem", "all"],
        default="all",
        help="all: the paper's paradigms the checkpoint's model serves (Qantara: cem, bc, "
        "video_inverse; LeWM: cem; GCBC: gcbc). Goal-aware BC from a Qantara checkpoint, by "
        "name: bc_rank (plan.proposals BC chunks rolled out by the forward edge, the one "
        "ending nearest the goal executed) and bc_cem (CEM from those chunks' mean and std, "
        "plan.refine_iterations iterations)",
    )
    e.add_argument("--episodes", type=int, default=50)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--eval-seeds", type=int, default=1, help="seeds seed .. seed+n-1")
    e.add_argument("--out", help="JSON result (a Markdown table is written beside it)")
    e.add_argument("--gif", help="GIF of a few episodes, observation beside goal")
    e.add_argument(
        "--latency-episodes",
        type=int,
        default=5,
        help="batch-1 episodes timed per paradigm after one warm-up (0: skip the latency run)",
    )
    e.add_argument("--full-recompute", action="store_true", help="reference rollout, no cache")
    e.set_defaults(fn=cmd_eval, takes_config_flags=True)

    d = sub.add_parser("demo", help="collect Two-Room, train the cpu preset, evaluate all three")
    d.add_argument("--out", default="runs/demo")
    d.add_argument("--episodes", type=int, default=400)
    d.add_argument("--steps", type=int, default=1200)
    d.add_argument("--eval-episodes", type=int, default=20)
    d.set_defaults(fn=cmd_demo)
