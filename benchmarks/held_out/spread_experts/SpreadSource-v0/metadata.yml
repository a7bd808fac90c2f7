env_id: SpreadSource-v0
algo: dqn
command: python -m zoo.train --algo dqn --env SpreadSource-v0 --seed 0 --eval-freq
  -1 --expert-dir benchmarks/held_out/spread_experts -v 0 --gym-packages docs.examples.spread_task
regenerate: python -m zoo.train_experts --tasks SpreadSource-v0 --gym-packages docs.examples.spread_task
n_timesteps: 100000
seed: 0
reads_policies: []
hyperparameters:
  batch_size: 64
  exploration_fraction: 0.3
  gamma: 0.95
  learning_rate: 0.0005
  learning_starts: 1000
  n_envs: 4
  n_timesteps: 100000
  policy: MlpPolicy
  policy_kwargs: dict(net_arch=[64, 64])
  target_update_interval: 1000
  train_freq: 1
observation_space: Box(-inf, inf, (6,), float32)
action_space: Discrete(5)
train_seconds: 159.2
evaluation:
  episodes: 200
  success_rate: 0.0
  mean_return: -3.941877109988012
  std_return: 2.632231512866936
  mean_length: 25.0
  std_length: 0.0
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.27.0
  numpy: 2.4.6
  mpe2: 1.1.1
  sb3_nsr: 0.1.0
