# Hyperparameters of NSR-VDN (nsr_vdn), keyed by env id; `default` serves the ids without their own entry.
# Keys as in rl-baselines3-zoo: n_envs, n_timesteps, policy, policy_kwargs (a "dict(...)" string or a mapping),
# env_wrapper, env_kwargs, and any constructor argument; lin_<x> is a linear schedule from x to 0.
# Numbers in exponent form need a dot for yaml (1.0e-3, not 1e-3).
# The team learner's hyperparameters are those of hyperparams/vdn.yml for the same id; exploration_fraction counts
# the steps after the NSR phase, where the team acts (docs/design.md). The env runs under
# sb3_nsr.transfer.expert_router (env_wrapper): the router with the experts of the task (sb3_nsr/pretrained).
#
# NSR-VFT's keys are one recipe on every id, the classes' defaults, with no tau in reward units
# (docs/design.md, "One default handover"; BENCHMARKS.md, "Transfer on a task nobody tuned"):
# - nsr_tau: auto (tau from the NSR phase's own D; `tau` stays SB3's soft-update coefficient), with
#   nsr_outlier_fence: 3.0 (the phase's states whose D lies 3 robust standard deviations above its median, where
#   the experts interfere most, the grid maps' doorway, are never routed) and nsr_routed_fraction: lin_1.2 (every
#   state under the fence routed for the first sixth of the budget, then fewer, down to none);
# - nsr_team_fraction: 0.5 (half the training episodes after the NSR phase run by the team alone, with any n_envs);
# - imitation_coef: 1.0 (DQfD's margin on the routed steps) with expert_margin: auto (each expert's own lead at the
#   state, its top q-value minus its second, instead of DQfD's 0.8 reward units), but imitation_coef 0.0 on
#   PacMan-v0, measured better there: with the margin the team alone stays at its experts' level; and no fence
#   on PacMan-v0, measured better there too (nsr_outlier_fence: null, below);
# - the NSR phase that ends once its held-out loss stops improving (nsr_patience: 2, nsr_check_freq: 1000,
#   nsr_steps: 10000 its cap; null: the paper's fixed phase), n_step: 1, delta: 0.8, the bootstrapped NSR target,
#   the joint routing rule and nsr_bootstrap: executed (measured choices, BENCHMARKS.md).
# The paper's NSR-VFT is nsr_tau: 1.0, nsr_routed_fraction: null, nsr_outlier_fence: null, nsr_team_fraction: 0.0,
# imitation_coef: 0.0, nsr_patience: null, nsr_bootstrap: greedy (zoo.benchmark.PAPER_NSR_VFT).

default:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper: sb3_nsr.transfer.expert_router
  nsr_tau: auto
  nsr_outlier_fence: 3.0
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  imitation_coef: 1.0
  expert_margin: auto

GridWorldMap1-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 0.9
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64], share_parameters=False)"
  env_wrapper: sb3_nsr.transfer.expert_router
  nsr_tau: auto
  nsr_outlier_fence: 3.0
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  imitation_coef: 1.0
  expert_margin: auto

GridWorldMap2-v0:
  n_envs: 4
  n_timesteps: 400000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 0.9
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64], share_parameters=False)"
  env_wrapper: sb3_nsr.transfer.expert_router
  nsr_tau: auto
  nsr_outlier_fence: 3.0
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  imitation_coef: 1.0
  expert_margin: auto

# Captures are rare under random actions: frequent target updates and a long exploration phase let the few
# early captures reach the chase (BENCHMARKS.md, "VDN and QMIX learn").
PredatorPrey-v0:
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 0.9
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 250
  exploration_fraction: 0.5
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper: sb3_nsr.transfer.expert_router
  nsr_tau: auto
  nsr_outlier_fence: 3.0
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  imitation_coef: 1.0
  expert_margin: auto

# vdn.yml has no PacMan-v0 entry: its default one.
PacMan-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper: sb3_nsr.transfer.expert_router
  nsr_tau: auto
  # No fence on Pac-Man, measured better there (BENCHMARKS.md, "One default: the outlier fence"): with it NSR-QMIX lost
  # the jump start on one seed of 4 (-75 at 15%) and its team alone collapsed on another (-83.5); without it
  # (fraction_held_team_envs_early) both goals were met, 5 seeds.
  nsr_outlier_fence: null
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  imitation_coef: 0.0
  expert_margin: auto
