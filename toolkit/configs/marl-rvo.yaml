# MARL+RVO (paper Algorithm 1), the paper's principles: one team reward, identical for every robot, no goal
# assignment anywhere in training (Sec. IV-A, IV). MADDPG trained with the shifted-sigmoid velocity-obstacle
# projection in the world (safety "sigmoid"), evaluated with the min projection (safety "min").
# Override any key: --set algo.hidden=128, --set world.reward.heading_weight=0.5, ... Tuning record: docs/TUNING.md.
method: marl-rvo            # its row of the table of methods (toolkit/methods.py)
algorithm: maddpg           # the learner (toolkit/algorithms.py)
train_safety: sigmoid       # world safety in training: the smooth shifted-sigmoid projection
eval_safety: min            # world safety in evaluation: the min projection (+ braking fallback)
timesteps: 100000000        # environment transitions (B per batched world step); a cap above any 60-min run: runs end by --time-limit
eval_every: 250000          # periodic validation (checkpoint selection), env transitions
eval_episodes: 200          # episodes per validation
eval_seed: 20000            # validation stream: episode i uses seed 20000 + i
test_episodes: 500          # final held-out test of the latest and best checkpoints
test_seed: 10000            # test stream (the EVAL_SEED of toolkit/evaluation.py)
checkpoint_every: 250000    # latest/ checkpoint period, env transitions
select_top: 5               # final re-selection: the 5 best-validated checkpoints and latest/ on a third stream
select_episodes: 1000       # episodes of that stream (toolkit/selection.py; docs/TUNING.md, session 22)
select_seed: 30000          # its episode i uses seed 30000 + i
select_average: 0.85        # ... plus the weight average of latest/ and the candidates from 85% of the run on (session 25)
log_every: 20000            # TensorBoard logging period, env transitions
world:                      # WorldConfig fields on top of the defaults (robots/obstacles/dynamics from the CLI)
  robots: 3                 # N
  obstacles: 3              # K
  dynamics: holonomic       # a key of envs.dynamics.DYNAMICS
  velocity_obstacle:        # the safety layer's settings
    sigmoid_sharpness: 1000.0  # c of the training projection (paper: open); 6 brakes robots against obstacles
  reward:                   # the team reward's terms
    sparse: true            # + the paper's alpha on success, - beta per collision step (Eq. maxreward)
algo:                       # MADDPGConfig (toolkit/maddpg.py)
  gamma: 0.95               # paper
  buffer_size: 1000000      # paper 1e5; 1e6 learned clearly better
  batch_size: 256           # paper 1024; 256 gives ~3x more updates per second
  network: mlp              # the paper's 2-layer MLPs; "set" (size-agnostic) learned slower here (docs/TUNING.md)
  frame: world              # offsets/velocities as observed; "body" rotates them into each robot's heading (unicycle)
  hidden: 64                # units per hidden layer
  share_parameters: true    # one actor and one critic for all robots (+ a robot one-hot)
  heads: 4                  # attention heads of the "set" actor
  actor_lr: 1.0e-3          # Adam, paper
  critic_lr: 1.0e-3         # Adam
  lr_final: 1.0             # both rates' factor at the last timestep, linear from lr_decay_start (unicycle: 0.1)
  lr_decay_start: 0.0       # fraction of timesteps before the decay begins (unicycle: 0.5, with --timesteps)
  tau: 0.01                 # soft target update
  grad_clip: 0.5            # max gradient norm per network
  actor_reg: 0.3            # weight of mean(pre_tanh^2): stops bang-bang dithering at the goals
  reward_signal: nearest    # assignment-free: sum over goals of the best robot's coverage metric
  shaping_weight: 1.0       # potential-based shaping on that sum (policy-invariant)
  dense_weight: 1.0         # the same sum as a dense team reward (every goal counts, not only the worst)
  shaping_precision: 1.0    # + a 1 - exp(-c / epsilon) well per goal: the last centimetres weigh more
  noise_start: 0.3          # Gaussian exploration std at the start (actions in [-1, 1])
  noise_end: 0.15           # exploration floor: robots keep exploring the last centimetres
  exploration_fraction: 0.02 # share of timesteps over which the std decays linearly (2M transitions)
  learning_starts: 25600    # transitions of uniform random actions before the first update
  train_every: 1            # batched world steps between update rounds
  updates_per_step: 1       # gradient rounds each time
  num_envs: 64              # B, environments stepped together
  save_replay: false        # no replay buffer in checkpoints (a resume refills it); true writes it (GBs) with every latest/
  torch_threads: 1          # CPU threads of the updates
