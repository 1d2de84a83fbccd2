# Rung (iv) of docs/LEARNING.md: chain3-large-ars-v0.yaml trained at N = 100 (a 10 x 10 grid) instead of 36;
# it did not learn to keep the bound within 200 iterations. Reproduce with:
#   ftmas train ars --config training/configs/chain3-large-n100-ars-v0.yaml --out runs/chain3-large-n100-ars
scenario: chain3-large-v0
overrides: {n_agents: 100}
features: relative
messages: offset
message_scale: 2.0
iterations: 200
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 20000000
seed: 0
