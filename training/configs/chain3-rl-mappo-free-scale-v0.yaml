# chain3-rl-mappo-v0.yaml for 4e6 agent-steps with torch's default initialization of the actor's output
# layer (actor_output_gain null): the free scale alone (docs/LEARNING.md, "A multi-agent library").
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-free-scale-v0.yaml --out runs/chain3-rl-mappo-free-scale
{base: chain3-rl-mappo-v0.yaml, timesteps: 4000000, actor_output_gain: null}
