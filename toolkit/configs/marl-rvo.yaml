# MARL+RVO (paper Algorithm 1), the paper's principles: one team reward, identical for every robot, no goal
# assignment anywhere in training (Sec. IV-A, IV). MADDPG trained with the shifted-sigmoid velocity-obstacle
# projection in the world (safety "sigmoid"), evaluated with the min projection (safety "min").
# Override any key: --set algo.hidden=128, --set world.reward.heading_weight=0.5, ... Tuning record: docs/TUNING.md.
method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 20000000         # environment transitions (B per batched world step); runs are cut by --time-limit
eval_every: 250000          # periodic validation (checkpoint selection), env transitions
eval_episodes: 200
eval_seed: 20000            # validation stream: episode i uses seed 20000 + i
test_episodes: 500          # final held-out test of the latest and best checkpoints
test_seed: 10000            # test stream (the EVAL_SEED of toolkit/evaluation.py)
checkpoint_every: 250000
log_every: 20000
world:                      # WorldConfig fields on top of the defaults (robots/obstacles/dynamics from the CLI)
  robots: 3
  obstacles: 3
  dynamics: holonomic
  velocity_obstacle:
    sigmoid_sharpness: 1000.0  # c of the training projection (paper: open); 6 brakes robots against obstacles
  reward:
    sparse: true            # + the paper's alpha on success, - beta per collision step (Eq. maxreward)
algo:                       # MADDPGConfig (toolkit/maddpg.py)
  gamma: 0.95               # paper
  buffer_size: 1000000      # paper 1e5; 1e6 learned clearly better
  batch_size: 256           # paper 1024; 256 gives ~3x more updates per second
  network: mlp              # the paper's 2-layer MLPs (the shipped N=3 checkpoint); "set": the size-agnostic shared
  hidden: 64                # actor + invariant team critic of toolkit/networks.py (runs at any N, K; --init-from
  share_parameters: true    # curricula; used there with hidden 32), which learned slower here (docs/TUNING.md)
  heads: 4                  # attention heads of the "set" actor
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3            # weight of mean(pre_tanh^2): stops bang-bang dithering at the goals
  reward_signal: nearest    # assignment-free: sum over goals of the best robot's coverage metric
  shaping_weight: 1.0       # potential-based shaping on that sum (policy-invariant)
  dense_weight: 1.0         # the same sum as a dense team reward (every goal counts, not only the worst)
  shaping_precision: 1.0    # + a 1 - exp(-c / epsilon) well per goal: the last centimetres weigh more
  noise_start: 0.3
  noise_end: 0.15           # exploration floor: robots keep exploring the last centimetres
  exploration_fraction: 0.1
  learning_starts: 25600
  train_every: 1
  updates_per_step: 1
  num_envs: 64
  save_replay: false
  torch_threads: 1
