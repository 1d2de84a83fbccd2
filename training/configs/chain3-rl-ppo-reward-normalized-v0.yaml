# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-ppo-v0.yaml with the
# reward divided by the running std of the discounted return (VecNormalize's normalize_reward). Every seed:
#   ftmas train ppo --config training/configs/chain3-rl-ppo-reward-normalized-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-ppo-reward-normalized-v0
base: chain3-rl-ppo-v0.yaml
normalize_reward: true
