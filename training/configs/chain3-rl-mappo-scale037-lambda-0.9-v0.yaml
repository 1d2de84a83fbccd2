# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with GAE lambda 0.9 instead of 0.95, for 4e6 agent-steps (the base config's seeds all keep 16/16 held-out by 2.6e6).
# Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-lambda-0.9-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-lambda-0.9-v0
base: chain3-rl-mappo-scale037-v0.yaml
timesteps: 4000000
algorithm_params: {lmbda: 0.9}
