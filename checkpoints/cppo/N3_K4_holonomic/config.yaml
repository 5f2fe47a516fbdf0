method: cppo
algorithm: ppo
train_safety: sigmoid
eval_safety: min
timesteps: 3000000
eval_every: 200000
eval_episodes: 200
eval_seed: 20000
test_episodes: 500
test_seed: 10000
checkpoint_every: 200000
log_every: 20000
world:
  robots: 3
  obstacles: 4
  dynamics: holonomic
  velocity_obstacle:
    sigmoid_sharpness: 1000.0
  reward:
    sparse: true
algo:
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: null
  normalize_advantage: true
  net_arch:
  - 256
  - 256
  activation: tanh
  log_std_init: -0.5
  ortho_init: true
  num_envs: 32
  torch_threads: 1
  reward_signal: nearest
  shaping_weight: 1.0
  dense_weight: 1.0
  shaping_precision: 1.0
  seed: 0
