# PPO from scratch on chain4-rl-v0: chain4-rl-ppo-v0.yaml with an initial action std of 0.61 (log_std_init -0.5)
# instead of 0.37, where training seed 2 stalled (docs/LEARNING.md, "PPO on chain4-rl-v0"). Every seed: --seed 0, 1, 2.
#   ftmas train ppo --config training/configs/chain4-rl-ppo-std061-v0.yaml --out runs/chain4-rl-ppo-std061
scenario: chain4-rl-v0
timesteps: 30000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
normalize_reward: false
keep_best: true
lr_schedule: constant
eval_every: 500000
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007, 10008, 10009, 10010, 10011, 10012, 10013,
  10014, 10015]
checkpoint_every: 4000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}, log_std_init: -0.5}
