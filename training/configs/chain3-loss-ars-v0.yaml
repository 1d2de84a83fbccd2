# Augmented random search of a linear policy on chain3-v0 under Bernoulli packet loss, the loss
# probability drawn each iteration from 0-0.6. Reproduce the shipped model with:
#   ftmas train ars --config training/configs/chain3-loss-ars-v0.yaml --out models/chain3-loss-ars-v0 --force
scenario: chain3-v0
overrides: {perturbations: [{kind: packet_loss, params: {p: 0.2}}]}
features: relative
messages: offset
message_scale: 2.0
randomize: {kind: packet_loss, param: p, values: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}
iterations: 300
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 20000000
seed: 0
