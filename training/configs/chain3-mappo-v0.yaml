# MAPPO on RLlib (shared actor on local relative features, centralized critic on the global state) on
# chain3-v0: the multi-agent route, recorded in docs/LEARNING.md.
#   ftmas train rllib --config training/configs/chain3-mappo-v0.yaml --out runs/chain3-mappo
scenario: chain3-v0
features: relative
messages: offset
message_scale: 2.0
iterations: 60
num_env_runners: 1
eval_every: 5
eval_seeds: [10000, 10001, 10002, 10003]
hidden: [64, 64]
log_std_init: -3.0
ppo:
  lr: 0.0003
  gamma: 0.99
  lambda_: 0.95
  train_batch_size_per_learner: 8000
  minibatch_size: 2000
  num_epochs: 5
