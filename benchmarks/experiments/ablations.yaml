# The paper's ablations at cpu scale (Table 3, the mode-set + sampler sweep).
# recipes: name -> config flags applied to the cpu preset (as `qantara train` takes them).
# Every recipe holds compute per step at 5 replicas of the batch (objective.replicas 5:
# replica r trains modes[r % len(modes)]): a 2-mode set trains its first mode on 3
# replicas and its second on 2, a 4-mode set its first mode (forward) twice. That is our
# reading of the paper's "matched compute"; the release's exact split is not known here.
# The appendix rows (residual, gamma, dropout) keep the reference's five modes, one replica each.
# The reference row is the suite's own cells.
# cells: recipe x environments x train seeds; each is trained, exported and evaluated by
# benchmarks/suite/suite_run.sh (VARIANT = the recipe's name) and skipped once its result exists.
steps: 5000
episodes: 50
eval_seeds: 2
results: results/experiments/ablations
recipes:
  uniform5: [--objective.modes, uniform, --objective.replicas, "5"]
  drop-policy: [--objective.modes, forward, inverse, video, joint, --objective.replicas, "5"]
  drop-inverse: [--objective.modes, forward, policy, video, joint, --objective.replicas, "5"]
  drop-video: [--objective.modes, forward, policy, inverse, joint, --objective.replicas, "5"]
  drop-joint: [--objective.modes, forward, policy, inverse, video, --objective.replicas, "5"]
  fwd-policy: [--objective.modes, forward, policy, --objective.replicas, "5"]
  video-inverse: [--objective.modes, video, inverse, --objective.replicas, "5"]
  forward-only: [--objective.modes, forward, --objective.replicas, "5"]
  # the paper's appendix rows: the head emits the next latent directly (default Linear init);
  # the bridge's noise scale off-canonical; the upstream LeWM recipe's predictor dropout
  residual-off: [--predictor.residual_head, "False"]
  gamma0: [--objective.gamma, "0"]
  gamma2: [--objective.gamma, "2"]
  dropout0.1: [--predictor.dropout, "0.1"]
cells:
  - recipes: [uniform5, drop-policy, drop-inverse, drop-video, drop-joint, fwd-policy, video-inverse, forward-only]
    envs: [pusht]
    seeds: [11, 22, 33]
  - recipes: [uniform5, drop-policy]
    envs: [cube, reacher]
    seeds: [11, 22, 33]
  - recipes: [residual-off, gamma0, gamma2, dropout0.1]
    envs: [pusht]
    seeds: [11, 22, 33]
# Inference only, on the suite's own checkpoints (checkpoints/ENV-cpu-sSEED, checked by sha256
# against the suite cell): one plan flag at each value, paradigm by paradigm. The value the
# checkpoint already plans with is not run again: its row is the suite cell's, over the same
# first eval seeds.
inference:
  cem-K:
    flag: plan.state_steps
    values: [1, 2, 4, 8]
    paradigm: cem
    envs: [pusht, tworoom, cube, reacher]
    seeds: [11, 22, 33]
  bc-K:
    flag: plan.action_steps
    values: [1, 2, 4, 8]
    paradigm: bc
    envs: [pusht, tworoom, cube, reacher]
    seeds: [11, 22, 33]
  video_inverse-K:
    flag: plan.action_steps
    values: [1, 2, 4, 8]
    paradigm: video_inverse
    envs: [pusht, tworoom, cube, reacher]
    seeds: [11, 22, 33]
