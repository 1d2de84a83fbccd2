# PPO on the open-loop unstable third-order chains. Reproduce the shipped model with:
#   ftmas train ppo --config training/configs/chain3-v0.yaml --out models/chain3-v0 --force
scenario: chain3-v0
timesteps: 1500000
num_envs: 16
seed: 0
normalize: true
eval_every: 100000
checkpoint_every: 500000
ppo:
  n_steps: 512
  batch_size: 4096
  learning_rate: 0.0003
  gamma: 0.995
  n_epochs: 5
