# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-raw-reward-v0.yaml with one factor changed, a linear policy (no
# hidden layer in the actor; the critic keeps two layers of 64), initial std 0.05, the last model kept
# (docs/LEARNING.md, the control period; seed 0 ran with --timesteps 8000000, the long runs with --timesteps 20000000
# --eval-every 1000000).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-linear-std005-v0.yaml --seed 1 --out runs/linear-s1
scenario: chain3-rl-v0
timesteps: 6000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
normalize_reward: false
eval_every: 500000
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007]
checkpoint_every: 2000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}, log_std_init: -3.0}
