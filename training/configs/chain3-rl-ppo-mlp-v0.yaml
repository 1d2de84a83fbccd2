# PPO from scratch on chain3-rl-v0: chain3-ppo-v0.yaml with one factor changed, a decision every 10 engine
# steps (control_period = 10, 0.1 s): the control-period experiment of docs/LEARNING.md.
#   ftmas train ppo --config training/configs/chain3-rl-ppo-mlp-v0.yaml --out runs/chain3-rl-ppo-mlp
base: chain3-ppo-v0.yaml
scenario: chain3-rl-v0
eval_every: 1000000
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007]
timesteps: 24000000
checkpoint_every: 4000000
