# MARL: vanilla MADDPG (Lowe et al. 2017), no safety layer in training or at inference (safety "none").
# Everything else (trainer, reward terms, schedule) is marl-rvo.yaml's, so the two differ only in the
# safety layer; its tuning notes are there. Override from the CLI as usual: --set algo.hidden=128, ...
base: marl-rvo              # start from marl-rvo.yaml, then the keys below
method: marl                # its row of the table of methods (toolkit/methods.py)
train_safety: none          # no safety layer in training
eval_safety: none           # nor at inference
world:                      # WorldConfig fields over marl-rvo.yaml's
  velocity_obstacle:        # the safety layer's settings (recorded, not used)
    sigmoid_sharpness: 6.0  # unused without the safety layer; the WorldConfig default, so runs do not record 1000
