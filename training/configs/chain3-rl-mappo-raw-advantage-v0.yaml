# chain3-rl-mappo-default-actor-v0.yaml with the advantages as BenchMARL's PPO loss leaves them (not normalized): the first MAPPO
# run of docs/LEARNING.md ("A multi-agent library"), stopped at 3.6e6 agent-steps.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-raw-advantage-v0.yaml --out runs/chain3-rl-mappo-raw-advantage
{base: chain3-rl-mappo-default-actor-v0.yaml, normalize_advantage: false}
