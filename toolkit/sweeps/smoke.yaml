# A tiny sweep: two trials (MARL+RVO and C-PPO, 3 robots, 3 obstacles, seed 0), a few seconds each, with
# 20-step episodes, 8 environments, tiny networks, a handful of evaluation episodes and a checkpoint at
# every validation. It checks the machinery (placement, resume with the replay buffer, summary), not learning.
#   python -m toolkit.sweep smoke                  # toolkit/sweeps/smoke.yaml -> runs/sweeps/smoke
name: smoke
out: runs/sweeps/smoke
keep_replay: false
defaults:
  threads: 1
  num_envs: 8
  eval_episodes: 4
  set:
    test_episodes: 4
    select_episodes: 4
    world.episode_length: 20
methods:
  marl-rvo:
    timesteps: 640
    eval_every: 160
    set: {checkpoint_every: 160, algo.hidden: 16, algo.batch_size: 32, algo.learning_starts: 64,
          algo.buffer_size: 10000, algo.save_replay: true}
  cppo:
    timesteps: 512                       # whole rollouts of n_steps x num_envs = 128 transitions
    eval_every: 128
    set: {checkpoint_every: 128, algo.n_steps: 16, algo.batch_size: 64, algo.n_epochs: 1, algo.net_arch: [16, 16]}
grids:
  - methods: [marl-rvo, cppo]
    robots: 3
    obstacles: 3
    dynamics: holonomic
    seeds: 0
