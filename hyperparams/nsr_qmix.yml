# Hyperparameters of NSR-QMIX (nsr_qmix), keyed by env id; `default` serves the ids without their own entry.
# Keys as in rl-baselines3-zoo: n_envs, n_timesteps, policy, policy_kwargs (a "dict(...)" string or a mapping),
# env_wrapper, env_kwargs, and any constructor argument; lin_<x> is a linear schedule from x to 0.
# Numbers in exponent form need a dot for yaml (1.0e-3, not 1e-3).
# The team learner's hyperparameters are those of hyperparams/qmix.yml for the same id; exploration_fraction counts
# the steps after the NSR phase, where the team acts (docs/design.md). The env runs under
# sb3_nsr.transfer.expert_router (env_wrapper): the router with the experts of the task (sb3_nsr/pretrained).
# NSR-VFT: nsr_tau (the paper's similarity threshold tau: a number, lin_<x> or auto; `tau` stays SB3's soft-update coefficient),
# n_step (N of the N-step returns), delta (probability of following the expert in the NSR phase), nsr_steps
# (env steps of the NSR phase, counted in n_timesteps), nsr_patience and nsr_check_freq (an extension: the phase ends once
# its held-out loss stops improving, nsr_steps its cap; null: the paper's fixed phase), nsr_target, routing_rule,
# imitation_coef (a number or lin_<x>; an extension, 1.0 in `default`, the grid ids' and PredatorPrey-v0's, 0.0
# the paper's, on PacMan-v0), nsr_routed_fraction (with nsr_tau auto: tau routes this fraction of the NSR phase's
# states; a number or lin_<x>; PredatorPrey-v0's and PacMan-v0's lin_1.2), nsr_team_fraction (an extension: that
# fraction of the training episodes after the NSR phase run by the team alone; 0 routes all, PredatorPrey-v0's and
# PacMan-v0's 0.5: with 4 envs, two of them, whatever n_envs a user passes), imitation_q_filter (an extension,
# false everywhere: the margin only where the team's own critic values the expert's action best; not measured alone,
# the scale-free candidate that uses it did worse, BENCHMARKS.md "Transfer on a task nobody tuned").
# n_step 1 and the bootstrapped target are measured choices (BENCHMARKS.md), and so are GridWorldMap1-v0's nsr_tau
# and nsr_bootstrap: executed (the default, and the grid ids'; greedy, the paper's, on PredatorPrey-v0 and PacMan-v0);
# PredatorPrey-v0's and PacMan-v0's routed fractions too; the other ids' nsr_tau is the untuned 1.0 (the paper's
# tau sweep on PredatorPrey-v0 is in BENCHMARKS.md).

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
  nsr_tau: 1.0
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  # The phase ends once its held-out loss has not improved for 2 checks, every 1000 steps (measured on
  # both grid maps and a map of a user's: BENCHMARKS.md, "An NSR phase that ends when it has learned enough").
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  nsr_bootstrap: executed
  # DQfD's margin on the routed steps: without it the team alone (router off) solved none of the three grid maps
  # it was measured on (both maps and a map of a user's), since the router keeps its experts' cells from it; with
  # it, it solved all three (BENCHMARKS.md, "Routing that hands control over").
  imitation_coef: 1.0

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
  nsr_tau: 1.0
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  # The phase ends once its held-out loss has not improved for 2 checks, every 1000 steps (measured on
  # both grid maps and a map of a user's: BENCHMARKS.md, "An NSR phase that ends when it has learned enough").
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  # The TD target values the next state by the action the router will execute there. With the paper's greedy
  # target the team learns to step back into a routed cell whose expert sends it back, forever
  # (BENCHMARKS.md, "Transfer on the grid world").
  nsr_bootstrap: executed
  # DQfD's margin on the routed steps: without it the team alone (router off) never solves the map, since the
  # router keeps its experts' cells from it; with it, it solves as the router does (BENCHMARKS.md, "Routing that
  # hands control over", GridWorldMap1-v0).
  imitation_coef: 1.0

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
  nsr_tau: 1.0
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  # The phase ends once its held-out loss has not improved for 2 checks, every 1000 steps (measured on
  # both grid maps and a map of a user's: BENCHMARKS.md, "An NSR phase that ends when it has learned enough").
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  # The TD target values the next state by the action the router will execute there. With the paper's greedy
  # target the team learns to step back into a routed cell whose expert sends it back, forever
  # (BENCHMARKS.md, "Transfer on the grid world").
  nsr_bootstrap: executed
  # DQfD's margin on the routed steps: without it the team alone (router off) solved none of the three grid maps
  # it was measured on (both maps and a map of a user's), since the router keeps its experts' cells from it; with
  # it, it solved all three (BENCHMARKS.md, "Routing that hands control over").
  imitation_coef: 1.0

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
  # tau from the NSR phase's own D, so that a routed fraction of its states, held at all of them for the first
  # sixth of the budget, then decaying to none, is routed; DQfD's margin on the routed steps, the phase that ends
  # early, and after it half the training episodes run by the team alone (nsr_team_fraction: two of the four
  # envs). With these the team alone, router off, ended at -16.5 +- 3.4, level with DVFT-QMIX (-17.5) and above
  # its experts (-18.7; -32.1 for the fixed tau 1.0 under its router), with the jump start and 6x plain QMIX's
  # speed (BENCHMARKS.md,
  # "Routing that hands control over", predator-prey: fraction_held_team_envs_imitation_early, measured at
  # 100,000 steps; -20.0 alone with every env routed).
  nsr_tau: auto
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  # The paper's greedy target: "executed" measured no better here (BENCHMARKS.md, "nsr_bootstrap: executed on predator-prey and Pac-Man").
  nsr_bootstrap: greedy
  imitation_coef: 1.0

# qmix.yml has no PacMan-v0 entry: its default one.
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
  # tau from the NSR phase's own D, held at all of its states for the first sixth of the budget, then decaying
  # to none; the phase that ends early; after it, two of the four training envs run by the team alone
  # (nsr_team_fraction: 0.5 of 4 envs), and no margin on the routed steps, so that the team learns past its experts instead of
  # becoming them. With these the team alone, router off, ended at -8.6 +- 1.4 (plain QMIX -10.3), with the jump start
  # (BENCHMARKS.md, "Routing that hands control over", Pac-Man: fraction_held_team_envs_early, measured at
  # 100,000 steps; with imitation the team stayed at its experts' level, -30).
  nsr_tau: auto
  nsr_routed_fraction: lin_1.2
  nsr_team_fraction: 0.5
  n_step: 1
  delta: 0.8
  nsr_steps: 10000
  nsr_patience: 2
  nsr_check_freq: 1000
  nsr_target: bootstrapped
  routing_rule: joint
  # The paper's greedy target: "executed" measured no better here (BENCHMARKS.md, "nsr_bootstrap: executed on predator-prey and Pac-Man").
  nsr_bootstrap: greedy
  imitation_coef: 0.0
