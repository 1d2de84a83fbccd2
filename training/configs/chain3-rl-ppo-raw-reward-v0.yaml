# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-mlp-v0.yaml with one factor changed, no reward normalization
# (VecNormalize keeps normalizing the observations; docs/LEARNING.md, the control period).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-raw-reward-v0.yaml --out runs/chain3-rl-ppo-raw-reward
{base: chain3-rl-ppo-mlp-v0.yaml, normalize_reward: false}
