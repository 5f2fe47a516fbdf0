algorithm: maddpg
train_safety: none
eval_safety: none
timesteps: 20000000
eval_every: 250000
eval_episodes: 200
eval_seed: 20000
test_episodes: 500
test_seed: 10000
checkpoint_every: 250000
log_every: 20000
world:
  robots: 4
  obstacles: 3
  dynamics: holonomic
  velocity_obstacle:
    sigmoid_sharpness: 6.0
  reward:
    sparse: true
algo:
  gamma: 0.95
  buffer_size: 1000000
  batch_size: 256
  network: mlp
  frame: world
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
  noise_start: 0.3
  noise_end: 0.15
  exploration_fraction: 0.1
  learning_starts: 25600
  train_every: 1
  updates_per_step: 1
  num_envs: 64
  save_replay: false
  torch_threads: 1
  seed: 0
  critic: team
  n_step: 3
method: marl
parent:
  checkpoint: checkpoints/marl/N3_K3_holonomic
  method: marl
  key: N3_K3_holonomic
  steps: 4750016
  wall_time_s: 1598.199
  chain_wall_time_s: 1598.199
  files:
    model.pt: 35acb7b8708d50ce343f48d9d2c2fc64d09aade800ac5dc1d8c0f3661d2ab1f3
    training.pt: 4345653676014bd9d5eb9174eab7257c04e3c1a099d86206ae794b6d6ee8e696
