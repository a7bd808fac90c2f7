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

# The prey's own task (3 scripted chasers): the shipped DQN prey of PredatorPrey-v0 and PredatorPreySingle-v0.
# gamma 0.99 did worse than 0.95 at 150k steps; 400k steps (not 150k) for a prey that survives half the time.
PredatorPreyEscape-v0:
  n_envs: 4
  n_timesteps: 400000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.3
  exploration_final_eps: 0.05
  policy_kwargs: "dict(net_arch=[64, 64])"

# Pac-Man's own task (2 scripted ghosts, ghost_epsilon 0.5): the shipped DQN Pac-Man of PacMan-v0 and
# PacManSingleGhost-v0. gamma 0.99 did much worse than 0.95 at 200k steps; CnnPolicy (SmallCNN) ran about 4x
# slower on this CPU than an MLP on the flattened image.
PacManPlayer-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"

# One adversary and a randomly moving prey (see sb3_nsr.envs.SOURCE_IDS). Captures are the only informative
# reward and a random adversary makes almost none: 3-step returns, frequent target updates and a long
# exploration phase; with the default entry nothing was learned in 100k steps.
PredatorPreySingle-v0:
  n_envs: 4
  n_timesteps: 250000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 0.95
  n_steps: 3
  learning_starts: 1000
  batch_size: 64
  train_freq: 1
  target_update_interval: 250
  exploration_fraction: 0.5
  policy_kwargs: "dict(net_arch=[64, 64])"

# One ghost against the shipped DQN Pac-Man, on the flattened image like Pac-Man's own entry. Random starts:
# from the layout's first G only, the expert learned a route, and never caught Pac-Man from ghost_1's start.
PacManSingleGhost-v0:
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  learning_rate: 5.0e-4
  gamma: 0.95
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  train_freq: 1
  target_update_interval: 1000
  exploration_fraction: 0.2
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_kwargs:
    random_starts: true
