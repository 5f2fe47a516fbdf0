# MARL with the assignment-shaped, per-robot reward of marl-rvo-assigned (NOT the paper's method), no safety
# layer in training or at inference: the recipe of session 2's shipped MARL checkpoints (docs/TUNING.md).
base: marl-rvo-assigned     # start from marl-rvo-assigned.yaml, then the keys below
method: marl-assigned       # its row of the table of methods (toolkit/methods.py)
train_safety: none          # no safety layer in training
eval_safety: none           # nor at inference
world:                      # WorldConfig fields over marl-rvo-assigned.yaml's
  velocity_obstacle:        # the safety layer's settings (recorded, not used)
    sigmoid_sharpness: 6.0  # unused without the safety layer; the WorldConfig default
