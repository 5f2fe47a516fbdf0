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
  obstacles: 3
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
  checkpoint: checkpoints/marl-rvo/N3_K2_unicycle
  method: marl-rvo
  key: N3_K2_unicycle
  steps: 23000000
  wall_time_s: 2570.928
  chain_wall_time_s: 2570.928
  files:
    model.pt: b2cea51126a4449766ef68ab210073dbb6ae040fc4bb734c96ac96b4255485e5
    training.pt: 83047a510f6466e0a16a49e52997f006c9d6a13636252251783dadebbf1098df
