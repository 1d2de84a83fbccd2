# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-mlp-v0.yaml with one factor changed, the learning rate 1e-4 instead
# of 3e-4 (the runs of that config reach the bound and lose it again: docs/LEARNING.md, the control period).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-lr1e-4-v0.yaml --out runs/chain3-rl-ppo-lr1e-4
base: chain3-rl-ppo-mlp-v0.yaml
ppo: {learning_rate: 0.0001}
