# Rung (ii) of docs/LEARNING.md: PPO from scratch on chain3-v0, relative features, offset messages, no shaping,
# initial standard deviation 0.22 (log_std_init -1.5), 1e6 agent-steps (FTB 0 %). Reproduce with:
#   ftmas train ppo --config training/configs/chain3-ppo-std022-v0.yaml --out runs/chain3-ppo-std022
scenario: chain3-v0
timesteps: 1000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
eval_every: 250000
eval_seeds: [10000, 10001, 10002, 10003]
checkpoint_every: 1000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
