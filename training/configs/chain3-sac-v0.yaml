# SAC from scratch on chain3-v0 (tanh-squashed Gaussian actions, relative features, offset messages,
# potential-based shaping): an attempt recorded in docs/LEARNING.md.
#   ftmas train sac --config training/configs/chain3-sac-v0.yaml --out runs/chain3-sac
scenario: chain3-v0
timesteps: 2000000
num_envs: 4
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
eval_every: 200000
eval_seeds: [10000, 10001, 10002, 10003]
checkpoint_every: 1000000
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  batch_size: 512
  gamma: 0.99
  learning_starts: 20000
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
