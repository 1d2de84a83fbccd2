# PPO from scratch on chain4-rl-v0, one factor changed from chain4-rl-ppo-linear-v0.yaml: the learning rate 1e-3
# instead of 3e-4 (docs/LEARNING.md, "PPO on chain4-rl-v0").
#   ftmas train ppo --config training/configs/chain4-rl-ppo-lr1e-3-v0.yaml --out runs/chain4-rl-ppo-lr1e-3
base: chain4-rl-ppo-linear-v0.yaml
ppo: {learning_rate: 0.001}
