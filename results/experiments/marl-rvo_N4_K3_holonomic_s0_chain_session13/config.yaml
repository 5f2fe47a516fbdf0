method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 40000000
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
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3
  reward_signal: nearest
  shaping_weight: 1.0
  dense_weight: 1.0
  shaping_precision: 3.0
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
parent:
  checkpoint: runs/s13chainN4_st0_N3K3/best
  method: marl-rvo
  key: N3_K3_holonomic
  steps: 4250048
  wall_time_s: 418.388
  chain_wall_time_s: 418.388
  files:
    model.pt: d3e3484752f542317cacae8f40bc98f6805c4cdd48042a71777ac8bf5056f4e5
    training.pt: 58c77ed39b5be31398cd69602866dd9d8208c9dde81c45129a83fa5737b64299
