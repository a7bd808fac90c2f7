# Hyperparameters of SB3's DQN on the single-agent source ids (the experts), keyed by env id;
# `default` serves the ids without their own entry. Keys as in rl-baselines3-zoo (see vdn.yml).
default:
  n_envs: 4
  n_timesteps: 100000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"

GridWorldMap1Robot1-v0:
  n_envs: 4
  n_timesteps: 50000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.9
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    random_starts: true

GridWorldMap1Robot2-v0:
  n_envs: 4
  n_timesteps: 50000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.9
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    random_starts: true

GridWorldMap2Robot1-v0:
  n_envs: 4
  n_timesteps: 50000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.9
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    random_starts: true

GridWorldMap2Robot2-v0:
  n_envs: 4
  n_timesteps: 50000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.9
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 500
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    random_starts: true
