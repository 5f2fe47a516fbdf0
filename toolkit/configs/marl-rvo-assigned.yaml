# MARL+RVO with an assignment-shaped, per-robot reward: NOT the paper's method (an ablation). Critic n gets
# robot n's own term of the best (min-sum) robot-to-goal assignment, and the shaping potential is the same
# assignment's cost. This is the recipe of session 2's shipped marl-rvo checkpoints (docs/TUNING.md); it
# shows what an assignment in the training signal buys next to the paper-principle marl-rvo.
base: marl-rvo              # start from marl-rvo.yaml, then the keys below
method: marl-rvo-assigned   # its row of the table of methods (toolkit/methods.py)
algo:                       # MADDPGConfig fields over marl-rvo.yaml's
  network: mlp              # per-robot critics (per-robot rewards need them): the MLPs, never the set networks
  reward_signal: assignment # min-sum assignment of robots to goals (toolkit/rewards.py)
  dense_per_robot: true     # critic n's dense term is robot n's own share
