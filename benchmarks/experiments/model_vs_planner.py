"""Model error or planner error? CEM's plan against the dataset's own actions, same starts.

    python benchmarks/experiments/model_vs_planner.py --checkpoint checkpoints/pusht-cpu-s11 \
        --data data/pusht-eval.h5 --episodes 50 \
        --out results/experiments/model-vs-planner-pusht.json

For each evaluation start (the goal is the frame 25 steps later in the same episode),
two 25-step action sequences are scored by the model and run in the environment:
  - the recorded one: the 25 actions the dataset took from the start to the goal;
  - CEM's first plan (horizon 5 tokens x frameskip 5 = the same 25 steps), open loop.
The model's cost is CEM's own: ||z_H - z_goal||^2 of the rollout, here averaged over 8
rollout-noise draws shared by both sequences. Then per start:
  - plan solved: CEM's plan reaches the goal open loop;
  - planner error: the plan fails, yet the model scores the recorded actions better (a
    better sequence existed under the model's own cost and CEM did not find it);
  - model error: the plan fails and the model scores it at least as well as the recorded
    actions (the model prefers a failing plan to one that reaches the goal);
  - and whether the recorded actions themselves reach the goal on replay.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: _timing
from _timing import write_result  # noqa: E402

from qantara import checkpoint, envs  # noqa: E402
from qantara.config import GOAL_OFFSET  # noqa: E402
from qantara.data.hdf5 import open_dataset  # noqa: E402
from qantara.eval.protocol import load_eval_data  # noqa: E402
from qantara.infer.policy import Policy  # noqa: E402
from qantara.infer.rollout import rollout  # noqa: E402


def replay(env_name: str, image_size: int, start, goal, actions: np.ndarray) -> bool:
    env = envs.make(env_name, image_size=image_size)
    env.reset(seed=0)
    env.set_state(start)
    env.set_goal_state(goal)
    if env.is_success():
        return True
    for a in actions:
        env.step(a)
        if env.is_success():
            return True
    return False


@torch.no_grad()
def model_cost(policy: Policy, z0, z_goal, tokens, draws: int, seed: int) -> torch.Tensor:
    """CEM's cost of action tokens (E, H, A) from z0 (E, D), mean over `draws` noises."""
    p = policy.paradigm
    pred, plan = p.predictor, p.plan
    E, H, _ = tokens.shape
    D, K = z0.shape[-1], plan.state_steps
    g = torch.Generator().manual_seed(seed)
    total = torch.zeros(E)
    for _ in range(draws):
        xi = torch.randn(H, max(K - 1, 0), E, D, generator=g).to(z0)
        src = None if p.bridge else torch.randn(H, E, D, generator=g).to(z0)
        z_h = rollout(
            pred,
            z0[:, None],
            z0.new_zeros(E, 0, tokens.shape[-1]),
            tokens.to(z0),
            K,
            p.gamma,
            plan.history,
            xi=xi,
            cached=False,
            bridge=p.bridge,
            source=src,
        )
        total += (z_h.float() - z_goal.float()).pow(2).sum(-1)
    return total / draws


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data", required=True, help="the evaluation dataset")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="starts seed (as eval's --seed)")
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    model, cfg, norm, _ = checkpoint.load(args.checkpoint)
    data = load_eval_data(args.data, starts_seed=args.seed, episodes=args.episodes)
    env_name, S = data["env"], data["image_size"]
    probe = envs.make(env_name, image_size=S)
    policy = Policy(model, cfg, norm, "cem", probe.action_space.low, probe.action_space.high)
    rows = data["starts"].rows
    with open_dataset(args.data) as f:
        uniq, inv = np.unique(rows, return_inverse=True)
        start_px = f["pixels"][uniq][inv]
        action = f["action"][()]
    steps = cfg.plan.horizon * cfg.frameskip
    if steps != GOAL_OFFSET:
        raise SystemExit(f"a plan covers {steps} env steps, the goal is {GOAL_OFFSET} ahead")
    recorded_raw = np.stack([action[r : r + steps] for r in rows]).astype(np.float32)
    recorded = policy.to_tokens(np.nan_to_num(recorded_raw))
    z0 = policy.encode(start_px)
    z_goal = policy.encode(data["goal_pixels"])
    policy.reset(len(rows), seed=args.seed)
    with torch.no_grad():
        no_actions = z0.new_zeros(len(rows), 0, cfg.predictor.action_dim)
        plan = policy.paradigm.tokens(z0[:, None], no_actions, z_goal, policy.g)
    plan_raw = policy.to_raw(plan.float())
    cost_rec = model_cost(policy, z0, z_goal, recorded, args.draws, args.seed)
    cost_plan = model_cost(policy, z0, z_goal, plan, args.draws, args.seed)
    per = []
    for i in range(len(rows)):
        start, goal = data["start_state"][i], data["goal_state"][i]
        per.append(
            {
                "start_row": int(rows[i]),
                "cost_recorded": float(cost_rec[i]),
                "cost_plan": float(cost_plan[i]),
                "recorded_reaches_goal": replay(env_name, S, start, goal, recorded_raw[i]),
                "plan_reaches_goal": replay(env_name, S, start, goal, plan_raw[i]),
            }
        )
    n = len(per)
    failed = [r for r in per if not r["plan_reaches_goal"]]
    planner = [r for r in failed if r["cost_recorded"] < r["cost_plan"]]
    summary = {
        "episodes": n,
        "plan_solved": (n - len(failed)) / n,
        "planner_error": len(planner) / n,
        "model_error": (len(failed) - len(planner)) / n,
        "recorded_reaches_goal": float(np.mean([r["recorded_reaches_goal"] for r in per])),
        "model_prefers_recorded": float(
            np.mean([r["cost_recorded"] < r["cost_plan"] for r in per])
        ),
        "median_cost_recorded": float(np.median([r["cost_recorded"] for r in per])),
        "median_cost_plan": float(np.median([r["cost_plan"] for r in per])),
    }
    print(summary)
    write_result(
        args.out,
        {
            "command": "python benchmarks/experiments/model_vs_planner.py "
            + shlex.join(sys.argv[1:]),
            "checkpoint": args.checkpoint,
            "data": args.data,
            "plan": {k: getattr(cfg.plan, k) for k in ("candidates", "iterations", "horizon")},
            "summary": summary,
            "per_episode": per,
        },
    )


if __name__ == "__main__":
    main()
