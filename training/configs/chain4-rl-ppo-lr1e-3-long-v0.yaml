# PPO from scratch on chain4-rl-v0: chain4-rl-ppo-linear-v0.yaml (a linear policy, the critic with two layers of 64,
# initial std 0.135, the best of the held-out evaluations kept) with the learning rate 1e-3
# (chain4-rl-ppo-lr1e-3-v0.yaml) and 5e7 agent-steps (docs/LEARNING.md, "PPO on chain4-rl-v0").
# Every seed: --seed 0, 1, 2.
#   ftmas train ppo --config training/configs/chain4-rl-ppo-lr1e-3-long-v0.yaml --out runs/chain4-rl-ppo-lr1e-3-long
base: chain4-rl-ppo-linear-v0.yaml
timesteps: 50000000
ppo: {learning_rate: 0.001}
