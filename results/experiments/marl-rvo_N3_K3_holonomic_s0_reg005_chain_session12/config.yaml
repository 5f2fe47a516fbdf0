method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 20000000
eval_every: 250000
eval_episodes: 200
eval_seed: 20000
test_episodes: 500
test_seed: 10000
checkpoint_every: 250000
log_every: 20000
world:
  robots: 3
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
  actor_reg: 0.05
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
parent:
  checkpoint: checkpoints/marl-rvo/N3_K3_holonomic
  method: marl-rvo
  key: N3_K3_holonomic
  steps: 5000000
  wall_time_s: 1203.758
  chain_wall_time_s: 2623.738
  files:
    model.pt: eaa090b7e98ae9bdc253f92e9f15e9cd13c8e10c882746938149d9ec43fb74cb
    training.pt: 0043ab2c9dfd940de74eb7786441f95e8128ae3cac968be4dd3268964eb5ecba
