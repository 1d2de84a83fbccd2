# Augmented random search of a linear policy, from scratch, on chain3-v0 with the initial box drawn each
# iteration from 1-4 times the nominal half-width (c1 and c2 scaled with it), so that the policy keeps the bound
# outside the nominal box. Reproduce the shipped model with:
#   ftmas train ars --config training/configs/chain3-robust-ars-v0.yaml --out models/chain3-robust-ars-v0 --force
scenario: chain3-v0
features: relative
messages: offset
message_scale: 2.0
randomize: {override: init_scale, values: [1.0, 2.0, 3.0, 4.0]}
iterations: 400
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 10000000
seed: 0
