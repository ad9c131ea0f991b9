"""The training loop: config, data, model, optimiser, loop. Data-parallel under torchrun.

Every random draw of step s comes from a generator seeded by (seed, s) and is
made for the global batch, so a resumed run repeats the losses of an
uninterrupted one and N ranks compute the same update as one process.
"""

from __future__ import annotations

import csv
import io
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from tqdm import tqdm

from .. import atomic, checkpoint
from ..config import GOAL_OFFSET, Config, config_differences
from ..data.clips import ClipDataset
from ..data.hdf5 import content_sha256
from ..distributed import all_ranks_agree, rank_and_world
from ..errors import ConfigError, ResumeConfigMismatch, TrainingDiverged
from ..model.world_model import WorldModel
from ..provenance import provenance
from .batches import BatchPlan, Prefetcher, batch_indices  # noqa: F401  (batch_indices: tests)
from .objective import compute_losses, training_autocast, training_precision
from .optim import lr_at, make_optimizer

# what a resume may change without --allow-config-change: the run's length
EXTENDABLE = {"train.steps", "train.epochs"}


def _check_resume_config(saved: dict, cfg: Config, out_dir: Path, allow_change: bool) -> Config:
    """The checkpoint's config is the run's config; a differing value is an error naming the key
    (or, with allow_change, the given config wins and is saved from then on)."""
    # the saved config as read today (keys added since it was written take their defaults)
    saved = Config.from_json(saved).to_json()
    diff = config_differences(saved, cfg.to_json())
    if not diff:
        return Config.from_json(saved)
    if allow_change:
        return cfg
    if {k for k, _, _ in diff} <= EXTENDABLE:  # a longer (or shorter) run, nothing else
        run = Config.from_json(saved)
        run.train.steps, run.train.epochs = cfg.train.steps, cfg.train.epochs
        changes = ", ".join(f"{k} {a} -> {b}" for k, a, b in diff)
        print(
            f"--resume: extending {out_dir} ({changes}): the warm-up and cosine schedule "
            "now run over the new length, from the step reached",
            file=sys.stderr,
        )
        return run
    listed = "; ".join(f"{k}: checkpoint {a!r}, now {b!r}" for k, a, b in diff[:8])
    raise ResumeConfigMismatch(
        f"--resume: {out_dir} was trained with another config ({listed}); resume with the "
        f"same values, or pass --allow-config-change to continue with the new ones"
    )


# loss: what is minimised (the decoder's term included; it reaches only the decoder)
METRICS_COLUMNS = ("step", "loss", "loss_z", "loss_a", "sigreg", "decoder", "lr", "seconds")


