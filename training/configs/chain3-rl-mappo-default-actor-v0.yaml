# BenchMARL's MAPPO from scratch on chain3-rl-v0 with BenchMARL's own actor (the Gaussian's scale an output of the
# network, torch's default initialization): the settings of the PPO run that keeps the bound otherwise
# (chain3-rl-ppo-v0.yaml: a linear actor on relative features with offset messages, initial scale 0.135,
# shaping 1.0, no reward normalization, the best held-out evaluation kept), BenchMARL's centralized critic on every
# follower's features and the advantages normalized per minibatch as SB3 does (docs/LEARNING.md, "A multi-agent
# library": 0/16 held-out at every evaluation).
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-default-actor-v0.yaml --out runs/chain3-rl-mappo-default-actor
scenario: chain3-rl-v0
algorithm: mappo
timesteps: 12000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
keep_best: true
actor_cells: []
critic_cells: [64, 64]
eval_every: 500000
eval_seeds: [10000, 10001, 10002, 10003, 10004, 10005, 10006, 10007, 10008, 10009, 10010, 10011, 10012, 10013,
  10014, 10015]
benchmarl:
  lr: 0.0003
  clip_grad_val: 5
  gamma: 0.99
  on_policy_collected_frames_per_batch: 4096
  on_policy_n_minibatch_iters: 5
  on_policy_minibatch_size: 1024
algorithm_params:
  scale_mapping: biased_softplus_0.135
  use_tanh_normal: false
  lmbda: 0.95
  entropy_coef: 0.0
normalize_advantage: true
free_scale: false
actor_output_gain: null
