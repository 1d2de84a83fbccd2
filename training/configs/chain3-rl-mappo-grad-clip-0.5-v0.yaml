# chain3-rl-mappo-v0.yaml with stable-baselines3's gradient clipping: the norm of each loss's gradient clipped at 0.5
# (clip_grad_val), not at BenchMARL's 5 (docs/LEARNING.md, "A multi-agent library"). Every seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-grad-clip-0.5-v0.yaml --out runs/chain3-rl-mappo-grad-clip-0.5
base: chain3-rl-mappo-v0.yaml
benchmarl: {clip_grad_val: 0.5}
