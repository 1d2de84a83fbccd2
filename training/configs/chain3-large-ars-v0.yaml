# Augmented random search of a linear policy on chain3-large-v0 at N = 36 (a 6 x 6 grid), evaluated at
# N = 400 on the leaderboard. Reproduce the shipped model with:
#   ftmas train ars --config training/configs/chain3-large-ars-v0.yaml --out models/chain3-large-ars-v0 --force
scenario: chain3-large-v0
overrides: {n_agents: 36}
features: relative
messages: offset
message_scale: 2.0
iterations: 300
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 20000000
seed: 0
