# chain3-residual-v0.yaml optimizing the return instead of the tail objective (docs/LEARNING.md, rung (ii):
# it halves the return and leaves the tail RMS where it was). Reproduce with:
#   ftmas train ars --config training/configs/chain3-residual-return-v0.yaml --out runs/chain3-residual-return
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
objective: return
