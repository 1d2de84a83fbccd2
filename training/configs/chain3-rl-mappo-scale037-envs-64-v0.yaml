# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with 64 parallel copies instead of 16 (the frames of a batch stay 4,096, so each copy runs 64 decisions a batch
# instead of 256), for 4e6 agent-steps (the base config's seeds all keep 16/16 held-out by 2.6e6). Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-envs-64-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-envs-64-v0
{base: chain3-rl-mappo-scale037-v0.yaml, num_envs: 64, timesteps: 4000000}
