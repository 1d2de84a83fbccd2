# chain3-rl-mappo-v0.yaml with Adam's epsilon at stable-baselines3's 1e-5 (BenchMARL's default: 1e-6), the one
# change (docs/LEARNING.md, "A multi-agent library"). Every seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-adam-eps-v0.yaml --out runs/chain3-rl-mappo-adam-eps
base: chain3-rl-mappo-v0.yaml
benchmarl: {adam_eps: 1.0e-05}
