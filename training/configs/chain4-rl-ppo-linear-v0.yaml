# PPO from scratch on chain4-rl-v0: chain3-rl-ppo-v0.yaml with the scenario changed (a linear policy, the
# critic with two layers of 64, initial std 0.135, the best evaluation kept; docs/LEARNING.md, the control period).
#   ftmas train ppo --config training/configs/chain4-rl-ppo-linear-v0.yaml --out runs/chain4-rl-ppo-linear
{base: chain3-rl-ppo-v0.yaml, scenario: chain4-rl-v0}
