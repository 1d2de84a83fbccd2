# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-linear-std005-v0.yaml with the learning rate lowered linearly to 0
# over the run and the best of 16 held-out evaluations kept (docs/LEARNING.md, the control period).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-linear-lr-decay-v0.yaml --seed 0 --out runs/lr-decay-s0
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
lr_schedule: linear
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
  policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}, log_std_init: -3.0}
