# Rung (i) of docs/LEARNING.md: PPO from scratch on chain3-pinned-v0 (relative features, offset messages, initial
# standard deviation 0.05, potential-based shaping), 2.6e7 agent-steps (the 2e6 row of the table is this run's
# evaluation at 2e6). Reproduce with:
#   ftmas train ppo --config training/configs/chain3-pinned-ppo-v0.yaml --out runs/chain3-pinned-ppo
scenario: chain3-pinned-v0
timesteps: 26000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
eval_every: 1000000
eval_seeds: [10000, 10001, 10002, 10003]
checkpoint_every: 5000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
