# Hyperparameters of DVFT-QMIX (dvft_qmix), keyed by env id; `default` serves the ids without their own entry.
# Keys as in rl-baselines3-zoo: n_envs, n_timesteps, policy, policy_kwargs (a "dict(...)" string or a mapping),
# env_wrapper, env_kwargs, and any constructor argument; lin_<x> is a linear schedule from x to 0.
# Numbers in exponent form need a dot for yaml (1.0e-3, not 1e-3).
# The team learner's hyperparameters are those of hyperparams/qmix.yml for the same id. The env runs under
# sb3_nsr.transfer.expert_router (env_wrapper): the router with the experts of the task (sb3_nsr/pretrained).
# DVFT: pretrain_steps (env steps of the expert-driven pre-training, counted in n_timesteps), alpha (weight
# of the distillation term), pretrain_epsilon (random actions of the experts). Placeholders, to be tuned:
# see BENCHMARKS.md.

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
  pretrain_steps: 10000
  alpha: 0.5
  pretrain_epsilon: 0.1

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
  pretrain_steps: 10000
  alpha: 0.5
  pretrain_epsilon: 0.1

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
  pretrain_steps: 10000
  alpha: 0.5
  pretrain_epsilon: 0.1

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
  pretrain_steps: 10000
  alpha: 0.5
  pretrain_epsilon: 0.1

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
  pretrain_steps: 10000
  alpha: 0.5
  pretrain_epsilon: 0.1
