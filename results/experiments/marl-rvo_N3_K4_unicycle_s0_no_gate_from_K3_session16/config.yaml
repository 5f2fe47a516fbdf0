method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 100000000
eval_every: 250000
eval_episodes: 200
eval_seed: 20000
test_episodes: 500
test_seed: 10000
checkpoint_every: 250000
log_every: 20000
world:
  robots: 3
  obstacles: 4
  dynamics: unicycle
  velocity_obstacle:
    sigmoid_sharpness: 1000.0
  reward:
    sparse: true
algo:
  gamma: 0.95
  buffer_size: 1000000
  batch_size: 256
  network: mlp
  frame: body
  hidden: 64
  share_parameters: true
  heads: 4
  actor_lr: 0.001
  critic_lr: 0.001
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3
  reward_signal: nearest
  shaping_weight: 1.0
  dense_weight: 1.0
  shaping_precision: 1.0
  noise_start: 0.1
  noise_end: 0.05
  exploration_fraction: 0.02
  learning_starts: 25600
  train_every: 1
  updates_per_step: 1
  num_envs: 64
  save_replay: false
  torch_threads: 1
  seed: 0
  critic: team
  n_step: 3
parent:
  checkpoint: runs/s16_uniK3_from_K2/best
  method: marl-rvo
  key: N3_K3_unicycle
  steps: 2000000
  wall_time_s: 605.616
  chain_wall_time_s: 3176.544
  files:
    model.pt: 6ad8d0a8c521e63b165709c2d53f5920ece8739632dcf7aaf36289e8ff5bba1c
    training.pt: 51d1682e11feac6e593f8b42d648661311be6140e4e97efc1243f38dc1026daf
