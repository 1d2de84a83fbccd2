# PPO from scratch on chain3-v0 (relative features, offset messages, a small initial standard deviation,
# potential-based shaping): an attempt recorded in docs/LEARNING.md; it does not learn to keep the bound.
#   ftmas train ppo --config training/configs/chain3-ppo-v0.yaml --out runs/chain3-ppo
scenario: chain3-v0
timesteps: 6000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
eval_every: 250000
eval_seeds: [10000, 10001, 10002, 10003]
checkpoint_every: 1000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
