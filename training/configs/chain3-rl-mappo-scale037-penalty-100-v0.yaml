# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with a constant violation penalty of 100 per agent instead of the rest of the episode's cost, 1 + (20 s - t)(1 +
# 0.01), at most 21.2 (the held-out returns include it), for 4e6 agent-steps (the base config's seeds all keep 16/16
# held-out by 2.6e6). Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-penalty-100-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-penalty-100-v0
base: chain3-rl-mappo-scale037-v0.yaml
overrides:
  reward: {violation_penalty: 100.0}
timesteps: 4000000
