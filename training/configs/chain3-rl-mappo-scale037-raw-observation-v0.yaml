# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with the raw features (normalize_observation: false) instead of features normalized by running statistics, for 4e6
# agent-steps (the base config's seeds all keep 16/16 held-out by 2.6e6). Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-raw-observation-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-raw-observation-v0
{base: chain3-rl-mappo-scale037-v0.yaml, timesteps: 4000000, normalize_observation: false}
