# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-ppo-v0.yaml with the
# raw features (normalize: false: no VecNormalize; the base normalizes the features, not the reward). Every seed:
#   ftmas train ppo --config training/configs/chain3-rl-ppo-raw-observation-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-ppo-raw-observation-v0
base: chain3-rl-ppo-v0.yaml
normalize: false
