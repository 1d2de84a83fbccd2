# chain4-rl-mappo-v0.yaml with a restart rule against the runs that stall: 5 training seeds probed for
# 2e6 agent-steps each (seed, seed + 1000, ...), then the seed whose best held-out evaluation ranks first
# (FTB rate, then return) trained from scratch for 3e7; 4e7 agent-steps in all
# (docs/LEARNING.md, "Probing seeds"). Every seed:
#   ftmas train benchmarl --config training/configs/chain4-rl-mappo-probes-v0.yaml --seeds 0 1 2 --out runs/chain4-rl-mappo-probes
{base: chain4-rl-mappo-v0.yaml, probes: 5, probe_timesteps: 2000000}
