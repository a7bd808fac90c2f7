env_id: PacManPlayer-v0
algo: dqn
command: python -m zoo.train --algo dqn --env PacManPlayer-v0 --seed 0 --eval-freq
  -1 --expert-dir zoo/experts -v 0
regenerate: python -m zoo.train_experts --tasks PacManPlayer-v0
n_timesteps: 200000
seed: 0
trained_against: 2 scripted ghosts (pacman_player.PacManPlayerEnv's chasing ghosts)
hyperparameters:
  batch_size: 64
  buffer_size: 100000
  exploration_final_eps: 0.05
  exploration_fraction: 0.2
  gamma: 0.95
  learning_rate: 0.0005
  learning_starts: 5000
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[256, 256])
  target_update_interval: 1000
  train_freq: 1
observation_space: Box(0, 255, (4, 13, 19), uint8)
action_space: Discrete(5)
train_seconds: 384.7
evaluation:
  episodes: 200
  success_rate: 0.22
  mean_return: 33.6
  std_return: 27.338251590034062
  mean_length: 54.71
  std_length: 34.73349824017155
  mean_pellets: 40.845
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.27.0
  numpy: 2.4.6
  mpe2: 1.1.1
  sb3_nsr: 0.1.0
