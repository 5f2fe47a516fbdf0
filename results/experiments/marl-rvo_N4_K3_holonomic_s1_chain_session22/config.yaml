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
  lr_final: 0.1
  lr_decay_start: 0.5
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3
  reward_signal: nearest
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
select_top: 5
select_episodes: 1000
select_seed: 30000
parent:
  checkpoint: runs/s22_chainN4_s1/stage0_N3_K3/best
  method: marl-rvo
  key: N3_K3_holonomic
  steps: 5000000
  wall_time_s: 460.482
  chain_wall_time_s: 460.482
  files:
    model.pt: 6c51abfd99302d286b073bc3f60179d4f4db203e18d4d2137a972255e593d172
    training.pt: d42596f25f33ab9cd2a2fa7819048958525b7caf99a188439863fdcb03ba40ae
