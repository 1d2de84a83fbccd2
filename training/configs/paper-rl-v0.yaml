# PPO on the RL-friendly paper scenario. Reproduce the shipped model with:
#   ftmas train ppo --config training/configs/paper-rl-v0.yaml --out models/paper-rl-v0 --force
scenario: paper-rl-v0
timesteps: 1000000
num_envs: 16
seed: 0
normalize: true
eval_every: 50000
checkpoint_every: 250000
ppo:
  n_steps: 256
  batch_size: 2048
  learning_rate: 0.0003
  gamma: 0.99
  n_epochs: 5
