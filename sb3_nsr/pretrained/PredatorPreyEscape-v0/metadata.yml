env_id: PredatorPreyEscape-v0
algo: dqn
command: python -m zoo.train --algo dqn --env PredatorPreyEscape-v0 --seed 0 --eval-freq
  -1 --expert-dir zoo/experts -v 0
regenerate: python -m zoo.train_experts --tasks PredatorPreyEscape-v0
n_timesteps: 400000
seed: 0
trained_against: 3 scripted chasers (prey_escape.scripted_chaser_action)
hyperparameters:
  batch_size: 64
  exploration_final_eps: 0.05
  exploration_fraction: 0.3
  gamma: 0.95
  learning_rate: 0.0005
  learning_starts: 1000
  n_envs: 4
  n_timesteps: 400000
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_update_interval: 1000
  train_freq: 1
observation_space: Box(-10000.0, 10000.0, (14,), float32)
action_space: Discrete(5)
train_seconds: 207.2
evaluation:
  episodes: 200
  success_rate: 0.435
  mean_return: -6.5849653688235685
  std_return: 5.708903445556259
  mean_length: 34.61
  std_length: 15.923187494970973
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.27.0
  numpy: 2.4.6
  mpe2: 1.1.1
  sb3_nsr: 0.1.0
