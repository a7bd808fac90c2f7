env_id: SmallRoomRobot2-v0
algo: dqn
command: python -m zoo.train --algo dqn --env SmallRoomRobot2-v0 --seed 0 --eval-freq
  -1 --expert-dir my_experts -v 0 --layout small_room.txt
regenerate: python -m zoo.train_experts --tasks SmallRoomRobot2-v0 --layout small_room.txt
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
observation_space: Box(0, 255, (3, 6, 10), uint8)
action_space: Discrete(5)
train_seconds: 337.6
evaluation:
  episodes: 200
  success_rate: 1.0
  mean_return: 10.0
  std_return: 0.0
  mean_length: 10.0
  std_length: 0.0
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  pettingzoo: 1.28.0
  numpy: 2.4.6
  mpe2: 1.2.0
  sb3_nsr: 0.1.0
