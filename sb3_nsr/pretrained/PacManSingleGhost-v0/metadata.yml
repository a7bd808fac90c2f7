env_id: PacManSingleGhost-v0
algo: dqn
command: python -m zoo.train --algo dqn --env PacManSingleGhost-v0 --seed 0 --eval-freq
  -1 --expert-dir zoo/experts -v 0
regenerate: python -m zoo.train_experts --tasks PacManSingleGhost-v0
n_timesteps: 150000
seed: 0
trained_against: the shipped DQN Pac-Man (PacManPlayer-v0)
hyperparameters:
  batch_size: 64
  buffer_size: 100000
  env_kwargs:
    random_starts: true
  exploration_fraction: 0.2
  gamma: 0.95
  learning_rate: 0.0005
  learning_starts: 5000
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[256, 256])
  target_update_interval: 1000
  train_freq: 1
observation_space: Box(0, 255, (4, 13, 19), uint8)
action_space: Discrete(5)
train_seconds: 349.1
evaluation:
  episodes: 200
  success_rate: 1.0
  mean_return: -31.225
  std_return: 2.122351290432383
  mean_length: 42.225
  std_length: 2.122351290432383
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.27.0
  numpy: 2.4.6
  mpe2: 1.1.1
  sb3_nsr: 0.1.0
