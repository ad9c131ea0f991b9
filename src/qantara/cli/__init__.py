"""`qantara collect | inspect | convert | export-dataset | train | export | card | eval | demo`
(and the viewing commands of cli/report.py)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from ..errors import ConfigError, QantaraError


def _write_json(path: str | Path, doc: dict) -> None:
    from ..atomic import write_json
    from ..provenance import provenance

    write_json(path, {**doc, "provenance": provenance(doc.get("command"))})


def cmd_collect(args) -> int:
    from ..data.collect import collect

    kw = {"render_every": args.render_every} if args.render_every else {}
    if args.policy:
        kw["policy"] = args.policy
    env_kwargs = {}
    if args.look:
        if args.env not in ("cube", "reacher"):
            raise ConfigError(f"--look is Cube's and Reacher's option, not {args.env}'s")
        env_kwargs["look"] = args.look
    stats = collect(
        args.env,
        args.episodes,
        args.out,
        seed=args.seed,
        workers=args.workers,
        image_size=args.image_size,
        max_steps=args.max_steps,
        collector_kwargs=kw,
        env_kwargs=env_kwargs,
    )
    print(
        f"wrote {args.out}: {stats['episodes']} episodes, {stats['env_steps']} env steps in "
        f"{stats['seconds']:.1f} s ({stats['env_steps_per_s']:.0f} steps/s)"
    )
    if args.results:
        _write_json(args.results, {"command": args.command_line, **stats})
    return 0


def cmd_inspect(args) -> int:
    """The file's summary, then the layout check training runs: a file training would
    refuse is reported as such (exit 2), not shown as if it were fine."""
    from ..data import describe
    from ..data.hdf5 import open_dataset, validate
    from ..errors import DatasetError

    print(describe(args.path))
    try:
        with open_dataset(args.path) as f:
            validate(args.path, f)
    except DatasetError as e:
        print(f"qantara inspect: not a usable dataset: {e}", file=sys.stderr)
        return 2
    print("  layout: ok (the checks `qantara train` runs)")
    return 0


def cmd_convert(args) -> int:
    from ..data import lerobot

    done = lerobot.convert(
        args.path,
        args.out,
        image_key=args.image_key,
        action_key=args.action_key,
        state_key=args.state_key,
        image_size=args.image_size,
        max_episodes=args.episodes,
    )
    fps = lerobot.read_info(args.path)["fps"]
    print(
        f"wrote {args.out}: {done['episodes']} episodes, {done['frames']} frames from {args.path} "
        f"({fps} fps). Train on it with `qantara train --data {args.out} --frameskip N` (N "
        "recorded frames between the frames a clip reads; one action token holds N actions)"
    )
    return 0


def cmd_export_dataset(args) -> int:
    from ..data import lerobot

    done = lerobot.export(args.data, args.out, fps=args.fps, task=args.task)
    print(
        f"wrote {done['out']}: LeRobot {lerobot.VERSION}, {done['episodes']} episodes, "
        f"{done['frames']} frames"
    )
    return 0


def cmd_export(args) -> int:
    from ..hub import save_pretrained

    out = save_pretrained(args.checkpoint, args.out, tuple(args.float16), args.metrics)
    size = (out / "model.safetensors").stat().st_size
    half = f", {' '.join(args.float16)} in float16" if args.float16 else ""
    print(f"{out}: weights {size / 1e6:.1f} MB{half} + config.json + README.md (model card)")
    return 0


def cmd_card(args) -> int:
    from ..hub import write_card

    print(f"wrote {write_card(args.checkpoint, args.metrics, args.note)}")
    return 0


def cmd_train(args) -> int:
    from .. import checkpoint
    from ..config import Config, preset
    from ..config.flags import merged, parse_flags, read_config_file
    from ..data.hdf5 import dataset_env
    from ..train.loop import train

    resuming = args.resume and args.out and (Path(args.out) / "latest").exists()
    if resuming:
        # the checkpoint's config is the run's; values given here are checked against it
        base = Config.from_json(checkpoint.read_doc(args.out)["config"])
        for flag, given, saved in (
            ("preset", args.preset, base.preset),
            ("model", args.model, base.model),
        ):
            if given is not None and given != saved:
                raise ConfigError(
                    f"--resume: {args.out} was trained with --{flag} {saved}, not {given}"
                )
    else:
        # the data's env picks its measured cpu recipe; a missing file is reported by train,
        # after the flags are checked
        env = dataset_env(args.data) if args.data and Path(args.data).is_file() else None
        base = preset(args.preset or "cpu", args.model or "qantara", env)
    if args.help:
        print(args.parser.format_help())
        print("config keys (defaults: the preset's, or the resumed run's):")
        parse_flags(base, [], "qantara train", help_only=True)
    if not args.data or not args.out:
        raise ConfigError("train needs --data PATH and --out DIR (see qantara train --help)")
    if args.config:
        base = merged(base, read_config_file(args.config), args.config)
    flags = list(args.config_flags)
    if args.steps is not None:
        flags += ["--train.steps", str(args.steps)]
    if args.epochs is not None:
        flags += ["--train.epochs", str(args.epochs), "--train.steps", "0"]
    if args.seed is not None:
        flags += ["--train.seed", str(args.seed)]
    cfg = parse_flags(base, flags, "qantara train")
    summary = train(
        args.data, cfg, args.out, resume=args.resume, allow_config_change=args.allow_config_change
    )
    print(json.dumps(summary, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    from .. import envs

    p = argparse.ArgumentParser(prog="qantara", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)

    c = sub.add_parser(
        "collect",
        help="generate an offline dataset with a scripted collector",
        description="Generate an offline dataset with a scripted collector. Episodes are "
        "committed in shards of 50 under OUT.parts/; the same command run again after a kill "
        "generates only the missing shards.",
    )
    c.add_argument("env", choices=envs.names())
    c.add_argument("--episodes", type=int, required=True)
    c.add_argument("--out", required=True)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--image-size", type=int, default=64)
    c.add_argument("--max-steps", type=int, help="episode length (default: the env's)")
    c.add_argument(
        "--render-every",
        type=int,
        help="cube: render only rows with step %% k == 0 (the frames clips with frameskip k read)",
    )
    c.add_argument(
        "--policy",
        help="the collector: pusht expert|mixed|weak|edges (default expert), "
        "reacher expert|random|mixed (default expert)",
    )
    c.add_argument(
        "--look",
        choices=["fast", "original"],
        help="cube, reacher: original (default, the benchmark's picture) or fast (a quicker look)",
    )
    c.add_argument("--results", help="also write the collection rate to this JSON file")
    c.set_defaults(fn=cmd_collect)

    i = sub.add_parser("inspect", help="print a dataset's episodes, columns, shapes, dtypes")
    i.add_argument("path")
    i.set_defaults(fn=cmd_inspect)

    v = sub.add_parser(
        "convert", help="a LeRobot v3.0 dataset folder -> a dataset file of this project's layout"
    )
    v.add_argument("path", help="the LeRobot dataset folder (meta/info.json, data/, videos/)")
    v.add_argument("--out", required=True, help="the HDF5 file to write")
    v.add_argument("--format", choices=["lerobot"], default="lerobot", help="the folder's format")
    v.add_argument("--image-key", help="the camera feature (default: the dataset's only one)")
    v.add_argument("--action-key", default="action", help="the action feature (default: action)")
    v.add_argument("--state-key", help="a state feature to keep, as column proprio (optional)")
    v.add_argument(
        "--image-size", type=int, default=64, help="frames resized square to this (0: as stored)"
    )
    v.add_argument("--episodes", type=int, help="the first N episodes only")
    v.set_defaults(fn=cmd_convert)

    d = sub.add_parser(
        "export-dataset", help="a dataset file -> a LeRobot v3.0 folder LeRobot's tools open"
    )
    d.add_argument("data", help="the HDF5 dataset file")
    d.add_argument("--out", required=True, help="the folder to write (replaced if a dataset)")
    d.add_argument("--format", choices=["lerobot"], default="lerobot")
    d.add_argument("--fps", type=int, default=10, help="frames per second to record (default 10)")
    d.add_argument("--task", help="the task string (default: the data's env)")
    d.set_defaults(fn=cmd_export_dataset)

    t = sub.add_parser(
        "train",
        help="train a world model on one dataset",
        add_help=False,
        allow_abbrev=False,
        description="Train a world model. Any config key is a flag, --section.key VALUE "
        "(e.g. --objective.gamma 0.5 --objective.modes forward policy); --help lists them all.",
    )
    t.add_argument("-h", "--help", action="store_true", help="this help and every config key")
    t.add_argument("--data", help="the training dataset (HDF5)")
    t.add_argument("--out", help="the run directory (checkpoints, metrics.csv)")
    t.add_argument("--preset", choices=["cpu", "paper"], help="default: cpu (or the resumed run's)")
    t.add_argument(
        "--model",
        choices=["qantara", "lewm", "gcbc"],
        help="Qantara (default) or a baseline on the same encoder: lewm (LeWM's predictor, "
        "CEM), gcbc (goal-conditioned BC); the preset is sized for each",
    )
    t.add_argument("--config", help="a YAML or JSON file of config keys, applied before the flags")
    t.add_argument("--steps", type=int, help="= --train.steps")
    t.add_argument("--epochs", type=float, help="= --train.epochs (and --train.steps 0)")
    t.add_argument("--seed", type=int, help="= --train.seed")
    t.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoint, under its config"
    )
    t.add_argument(
        "--allow-config-change",
        action="store_true",
        help="with --resume: continue with values that differ from the checkpoint's",
    )
    t.set_defaults(fn=cmd_train, parser=t, takes_config_flags=True)

    x = sub.add_parser(
        "export", help="a checkpoint's shipped form: weights + config.json, no optimiser state"
    )
    x.add_argument("checkpoint", help="a run directory or a step folder")
    x.add_argument("--out", required=True, help="the folder to write (replaced if it exists)")
    x.add_argument(
        "--float16",
        nargs="+",
        default=[],
        metavar="MODULE",
        help="store these modules' weights as float16 (half the bytes; loaded back as fp32), "
        "e.g. predictor decoder (benchmarks/experiments/export_precision.py: what it changes)",
    )
    x.add_argument("--metrics", help="an eval JSON whose success rates the model card lists")
    x.set_defaults(fn=cmd_export)
    c = sub.add_parser("card", help="(re)write an exported checkpoint's model card (README.md)")
    c.add_argument("checkpoint", help="an exported checkpoint folder")
    c.add_argument("--metrics", help="an eval JSON whose success rates the card lists")
    c.add_argument("--note", default="", help="a sentence for the card's metrics section")
    c.set_defaults(fn=cmd_card)

    from .eval import add_commands as add_eval_commands
    from .report import add_commands as add_report_commands

    add_eval_commands(sub)
    add_report_commands(sub)

    argv = sys.argv[1:] if argv is None else argv
    args, rest = p.parse_known_args(argv)
    if rest and not getattr(args, "takes_config_flags", False):
        p.error(f"unrecognized arguments: {' '.join(rest)}")
    args.config_flags = rest  # --section.key VALUE, typed by config.flags
    args.command_line = "qantara " + " ".join(shlex.quote(a) for a in argv)
    try:
        return args.fn(args)
    except QantaraError as e:  # bad input: one line; anything else is a bug, with traceback
        print(f"qantara {args.cmd}: error: {e}", file=sys.stderr)
        return 2
