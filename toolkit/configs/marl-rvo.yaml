# MARL+RVO (paper Algorithm 1): MADDPG trained with the shifted-sigmoid velocity-obstacle projection in
# the world (safety "sigmoid"), evaluated and deployed with the min projection (safety "min").
# Every key can be overridden from the CLI: --set algo.hidden=64, --set world.reward.heading_weight=0.5, ...
method: marl-rvo
algorithm: maddpg
train_safety: sigmoid
eval_safety: min
timesteps: 16000000         # environment transitions (B per batched world step)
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
  reward:                   # paper's dense reward + sparse terms (+10 on success, -10 per collision step);
    sparse: true            # the bonus sharpens the value of actually terminating (tuning notes at the end)
algo:                       # MADDPGConfig (toolkit/maddpg.py)
  gamma: 0.95
  buffer_size: 100000
  batch_size: 256           # paper 1024; 256 gives ~3x more updates per second (tuning notes)
  hidden: 64                # 2.5x cheaper per update than 128 (measured); 128 not tuned here
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 1.0e-3
  reward_scale: 1.0
  shaping_weight: 1.0       # potential-based shaping, sum over goals of the coverage metric (maddpg.coverage_potential)
  noise_start: 0.3
  noise_end: 0.05
  exploration_fraction: 0.5
  learning_starts: 25600
  train_every: 1
  updates_per_step: 1
  num_envs: 64
  share_parameters: true    # one actor/critic + robot one-hot: faster and learned faster than separate nets
  save_replay: false
  torch_threads: 1

# --- tuning notes from the marl-rvo runs (N=3, K=3, holonomic, seed 0; 2 shared CPU cores, 1 thread) ----
# Short runs (<= 1.5M transitions, 4-10 min each), validation success was 0 in all of them; compared on
# validation return and on where the robots end up:
# - batch 1024 / separate nets (A) vs batch 256 (C): A learned a bit more per transition, C ran ~2x more
#   transitions per second; sharing one actor/critic with a robot one-hot (D) ran faster again and
#   learned about as fast per transition (val return at 0.6M: A -188, D -198; D reached -152 at 1.5M
#   in 4.3 min, A needed 5.8 min for 0.6M).
# - actor/critic lr 1e-2 (openai/maddpg) vs 1e-3: no clear difference at 1M transitions; kept 1e-3.
# - heading_weight 1.0 instead of 0.2: worse (robots stayed ~0.4 m from the goals at 0.9M).
# - N=1 learns the single-robot skill quickly (98% success at 0.4M transitions). With N=3 the robots
#   settle on an implicit labeling (e.g. robot 0 -> goal 2, 1 -> 1, 2 -> 0) within 0.6M transitions
#   but hover ~0.2 m from their goals: r_D = -max_j min_i d_ij rewards only the worst-covered goal,
#   so no single robot's move improves the reward once distances are equal. Hence the sparse success
#   bonus and the policy-invariant potential shaping (shaping_weight 1.0; 3.0 was worse early on).
# - First real run (the command below, 37-min limit, 16M transitions, 35.9 min): validation success 0 at
#   every evaluation; validation return best -138 at 0.75M, then drifting down to -210..-235 from 5M on;
#   500-episode test: 0% success, 0 collisions. N=2 with the same settings peaked at 3.5% (0.5M) and also
#   degraded; hidden 128 tracked hidden 64 to 2M. Probes of the N=3 actor show saturated (+-1) forces
#   even at the goal, where the N=1 actor outputs ~0: the team critic does not resolve one robot's
#   action finely enough. shaping_weight is kept at 1.0 to reproduce that run, not because it helped.
#   python -m toolkit.train marl-rvo --robots 3 --obstacles 3 --seed 0 --timesteps 16000000 \
#     --out runs/marl-rvo_N3_K3 --time-limit 37
# - Training world vs inference world: a straight-line P-controller with the labeled assignment
#   n -> goal n succeeds 92% under safety "min" but 24.5% under "sigmoid" (sigmoid_sharpness c = 6):
#   the sigmoid maps a velocity on a VO axis to itself, so the braking fallback stops the robot;
#   c = 20 / 50 / 200 gives 37.5% / 51.5% / 78.5% (world.velocity_obstacle.sigmoid_sharpness).
