# chain3-rl-mappo-v0.yaml with the discount 0.995 instead of 0.99 (a horizon of 20 s instead of 10 s at a decision
# every 0.1 s; the shaping's discount follows it), the one change (docs/LEARNING.md, "A multi-agent library").
# Every seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-gamma-0.995-v0.yaml --out runs/chain3-rl-mappo-gamma-0.995
base: chain3-rl-mappo-v0.yaml
benchmarl: {gamma: 0.995}
