# BenchMARL's MAPPO from scratch on chain3-rl-v0: chain3-rl-mappo-v0.yaml with the Gaussian's initial scale 0.37
# instead of 0.135 (the factor that unstuck MAPPO on chain4, chain4-rl-mappo-scale037-v0.yaml), 8e6 agent-steps as
# before (docs/LEARNING.md, "A wider initial scale"). Every seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-v0.yaml --out runs/chain3-rl-mappo-scale037
scenario: chain3-rl-v0
algorithm: mappo
timesteps: 8000000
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
  scale_mapping: biased_softplus_0.37
  use_tanh_normal: false
  lmbda: 0.95
  entropy_coef: 0.0
normalize_advantage: true
free_scale: true
actor_output_gain: 0.01
