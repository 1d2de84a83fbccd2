# BenchMARL's MAPPO from scratch on chain4-rl-v0, one factor changed from chain4-rl-mappo-v0.yaml: minibatches of 512
# frames (4,096 agent-steps) instead of 1,024, so 40 gradient steps a batch of 4,096 frames instead of 20
# (SB3's PPO of chain4-rl-ppo*: 40 steps of 4,096 agent-steps a rollout; docs/LEARNING.md, "A multi-agent library").
#   ftmas train benchmarl --config training/configs/chain4-rl-mappo-minibatch-512-v0.yaml --out runs/chain4-rl-mappo-mb512
base: chain4-rl-mappo-v0.yaml
benchmarl: {on_policy_minibatch_size: 512}
