# BenchMARL's MAPPO from scratch on chain4-rl-v0, one factor changed from chain4-rl-mappo-v0.yaml: minibatches of 512
# frames (4,096 agent-steps) instead of 1,024, so 40 gradient steps a batch of 4,096 frames instead of 20
# (SB3's PPO of chain4-rl-ppo*: 40 steps of 4,096 agent-steps a rollout; docs/LEARNING.md, "A multi-agent library").
#   ftmas train benchmarl --config training/configs/chain4-rl-mappo-minibatch-512-v0.yaml --out runs/chain4-rl-mappo-mb512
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
  on_policy_minibatch_size: 512
algorithm_params:
  scale_mapping: biased_softplus_0.135
  use_tanh_normal: false
  lmbda: 0.95
  entropy_coef: 0.0
normalize_advantage: true
free_scale: true
actor_output_gain: 0.01
