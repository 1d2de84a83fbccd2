# PPO from scratch on chain3-rl-v0: chain3-ppo-v0.yaml with one factor changed, a decision every 10 engine
# steps (control_period = 10, 0.1 s): the control-period experiment of docs/LEARNING.md.
#   ftmas train ppo --config training/configs/chain3-rl-ppo-mlp-v0.yaml --out runs/chain3-rl-ppo-mlp
scenario: chain3-rl-v0
timesteps: 24000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
eval_every: 1000000
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007]
checkpoint_every: 4000000
ppo:
  n_steps: 256
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
