# MARL+RVO (paper Algorithm 1): MADDPG trained with the shifted-sigmoid velocity-obstacle projection in
# the world (safety "sigmoid"), evaluated and deployed with the min projection (safety "min").
# Every key can be overridden from the CLI: --set algo.hidden=64, --set world.reward.heading_weight=0.5, ...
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
  velocity_obstacle:        # training projection only (eval_safety "min" does not use c); tuning notes 2nd round
    sigmoid_sharpness: 1000.0  # c (paper leaves it open); default 6 brakes robots against obstacles
  reward:                   # paper's dense reward + sparse terms (+10 on success, -10 per collision step);
    sparse: true            # the bonus sharpens the value of actually terminating (tuning notes at the end)
algo:                       # MADDPGConfig (toolkit/maddpg.py)
  gamma: 0.95
  buffer_size: 1000000     # paper 1e5; 1e6 learned clearly better (3rd round notes)
  batch_size: 256           # paper 1024; 256 gives ~3x more updates per second (tuning notes)
  hidden: 64                # 2.5x cheaper per update than 128 (measured); 128 not tuned here
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  tau: 0.01
  grad_clip: 0.5
  actor_reg: 0.3           # weight of mean(pre_tanh^2): stops the bang-bang dithering at the goals (3rd round)
  reward_scale: 1.0
  shaping_weight: 1.0       # potential-based shaping (Ng et al. 1999), policy-invariant
  shaping_potential: assignment  # sum of the coverage metric along the best robot->goal assignment (maddpg.assignment_potential)
  dense_weight: 1.0         # extra dense reward (not potential-based): robot n's own term of the best assignment
  dense_per_robot: true     # (critic n gets robot n's term), so every robot's precision counts, not only the
  shaping_precision: 1.0    # worst goal's; + a 1 - exp(-cost/epsilon) well per pair
  noise_start: 0.3
  noise_end: 0.15          # 0.05 -> 0.15: robots kept exploring the last centimetres (3rd round, run L)
  exploration_fraction: 0.1  # noise 0.3 -> 0.15 over the first 2M transitions, then 0.15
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

# --- second round (2 shared cores, 1 thread, seed 0, N=3, K=3; val = 200 episodes, min projection) -------
# Diagnostics (<= 5.5 min, 3M-transition schedules, killed early when flat; best val return / success):
# - diag1 c=200 + shaping_potential=assignment: best val return -126.5 at 0.75M (first val success, 0.5%),
#   then drifting to -160 by 1.75M. Probe at the end: median assigned distance 0.14 m, actions no longer
#   saturated (mean |a| 0.13), 87% of episodes with 3 distinct nearest goals.
# - diag2 = diag1 + TD3 tricks (target_noise 0.2, policy_delay 2, actor_lr 5e-4): did not learn at all
#   (val return -230..-237 to 1.5M, Q target stuck at -10). Options kept in MADDPGConfig, off by default.
# - diag3 = diag1 + shaping_precision 1.0 (a 1 - exp(-cost/epsilon) well per assigned pair): no better
#   (-142 at 1M, median distance 0.145 m).
# - diag4 = diag1 + shaping_per_robot (critic n shaped by robot n's own assignment term only): slower start,
#   flat at -150 from 1M to 2M; no better.
# - Why robots hover: in the sigmoid training world the braking fallback stops robots pressed against
#   obstacles (median gap to the obstacle surface 1.4 cm when braked). Same policy, fraction of robot-steps
#   braked (steps 100-200): c=6 38%, c=200 17%, c=1000 10%, c=10000 9%, min 4%. Hence c = 1000 here.
# - final_c1000_assign (c=1000 + assignment shaping, 18M schedule): best val return -118 at 0.75-1.25M (one
#   val success), then down to -143 by 2M again (killed at 2.2M, 3.6 min; its best: 0/500 test).
# - Why it peaks and decays (every run above, the first 16M run too): potential-based shaping is
#   policy-invariant, so once the critic converges Q_shaped = Q - Phi and the actor again sees the paper's
#   r_D = -max_j min_i d_ij, where a robot at a non-worst goal gains nothing from precision (the +10 success
#   bonus is too rare to carry it). Fix: dense_weight (a real reward term, changes the optimum) with the
#   precision well. final2_dense (dense_weight 0.5, shaping_precision 1.0): val return -98..-108 and val
#   success 2.5-5% from 1.75M on, no decay to 3.25M; robots within 5 cm of their assigned goal 31% (8% before),
#   median heading error 0.013 (0.07-0.09 before). Result and command: checkpoints/marl-rvo/N3_K3_holonomic/TRAINING.md.
# - final2_dense, full run (15M transitions, 29.3 min): val success peaked at 5% at 2.25M, then faded to 0-1%
#   with val return -125..-140 from 5M on (slower decay than before, still a decay). 500-episode test: best
#   (2.25M) 1.6%, latest 0.2%, 0 collisions. Next suspects: the 1e5 replay buffer (only ~5 episodes per env,
#   so the critic forgets once the policy narrows) and braking in the training world (15% of robot-steps at c=1000).

