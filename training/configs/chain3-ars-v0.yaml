# Augmented random search of a linear policy, from scratch, on chain3-v0. Reproduce the shipped model with:
#   ftmas train ars --config training/configs/chain3-ars-v0.yaml --out models/chain3-ars-v0 --force
scenario: chain3-v0
features: relative
messages: offset
message_scale: 2.0
iterations: 400
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 10000000
seed: 0
