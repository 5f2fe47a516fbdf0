method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 30000000
eval_every: 250000
eval_episodes: 200
eval_seed: 20000
test_episodes: 500
test_seed: 10000
checkpoint_every: 250000
select_top: 5
select_episodes: 1000
select_seed: 30000
select_average: 0.85
log_every: 20000
world:
  robots: 5
  obstacles: 3
  dynamics: holonomic
  velocity_obstacle:
    sigmoid_sharpness: 1000.0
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
  lr_final: 0.1
  lr_decay_start: 0.5
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3
  reward_signal: chamfer
  shaping_weight: 1.0
  dense_weight: 1.0
  shaping_precision: 3.0
  noise_start: 0.3
  noise_end: 0.15
  exploration_fraction: 0.06666666666666667
  learning_starts: 25600
  train_every: 1
  updates_per_step: 1
  num_envs: 64
  save_replay: false
  torch_threads: 1
  seed: 1
  critic: team
  n_step: 3
parent:
  checkpoint: checkpoints/marl-rvo/N4_K3_holonomic
  method: marl-rvo
  key: N4_K3_holonomic
  steps: 25000000
  wall_time_s: 2514.377
  chain_wall_time_s: 2974.859
  files:
    model.pt: c52f8bbfb3e83a05be8c6161c08c7ee1d420178a3b9f611938a9351ff1ec311a
