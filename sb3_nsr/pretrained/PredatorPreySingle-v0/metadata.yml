env_id: PredatorPreySingle-v0
algo: dqn
command: python -m zoo.train --algo dqn --env PredatorPreySingle-v0 --seed 0 --eval-freq
  -1 --expert-dir zoo/experts -v 0
regenerate: python -m zoo.train_experts --tasks PredatorPreySingle-v0
n_timesteps: 250000
seed: 0
trained_against: a randomly moving prey (its source task's prey_policy='random')
hyperparameters:
  batch_size: 64
  exploration_fraction: 0.5
  gamma: 0.95
  learning_rate: 0.001
  learning_starts: 1000
  n_envs: 4
  n_steps: 3
  n_timesteps: 250000
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_update_interval: 250
  train_freq: 1
observation_space: Box(-10000.0, 10000.0, (12,), float32)
action_space: Discrete(5)
train_seconds: 246.1
evaluation:
  episodes: 200
  success_rate: 0.98
  mean_return: -9.83
  std_return: 10.978665674844098
  mean_length: 20.61
  std_length: 10.258065119699719
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.27.0
  numpy: 2.4.6
  mpe2: 1.1.1
  sb3_nsr: 0.1.0
