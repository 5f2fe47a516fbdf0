# MARL with the assignment-shaped, per-robot reward of marl-rvo-assigned (NOT the paper's method), no safety
# layer in training or at inference: the recipe of session 2's shipped MARL checkpoints (docs/TUNING.md).
base: marl-rvo-assigned
method: marl-assigned
train_safety: none
eval_safety: none
world:
  velocity_obstacle:
    sigmoid_sharpness: 6.0  # unused without the safety layer; the WorldConfig default
