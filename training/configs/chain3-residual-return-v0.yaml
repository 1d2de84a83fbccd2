# chain3-residual-v0.yaml optimizing the return instead of the tail objective (docs/LEARNING.md, rung (ii):
# it halves the return and leaves the tail RMS where it was). Reproduce with:
#   ftmas train ars --config training/configs/chain3-residual-return-v0.yaml --out runs/chain3-residual-return
{base: chain3-residual-v0.yaml, objective: return}
