# PPO from scratch on chain3-rl-v0: chain3-rl-ppo-v0.yaml with an initial action std of 0.61 (log_std_init -0.5)
# instead of 0.135, the start that made every training seed reach on chain4-rl-v0 (chain4-rl-ppo-std061-v0.yaml;
# docs/LEARNING.md, "Which factors matter"). Every seed:
#   ftmas train ppo --config training/configs/chain3-rl-ppo-std061-v0.yaml --seeds 0 1 2 --out runs/chain3-rl-ppo-std061-v0
base: chain3-rl-ppo-v0.yaml
ppo:
  policy_kwargs:
    net_arch: {pi: [], vf: [64, 64]}
    log_std_init: -0.5
