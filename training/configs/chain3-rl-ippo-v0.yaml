# BenchMARL's IPPO from scratch on chain3-rl-v0: chain3-rl-mappo-v0.yaml for 4e6 agent-steps with each follower's
# critic on its own features only (decentralized, as stable-baselines3's PPO on the followers' features). Every
# seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-ippo-v0.yaml --out runs/chain3-rl-ippo
{base: chain3-rl-mappo-v0.yaml, algorithm: ippo, timesteps: 4000000}
