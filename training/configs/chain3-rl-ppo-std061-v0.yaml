# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-v0.yaml with an initial action std of 0.61 (log_std_init -0.5)
# instead of 0.135, the start that made every training seed reach on chain4-rl-v0 (chain4-rl-ppo-std061-v0.yaml;
# docs/LEARNING.md, "Which factors matter"): every training seed, run alone, keeps the bound. Every seed:
#   ftmas train ppo --config training/configs/chain3-rl-ppo-std061-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-ppo-std061-v0
scenario: chain3-rl-v0
timesteps: 12000000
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
