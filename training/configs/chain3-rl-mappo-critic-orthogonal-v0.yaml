# chain3-rl-mappo-v0.yaml with the critic initialized as stable-baselines3's value network (critic_orthogonal:
# orthogonal, gain sqrt(2) for the hidden layers and 1 for the output, zero biases; BenchMARL's: torch's default),
# the one change (docs/LEARNING.md, "A multi-agent library"). Every seed: --seed 0, 1, 2.
#   ftmas train benchmarl --config training/configs/chain3-rl-mappo-critic-orthogonal-v0.yaml --out runs/chain3-rl-mappo-critic-orthogonal
{base: chain3-rl-mappo-v0.yaml, critic_orthogonal: true}
