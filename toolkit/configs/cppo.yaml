# C-PPO: one centralized SB3 PPO controller ("MlpPolicy", CPU) on BatchedVecEnv, trained with the
# shifted-sigmoid velocity-obstacle projection (safety "sigmoid"), evaluated with the min projection.
# The paper reports that it does not converge to an acceptable covering policy. Trained with the same world,
# team reward and assignment-free training signal as marl-rvo.
method: cppo                # its row of the table of methods (toolkit/methods.py)
algorithm: ppo              # the learner (toolkit/algorithms.py)
train_safety: sigmoid       # world safety in training: the smooth shifted-sigmoid projection
eval_safety: min            # world safety in evaluation: the min projection (+ braking fallback)
timesteps: 3000000          # environment transitions
eval_every: 200000          # periodic validation (checkpoint selection), env transitions
eval_episodes: 200          # episodes per validation
eval_seed: 20000            # validation stream: episode i uses seed 20000 + i
test_episodes: 500          # final held-out test of the latest and best checkpoints
test_seed: 10000            # test stream (the EVAL_SEED of toolkit/evaluation.py)
checkpoint_every: 200000    # latest/ checkpoint period, env transitions
log_every: 20000            # TensorBoard logging period, env transitions
world:                      # the same training world and team reward as marl-rvo.yaml (like with like)
  robots: 3                 # N
  obstacles: 3              # K
  dynamics: holonomic       # a key of envs.dynamics.DYNAMICS
  velocity_obstacle:        # the safety layer's settings
    sigmoid_sharpness: 1000.0  # c of the training projection, as in marl-rvo.yaml
  reward:                   # the team reward's terms
    sparse: true            # + success bonus, - collision penalty (paper Eq. maxreward)
algo:                       # CPPOConfig (toolkit/cppo.py), SB3 PPO names
  learning_rate: 3.0e-4     # Adam
  n_steps: 256              # steps per environment per rollout (rollout: n_steps x num_envs)
  batch_size: 1024          # minibatch
  n_epochs: 10              # passes over each rollout
  gamma: 0.95               # the paper's discount
  gae_lambda: 0.95          # GAE lambda
  clip_range: 0.2           # PPO ratio clip
  ent_coef: 0.0             # entropy bonus weight
  vf_coef: 0.5              # value loss weight
  max_grad_norm: 0.5        # gradient clipping
  target_kl: null           # no early stop on the KL divergence
  normalize_advantage: true # per minibatch
  net_arch: [256, 256]      # hidden layers of the separate policy and value networks
  activation: tanh          # hidden-layer activation
  log_std_init: -0.5        # initial log std of the Gaussian policy
  ortho_init: true          # orthogonal weight initialisation (SB3)
  num_envs: 32              # B, environments stepped together
  torch_threads: 1          # CPU threads of the updates
  reward_signal: nearest    # marl-rvo's assignment-free training signal (toolkit/rewards.py)
  shaping_weight: 1.0       # potential-based shaping on that signal
  dense_weight: 1.0         # the same signal as a dense team reward
  shaping_precision: 1.0    # weight of the near-goal well per goal
