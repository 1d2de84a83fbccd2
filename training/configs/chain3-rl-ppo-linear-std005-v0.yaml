# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-raw-reward-v0.yaml with one factor changed, a linear policy (no
# hidden layer in the actor; the critic keeps two layers of 64), initial std 0.05, the last model kept
# (docs/LEARNING.md, the control period; seed 0 ran with --timesteps 8000000, the long runs with --timesteps 20000000
# --eval-every 1000000).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-linear-std005-v0.yaml --seed 1 --out runs/linear-s1
base: chain3-rl-ppo-raw-reward-v0.yaml
eval_every: 500000
timesteps: 6000000
checkpoint_every: 2000000
ppo:
  policy_kwargs:
    net_arch:
      pi: []
      vf: [64, 64]
    log_std_init: -3.0
