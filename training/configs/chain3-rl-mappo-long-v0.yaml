# chain3-rl-mappo-v0.yaml trained for 2e7 agent-steps instead of 8e6: does a seed that stalls within 8e6 reach the
# bound later (docs/LEARNING.md, "A multi-agent library")? Run: --seed 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-long-v0.yaml --seed 2 --out runs/chain3-rl-mappo-long
{base: chain3-rl-mappo-v0.yaml, timesteps: 20000000}
