# chain4-rl-mappo-v0.yaml with a restart rule against the runs that stall: 5 training seeds probed for
# 2e6 agent-steps each (seed, seed + 1000, ...), then the seed whose best held-out evaluation ranks first
# (FTB rate, then return) trained from scratch for 3e7; 4e7 agent-steps in all
# (docs/LEARNING.md, "Probing seeds"). Every seed:
#   ftmas train benchmarl --config training/configs/chain4-rl-mappo-probes-v0.yaml --seeds 0 1 2 --out runs/chain4-rl-mappo-probes
scenario: chain4-rl-v0
algorithm: mappo
timesteps: 30000000
num_envs: 16
seed: 0
features: relative
messages: offset
message_scale: 2.0
shaping: 1.0
keep_best: true
actor_cells: []
critic_cells: [64, 64]
eval_every: 1000000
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
free_scale: true
actor_output_gain: 0.01
probes: 5
probe_timesteps: 2000000
