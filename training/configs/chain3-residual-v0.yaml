# A linear correction of static consensus found by augmented random search, on chain3-v0. Reproduce with:
#   ftmas train ars --config training/configs/chain3-residual-v0.yaml --out models/chain3-residual-v0 --force
scenario: chain3-v0
features: relative
residual: static-consensus
residual_scale: 0.25
iterations: 150
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 5000000
seed: 0
objective: tail
