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
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3
  reward_signal: nearest
  shaping_weight: 1.0
  dense_weight: 1.0
  shaping_precision: 3.0
  noise_start: 0.3
  noise_end: 0.15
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
  checkpoint: checkpoints/marl-rvo/N4_K3_holonomic
  method: marl-rvo
  key: N4_K3_holonomic
  steps: 24250048
  wall_time_s: 3055.821
  chain_wall_time_s: 3474.209
  files:
    model.pt: 0102cb4d0a82737ec1bd28a422306fdb82e1a64f8379cb5b0b9fdd807994ecfa
    training.pt: 7717210896a1656b5d7373757b7a613da1b6a747acf1c997759dff0800b789e6
