# Rung (iv) of docs/LEARNING.md: chain3-large-ars-v0.yaml trained at N = 100 (a 10 x 10 grid) instead of 36;
# it did not learn to keep the bound within 200 iterations. Reproduce with:
#   ftmas train ars --config training/configs/chain3-large-n100-ars-v0.yaml --out runs/chain3-large-n100-ars
base: chain3-large-ars-v0.yaml
overrides: {n_agents: 100}
iterations: 200
