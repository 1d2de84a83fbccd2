# PPO from scratch on chain4-rl-v0, one factor changed from chain4-rl-ppo-linear-v0.yaml: the discount 0.995 (a
# horizon of 20 s at a decision every 0.1 s, the whole episode) instead of 0.99; the shaping's discount follows it
# (docs/LEARNING.md, "PPO on chain4-rl-v0").
#   ftmas train ppo --config training/configs/chain4-rl-ppo-gamma-0.995-v0.yaml --out runs/chain4-rl-ppo-gamma-0.995
base: chain4-rl-ppo-linear-v0.yaml
ppo: {gamma: 0.995}
