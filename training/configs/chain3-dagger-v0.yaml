# DAgger from the oracle (a privileged teacher: the global state) to a local student, on chain3-v0.
# Reproduce the shipped model with:
#   ftmas train dagger --config training/configs/chain3-dagger-v0.yaml --out models/chain3-dagger-v0 --force
scenario: chain3-v0
features: relative
messages: offset
message_scale: 2.0
num_envs: 16
iterations: 12
steps_per_iteration: 2000
epochs: 12
beta: 0.5
beta_decay: 0.5
takeover: 0.2
seed: 0
