# chain3-rl-mappo-v0.yaml for 4e6 agent-steps with BenchMARL's network scale (free_scale false): the output
# layer's gain 0.01 alone (docs/LEARNING.md, "A multi-agent library").
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-output-gain-v0.yaml --out runs/chain3-rl-mappo-output-gain
{base: chain3-rl-mappo-v0.yaml, timesteps: 4000000, free_scale: false}
