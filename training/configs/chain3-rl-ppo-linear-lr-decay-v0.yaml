# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-linear-std005-v0.yaml with the learning rate lowered linearly to 0
# over the run and the best of 16 held-out evaluations kept (docs/LEARNING.md, the control period).
#   ftmas train ppo --config training/configs/chain3-rl-ppo-linear-lr-decay-v0.yaml --seed 0 --out runs/lr-decay-s0
base: chain3-rl-ppo-linear-std005-v0.yaml
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007, 10008, 10009, 10010, 10011, 10012, 10013, 10014, 10015]
timesteps: 12000000
checkpoint_every: 4000000
keep_best: true
lr_schedule: linear
