# The paper's training protocol (Khan et al., IROS 2019): three independent runs (seeds 0, 1, 2) of every
# configuration its figures and Table I are drawn from; 57 trials.
#   python -m toolkit.sweep paper --cpus 2         # -> runs/sweeps/paper; rerun the same command to resume
# - training curves, holonomic and non-holonomic (fig:trainingcurveholonomic, fig:trainingcurvenonholo):
#   MARL+RVO and C-PPO, 3 robots, 2/3/4 obstacles, holonomic and unicycle;
# - time to goal (fig:timeplots): MARL and MARL+RVO, 3 robots, 2/3/4 obstacles, holonomic;
# - collisions (Table I) and training time to convergence (fig:convergencetime): MARL and MARL+RVO,
#   3/4/5 robots, 3 obstacles, holonomic (the N = 3 runs are the rows above).
# Budgets are environment transitions, the same for every seed, so the curves of one configuration end at
# the same step: 8M for the MADDPG methods (the shipped MARL+RVO N=3 K=3 run validated at 93.5% at 8.0M,
# docs/RESULTS.md), 3M for C-PPO (its YAML; the paper reports that it does not converge). One thread per
# trial (the rates in results/training were measured that way). MADDPG trials save their replay buffer
# (1e6 transitions: 1.0 GB at N=3, 1.65 GB at N=4, 2.4 GB at N=5) so an interrupted trial resumes with it;
# writing it costs ~8 s (N=3) to ~19 s (N=5), hence a checkpoint every 2M transitions instead of 0.25M
# (Ctrl-C always saves). Finished trials drop the buffer (keep_replay: false). Trials run seed-major: seed 0
# of all 19 configurations first, so a sweep cut short holds one run of each before any repeat.
name: paper
out: runs/sweeps/paper
keep_replay: false
defaults:
  threads: 1
methods:
  marl-rvo:
    timesteps: 8000000
    set: {algo.save_replay: true, checkpoint_every: 2000000}
  marl:
    timesteps: 8000000
    set: {algo.save_replay: true, checkpoint_every: 2000000}
  cppo:
    timesteps: 3000000
grids:
  - methods: [marl-rvo, cppo]            # training curves (holonomic and unicycle)
    robots: 3
    obstacles: [2, 3, 4]
    dynamics: [holonomic, unicycle]
    seeds: [0, 1, 2]
  - methods: [marl]                      # time to goal against MARL+RVO
    robots: 3
    obstacles: [2, 3, 4]
    dynamics: holonomic
    seeds: [0, 1, 2]
  - methods: [marl, marl-rvo]            # Table I and training time against the number of robots
    robots: [4, 5]
    obstacles: 3
    dynamics: holonomic
    seeds: [0, 1, 2]
