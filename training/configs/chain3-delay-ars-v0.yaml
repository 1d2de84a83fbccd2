# Augmented random search of a linear policy on chain3-delay-v0 with the delay drawn each iteration from
# 0-10 steps (0.1 s): a policy trained over a range of intensities. Reproduce the shipped model with:
#   ftmas train ars --config training/configs/chain3-delay-ars-v0.yaml --out models/chain3-delay-ars-v0 --force
scenario: chain3-delay-v0
features: relative
messages: offset
message_scale: 2.0
randomize: {kind: delay, param: steps, values: [0, 1, 2, 3, 4, 5, 6, 8, 10]}
iterations: 300
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 20000000
seed: 0
