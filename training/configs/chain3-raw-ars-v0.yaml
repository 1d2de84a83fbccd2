# Rung (ii) of docs/LEARNING.md: augmented random search on the raw observation with free messages (the ablation
# of the relative features; the run there was stopped at 3.4e7 agent-steps, FTB 0 %). Reproduce with:
#   ftmas train ars --config training/configs/chain3-raw-ars-v0.yaml --out runs/chain3-raw-ars
scenario: chain3-v0
features: raw
messages: free
message_scale: 1.0
iterations: 100
directions: 16
top: 8
step_size: 0.02
noise: 0.03
eval_every: 10000000
seed: 0
