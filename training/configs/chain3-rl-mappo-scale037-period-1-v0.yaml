# One factor of docs/LEARNING.md's controlled experiments ("Which factors matter"): chain3-rl-mappo-scale037-v0.yaml
# with a decision every engine step (0.01 s, as chain3-v0) instead of every 10, for 4e6 agent-steps (the base config's
# seeds all keep 16/16 held-out by 2.6e6). Every seed:
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-scale037-period-1-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-mappo-scale037-period-1-v0
scenario: chain3-rl-v0
overrides: {control_period: 1}
algorithm: mappo
timesteps: 4000000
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