def _truncate_metrics(path: Path, step: int) -> None:
    """Keep the logged rows up to the resumed step, so a resumed run logs no row twice."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = rows[:1] + [r for r in rows[1:] if r and int(float(r[0])) <= step]
    buf = io.StringIO(newline="")
    csv.writer(buf).writerows(keep)
    atomic.write_text(path, buf.getvalue())


def _last_logged(path: Path) -> dict[str, float]:
    """The loss terms of the metrics file's last row: what a resumed run that had no step
    left to train reports as its last, instead of nothing."""
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    skip = ("step", "lr", "seconds")
    return {k: float(v) for k, v in rows[-1].items() if k not in skip and v not in ("", None)}


def _seconds_before(doc: dict, metrics: Path, step: int) -> float:
    """The training time a resumed run had spent up to its checkpoint: saved in the
    checkpoint's meta, or for checkpoints older than that field, the metrics row at that
    step (0 when neither has it)."""
    saved = doc.get("meta", {}).get("train_seconds")
    if isinstance(saved, (int, float)) and math.isfinite(saved) and saved >= 0:
        return float(saved)
    if metrics.exists():
        with open(metrics, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("step") and r.get("seconds")]
        at = [float(r["seconds"]) for r in rows if int(float(r["step"])) == step]
        if at:
            return at[-1]
    return 0.0


def step_generator(seed: int, step: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed * 1_000_003 + step)


class _EncodeWrapper(torch.nn.Module):
    """DDP wraps one forward: the encoder call, so gradient sync sees every parameter."""

    def __init__(self, model: WorldModel):
        super().__init__()
        self.module = model

    def forward(self, pixels):
        return self.module.encode(pixels)


def train(
    data_path: str | os.PathLike,
    cfg: Config,
    out_dir: str | os.PathLike,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
    device: str | None = None,
    allow_config_change: bool = False,
) -> dict:
    """Train on one dataset file; returns a summary. `stop_after` ends early (tests, demos).

    With `resume`, the run continues from its last checkpoint under that checkpoint's
    config; a `cfg` that differs is refused unless `allow_config_change`.

    Under `torchrun --nproc_per_node N` (WORLD_SIZE > 1) it joins the process
    group (NCCL on GPU, gloo on CPU); each rank takes its slice of the global batch.
    """
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    rank, world = rank_and_world()
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and world > 1:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", rank)))
    tc = cfg.train
    # goal-conditioned BC relabels each clip with the frame 25 steps after its current one
    goal_after = GOAL_OFFSET if cfg.model == "gcbc" else 0
    ds = ClipDataset(data_path, cfg.num_frames, cfg.frameskip, goal_after=goal_after)
    cfg.with_action_dim(ds.action_dim).validate()
    if ds.skipped_episodes and rank == 0:
        print(
            f"note: skipped {ds.skipped_episodes} of {len(ds.ep_len)} episodes shorter than "
            f"one clip ({ds.span} rows)",
            file=sys.stderr,
        )
    if ds.image_shape[0] != cfg.encoder.image_size:
        print(
            f"note: dataset frames are {ds.image_shape[0]} px; the encoder resizes them to "
            f"{cfg.encoder.image_size} px",
            file=sys.stderr,
        )
    if tc.batch_size % world:
        raise ConfigError(f"train.batch_size {tc.batch_size} is not divisible by {world} ranks")
    out_dir = Path(out_dir)
    doc = None
    if resume and (out_dir / "latest").exists():
        doc = checkpoint.read_doc(out_dir)
        cfg = _check_resume_config(doc["config"], cfg, out_dir, allow_config_change)
        tc = cfg.train
    total = tc.steps or max(1, int(math.ceil(tc.epochs * len(ds) / tc.batch_size)))
    torch.manual_seed(tc.seed)
    model = WorldModel(cfg).to(device)
    opt = make_optimizer(model, tc)
    start = 0
    prior_seconds = 0.0  # training time of the steps before `start` (earlier processes)
    if doc is not None:
        checkpoint.load_weights(out_dir, model, map_location=device)
        checkpoint.load_optimizer(out_dir, opt)
        start = int(doc["step"])
        prior_seconds = _seconds_before(doc, out_dir / "metrics.csv", start)
        if rank == 0:
            print(f"resuming from {doc['folder']} at step {start}", file=sys.stderr)
    net = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        net = DDP(_EncodeWrapper(model), find_unused_parameters=False)
    local_b = tc.batch_size // world
    metrics_path = out_dir / "metrics.csv"
    writer = tb = None
    run_provenance = None  # the commit, packages and machine of this (part of the) run
    data_sha256 = None  # the episodes it trains on (data.hdf5.content_sha256)
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
        run_provenance = provenance()
        data_sha256 = content_sha256(data_path)
        saved = (doc or {}).get("meta", {}).get("data_sha256")
        if saved and saved != data_sha256:
            print(
                f"warning: {data_path} is not the data {out_dir} was trained on so far "
                f"(content sha256 {data_sha256[:12]}, the checkpoint's {saved[:12]})",
                file=sys.stderr,
            )
        # the resolved config, as this run (or this resumed part of it) trains under it
        atomic.write_json(
            out_dir / "run_config.json",
            {
                "config": cfg.to_json(),
                "data": str(data_path),
                "data_sha256": data_sha256,
                "start_step": start,
                "provenance": run_provenance,
            },
            indent=1,
        )
        new_file = not metrics_path.exists() or start == 0
        if start == 0 and metrics_path.exists():
            metrics_path.unlink()
        _truncate_metrics(metrics_path, start)
        columns = METRICS_COLUMNS
        if not new_file:  # a resumed run keeps its file's columns (older runs had fewer)
            with open(metrics_path, newline="") as f:
                columns = tuple(next(csv.reader(f), METRICS_COLUMNS))
        fcsv = open(metrics_path, "a", newline="")
        writer = csv.writer(fcsv)
        if new_file:
            writer.writerow(columns)
        try:
            from torch.utils.tensorboard import SummaryWriter

            tb = SummaryWriter(str(out_dir / "tb"))
        except ImportError:  # tensorboard is optional at run time
            tb = None
    autocast = training_autocast(tc.precision, device)
    precision = training_precision(tc.precision, device)  # what the forward runs in
    end = total if stop_after is None else min(total, start + stop_after)
    bar = tqdm(
        range(start, end),
        initial=start,
        total=total,
        desc="train",
        disable=not progress or rank != 0,
        dynamic_ncols=True,
    )
    t0 = time.perf_counter()
    last = {}
    model.train()
    plan = BatchPlan(len(ds), tc.batch_size, tc.seed)

    def read(step: int) -> dict[str, torch.Tensor]:
        mine = slice(rank * local_b, (rank + 1) * local_b)
        offsets = None
        if goal_after:  # hindsight goal distances of the global batch, fixed by (seed, step)
            rng = np.random.default_rng([tc.seed, step, 1])
            offsets = ds.goal_offsets(tc.batch_size, rng)[mine]
        index = plan.indices(step)[mine]
        return ds.batch(index) if offsets is None else ds.batch(index, offsets)

    # the next batches are read in a background thread while this step computes
    loader = Prefetcher(read, start, end, pin=str(device).startswith("cuda"))
    try:
        for step in bar:
            lr = lr_at(step, total, tc.lr, tc.warmup_frac)
            for group in opt.param_groups:
                group["lr"] = lr
            batch = {k: v.to(device, non_blocking=True) for k, v in loader.get(step).items()}
            g = step_generator(tc.seed, step)
            torch.manual_seed(tc.seed * 7919 + step * 31 + rank)  # dropout
            with autocast:
                terms = compute_losses(net, batch, cfg, g, tc.batch_size, rank * local_b, world)
            loss = terms["loss"]
            # every rank stops on the same step, before any non-finite update is applied or saved
            finite = bool(torch.isfinite(loss.detach()))
            if not all_ranks_agree(finite, world):
                value = loss.item() if not finite else "non-finite on another rank"
                values = {k: float(v.detach()) for k, v in terms.items()}
                msg = (
                    f"loss became {value} at step {step} (terms on rank {rank}: {values}); "
                    f"the last good checkpoint is kept in {out_dir}"
                )
                raise TrainingDiverged(msg)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            # after DDP's all-reduce the gradients, hence their norm, are the same on every rank
            grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
            if not torch.isfinite(grad_norm):
                raise TrainingDiverged(
                    f"gradient norm became {grad_norm.item()} at step {step} with a finite loss "
                    f"({loss.item():.4g}); no update was applied, the last good checkpoint is kept "
                    f"in {out_dir}"
                )
            opt.step()
            done = step + 1
            last = {k: float(v.detach()) for k, v in terms.items()}
            if rank == 0 and (done % tc.log_every == 0 or done == end):
                el = prior_seconds + time.perf_counter() - t0
                row = {**last, "step": done, "lr": lr, "seconds": round(el, 2)}
                writer.writerow([row.get(c, "") for c in columns])
                fcsv.flush()
                if tb is not None:
                    for k, v in last.items():
                        tb.add_scalar(f"train/{k}", v, done)
                    tb.add_scalar("train/lr", lr, done)
                shown = {"loss": "loss", "z": "loss_z", "a": "loss_a", "sig": "sigreg"}
                bar.set_postfix({k: f"{last[t]:.3f}" for k, t in shown.items() if t in last})
            if rank == 0 and (done % tc.ckpt_every == 0 or done == end):
                checkpoint.save(
                    out_dir,
                    model,
                    cfg,
                    ds.normaliser,
                    done,
                    opt,
                    keep_every=tc.keep_every,
                    meta={
                        "data": str(data_path),
                        "data_sha256": data_sha256,
                        "total_steps": total,
                        "dataset_attrs": {k: str(v) for k, v in ds.attrs.items()},
                        "skipped_episodes": ds.skipped_episodes,
                        "train_seconds": prior_seconds + time.perf_counter() - t0,
                        "train_precision": precision,
                        # kept by `qantara export`: a shipped checkpoint names its training
                        "provenance": run_provenance,
                    },
                )
    finally:
        loader.close()
    bar.close()
    if rank == 0:
        fcsv.close()
        if tb is not None:
            tb.close()
    elapsed = time.perf_counter() - t0
    if not last and rank == 0:  # nothing left to train: the run's last logged terms
        last = _last_logged(metrics_path)
    return {
        "steps": end,
        "total_steps": total,
        # the run's training time over all its processes (a resumed run counts the time of
        # the steps it resumed from, not the steps a kill lost), and this process's alone
        "seconds": prior_seconds + elapsed,
        "seconds_this_process": elapsed,
        "start_step": start,
        # the time this process waited for data: the data share of a step
        "data_wait_seconds": loader.wait_seconds,
        "last": last,
        "out": str(out_dir),
        "data_sha256": data_sha256,
        "precision": precision,
        # commit, dirty flags, packages, CPU model: what made this (part of the) run
        "provenance": run_provenance,
    }