# --- third round (session 2; same setup; 4M-transition schedules with the noise decayed over the first 2M,
#     9-min limit, two runs sharing the 2 cores; validation = 200 episodes under the min projection) ------
# All on top of the second round's final2_dense settings; "best" = best validation success, return at 4M.
# - A: dense_per_robot (critic n gets robot n's own assignment term, dense_weight 1.0) + buffer 1e6:
#   best 7.5% (3.25M). B: the same with the paper's 1e5 buffer: 0.5%, return -125 at 3.25M. The larger
#   replay is the first change that clearly helped.
# - Probe of A's best (failed episodes, min projection, after 300 steps): the robots sit 4.5-10 cm from
#   their assigned goals (median 6.9 cm) moving at 0.33 m/s median (0.47 m/s without the safety layer):
#   saturated +-1 forces dithering around the goal, not a safety-layer effect. The paper's holonomic law
#   sets the velocity from the force each step (0.05 m per step at |a| = 1), so a bang-bang actor cannot
#   settle inside the 5 cm coverage threshold.
# - C: A + goal_order nearest (goal slots sorted per robot): worse (return -235 at 1.25M); H (nearest +
#   actor_reg 0.3): worse again (-226 at 1.5M). The world's global goal order, the same for every robot,
#   is what lets the shared actor settle on a labeling convention; sorting per robot removes it.
# - D: A + actor_reg 0.1: best 35.5% (3.75M), return -71..-82 from 2M; its failed robots now stop 2-7 cm
#   short (median 4.4 cm, speed 0.03 m/s): regularisation bias instead of dithering.
#   E: A + effort_weight 0.1 (control cost in the reward instead): 5.5% at 2.5M, killed.
#   F: A + actor_reg 0.5: slower start, 31% at 4M and still rising, best return (-60).
#   G: D + shaping_precision 3: slower (0 at 1.75M), killed.
# - The 40-min run with actor_reg 0.3 (15.7 min used, stopped on a plateau): test 38.6% (best at 4.75M).
#   Probe of its failed episodes: a ring attractor. Robots placed 1 cm from their goal are pushed out
#   (median action -0.21 towards the goal, i.e. 1 cm per step away), robots at 5-12 cm are pulled in;
#   they settle 3-4 cm out, just outside coverage once the heading error is added. The trainer's per-step
#   reward for a robot held at r from its goal (probed, zero action, 64 envs) is flat inside 1 cm
#   (-1.23 at 0, -1.22 at 1 cm) and falls beyond (-1.36 at 2 cm, -1.63 at 3 cm): it does not push robots
#   out, so the ring is the learned policy, and the states inside it were hardly in the replay (noise 0.05
#   moves a robot 2.5 mm per step).
# - K: resume of that run with actor_reg 0.05 (fine-tuning): collapsed to 0-2% within 1M transitions.
# - I/J: goal_fine_scale 0.05 (tanh(offset / 5 cm) goal features) with actor_reg 0.3 / 0.1: 1.5% / 0% at
#   2.25-2.75M, worse than without; killed. Option kept, off by default.
# - L: noise_end 0.15 (instead of 0.05): 54.5% at 2.5M, 61.5% at 4M (11.1 min, 3 runs sharing 2 cores);
#   500-episode test of its best: 56.4%. M: noise_end 0.3 (constant noise): 35% at 2.25M, as L there.
#   The ring is still there in L's failed episodes (1 cm -> pushed out 1.3 cm), but more episodes end
#   before it matters. Shipped setting: noise_end 0.15 (checkpoints/marl-rvo/N3_K3_holonomic/TRAINING.md).
# - Final (these defaults): python -m toolkit.train marl-rvo --robots 3 --obstacles 3 --seed 0 --time-limit 20
#   -> validation 93.5% at 8.0M transitions; 500-episode test 90.0% (best), 89.0% (last), 0 collisions, 20.0 min.
#   The same YAML for 10 min gave 63.2% (K = 2) and 73.6% (K = 4); 15 min gave 2.2% (N = 4), 0% (N = 5) and
#   0% (unicycle).
