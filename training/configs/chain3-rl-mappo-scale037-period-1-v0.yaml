# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with a decision every engine step (0.01 s, as chain3-v0) instead of every 10, for 4e6 agent-steps (the base config's
# seeds all keep 16/16 held-out by 2.6e6). Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-period-1-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-period-1-v0
base: chain3-rl-mappo-scale037-v0.yaml
overrides: {control_period: 1}
timesteps: 4000000
