# MARL: vanilla MADDPG (Lowe et al. 2017), no safety layer in training or at inference (safety "none").
# Everything else (trainer, reward terms, schedule) is marl-rvo.yaml's, so the two differ only in the
# safety layer; its tuning notes are there. Override from the CLI as usual: --set algo.hidden=128, ...
base: marl-rvo
method: marl
train_safety: none
eval_safety: none
world:
  velocity_obstacle:
    sigmoid_sharpness: 6.0  # unused without the safety layer; the WorldConfig default, so runs do not record 1000
