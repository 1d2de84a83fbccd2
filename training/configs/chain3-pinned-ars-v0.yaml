# Rung (i) of docs/LEARNING.md: augmented random search of a linear policy on chain3-pinned-v0 (every follower
# pinned), 100 iterations. Reproduce with:
#   ftmas train ars --config training/configs/chain3-pinned-ars-v0.yaml --out runs/chain3-pinned-ars
scenario: chain3-pinned-v0
features: relative
messages: offset
message_scale: 2.0
iterations: 100
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 5000000
seed: 0
