"""Built-in scenarios, one family per module; importing this package registers them."""

from ftmas_env.scenarios import integrator_chain, large, paper, perturbed  # noqa: F401
